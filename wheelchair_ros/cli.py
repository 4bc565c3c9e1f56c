"""The `wheelchair-ros` command line: one subcommand per module in wheelchair_ros.commands."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from wheelchair_ros import commands, rosenv


def _command_modules() -> list:
    mods = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return mods


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wheelchair-ros",
        description="The wheelchair racing model (Schenk, NJIT 2000) in the motion-capture lab.",
    )
    parser.add_argument(rosenv.DISCOVERY_OPTION, dest="dds_discovery", default=rosenv.DEFAULT_DISCOVERY_RANGE,
                        choices=rosenv.DISCOVERY_RANGES,
                        help="DDS discovery range of every ROS process this command starts "
                             "(default: localhost; 'subnet' for a multi-machine lab)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    rosenv.apply(args.dds_discovery)
    return int(args._run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
