"""Subcommands of the `wheelchair-ros` CLI.

Each module here defines ``NAME`` (the subcommand), ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``; ``wheelchair_ros.cli`` discovers them, so adding a command touches no
other file.
"""
