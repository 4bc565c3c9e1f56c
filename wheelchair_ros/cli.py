"""The `wheelchair-ros` command line: one subcommand per module in wheelchair_ros.commands.

One error path for every command: bad input (an option, a file, a field in it) ends the command
with ONE line on stderr, ``wheelchair-ros COMMAND: error: <file/field/option>: <what is wrong>``,
and exit code 2 (:data:`EXIT_INPUT`, as argparse's usage errors). "Bad input" is the project's
errors (:class:`wheelchair_ros.errors.WheelchairError` and the node-side ones of
:func:`input_errors`) and the library errors a file can cause (YAML syntax, an unreadable or
missing file). Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import pkgutil
import sys

from wheelchair_ros import commands, rosenv

EXIT_INPUT = 2
"""Exit code of a usage or input error (argparse's)."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line usage errors: ``PROG: error: MESSAGE (see PROG --help)``."""

    usage_error = ""                    # the last usage error, for --json (main)

    def error(self, message: str):
        ArgumentParser.usage_error = f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)"
        self.exit(EXIT_INPUT, ArgumentParser.usage_error + "\n")


def _command_modules(only: str | None = None) -> list:
    """The command modules (``only``: just that one, when it is a command's module name)."""
    mods = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_") or (only is not None and info.name != only):
            continue
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return mods


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with ``only`` (a command's module name) just that command, so a
    command pays for importing its own module only (e.g. ``solve`` not analyze's science)."""
    parser = ArgumentParser(
        prog="wheelchair-ros",
        description="The wheelchair racing model (Schenk, NJIT 2000) in the motion-capture lab.",
    )
    parser.add_argument(rosenv.DISCOVERY_OPTION, dest="dds_discovery", default=rosenv.DEFAULT_DISCOVERY_RANGE,
                        choices=rosenv.DISCOVERY_RANGES,
                        help="DDS discovery range of every ROS process this command starts "
                             "(default: localhost; 'subnet' for a multi-machine lab)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _command_modules(only):
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _prog=p.prog)
    return parser


def input_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean bad input, not a bug: reported in one line by :func:`main`.

    Imported only when an exception is on its way out (the ``except`` clause evaluates this), so
    a command that succeeds pays nothing for them."""
    import yaml

    from wheelchair_ros.bags.reading import BagReadError
    from wheelchair_ros.errors import WheelchairError
    from wheelchair_ros.launch import LaunchError
    from wheelchair_ros.nodes.runtime import ConfigError

    return (WheelchairError, BagReadError, LaunchError, ConfigError, yaml.YAMLError, OSError)


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) made one space."""
    return " ".join(str(text).split())


def describe(exc: BaseException) -> str:
    """One line for an input error: where (file and line, or option) and what is wrong."""
    import yaml

    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        what = "; ".join(one_line(p) for p in (exc.context, exc.problem) if p)
        return f"{mark.name}:{mark.line + 1}:{mark.column + 1}: not valid YAML: {what}"
    if isinstance(exc, yaml.reader.ReaderError):
        return f"{exc.name}: not readable as YAML text: {exc.reason} at byte {exc.position}"
    if isinstance(exc, OSError) and exc.filename is not None:
        names = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        return f"{names}: {exc.strerror or one_line(exc)}"
    return one_line(exc)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    named = argv[0] if argv and not argv[0].startswith("-") else None
    own = named is not None and any(mod.NAME == named for mod in _command_modules(named))
    parser = build_parser(named if own else None)     # anything else: every command, for argparse's messages
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:           # a usage error: with --json, still one JSON object on stdout
        if exc.code == EXIT_INPUT and "--json" in argv and ArgumentParser.usage_error:
            print(json.dumps({"success": False, "status": "bad_input", "message": ArgumentParser.usage_error}))
        raise
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_INPUT
    rosenv.apply(args.dds_discovery)
    try:
        return int(args._run(args) or 0)
    except input_errors() as exc:
        print(f"{args._prog}: error: {describe(exc)}", file=sys.stderr)
        return EXIT_INPUT


def run() -> int:
    """The console script: :func:`main` in a process of its own, with two start-up and shut-down
    costs of a command that loads the compiled model left out (bench/bench_search.py measures them:
    together about 0.2 s of a 1.2 s warm ``solve``):

    - numba imports the ``coverage`` package when it is installed (colcon-core, which builds the
      messages, pulls it in through pytest-cov), only to report compiled lines to a coverage session
      that is already running.  When none runs (``coverage`` not imported yet), this process does
      without it.
    - At exit the interpreter runs a full garbage collection over every object (numba's types and
      the compiled model make that 0.15 s).  The command has closed everything it wrote by then
      (every file is written in a ``with`` block), so the objects left are frozen
      (:func:`gc.freeze`) and the collection skips them; memory goes back to the system with the
      process.

    In-process callers of :func:`main` (tests, notebooks) keep their imports and collections."""
    if "coverage" not in sys.modules and "numba" not in sys.modules:
        sys.modules["coverage"] = None      # `import coverage` now raises ImportError: numba's fallback
    try:
        return main()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        gc.freeze()


if __name__ == "__main__":
    sys.exit(run())
