"""`wheelchair-ros bag info|recover`: look into a bag, or repair a damaged one.

    wheelchair-ros bag info out/trial              topics, types, counts, QoS and duration
    wheelchair-ros bag recover out/trial/trial_0.mcap [-o fixed.mcap]
    wheelchair-ros bag recover out/trial           every damaged file of a bag directory, in place

A bag is one MCAP file or a rosbag2 directory (metadata.yaml + MCAP files). `recover` rewrites a
file a killed recorder left truncated, or one with damaged chunks (every readable message kept, the
number lost said); it never writes over its input. One line per file. Exit status 2: the bag or
an option was refused before any work (one line naming the file and the rule); 1: a file of the
bag could not be recovered (its line says why: not MCAP, disk full, ...).
"""

from __future__ import annotations

import argparse
import sys

NAME = "bag"
HELP = "bag info / bag recover: inspect a bag, or repair a truncated or damaged one"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bag_command", metavar="ACTION", required=True)
    info = sub.add_parser("info", help="print topics, types, message counts, QoS and time range")
    info.add_argument("path", help="an MCAP file or a rosbag2 directory")
    rec = sub.add_parser("recover", help="rewrite a truncated or damaged MCAP file (or a directory's damaged files)")
    rec.add_argument("path", help="an MCAP file or a rosbag2 directory")
    rec.add_argument("-o", "--output", help="output file for a single MCAP file (default: <stem>.recovered.mcap); "
                                            "never the input itself")


class _PassBars:
    """``recover``'s progress as one bar per file and pass (checking, recovering), in bytes, on a terminal."""

    def __init__(self) -> None:
        self.key, self.bar = None, None

    def __call__(self, path, what: str, done: int, total: int) -> None:
        from wheelchair_ros.commands._progress import bar

        if (path, what) != self.key:
            self.close()
            self.key, self.bar = (path, what), bar(total, f"{what} {path.name}", unit="B", unit_scale=True)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.key, self.bar = None, None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.bags.reading import bag_info
    from wheelchair_ros.bags.recover import recover

    if args.bag_command == "info":  # a BagReadError becomes the CLI's one line (wheelchair_ros.cli)
        print(bag_info(args.path).describe())
        return 0
    with _PassBars() as bars:
        results = recover(args.path, args.output, progress=bars)
    for r in results:
        where = f" -> {r.output}" if r.output and r.output != r.source else ""
        print(f"{r.source}: {r.status}{where}: {r.message}", file=sys.stdout if r.success else sys.stderr)
    return 0 if all(r.success for r in results) else 1
