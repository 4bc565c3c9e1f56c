"""``--foxglove [PORT]`` and ``--foxglove-host HOST`` of ``launch pipeline`` and ``demo``: the live view.

Both commands add the :mod:`wheelchair_ros.nodes.foxglove_bridge` node to what they start. The
port and the address are checked here, before any node starts, so a port in use or an address
that is not loopback fails in one line naming the option instead of stopping a running pipeline.
"""

from __future__ import annotations

import argparse
import socket


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from wheelchair_ros.nodes.foxglove_bridge import DEFAULT_PORT, port_number

    parser.add_argument("--foxglove", nargs="?", const=DEFAULT_PORT, type=port_number, metavar="PORT",
                        help=f"also serve the live view to Foxglove on ws://localhost:PORT (default {DEFAULT_PORT}; "
                             f"open it as the README's 'Live view in Foxglove' says)")
    parser.add_argument("--foxglove-host", metavar="HOST",
                        help="with --foxglove: bind HOST instead of 127.0.0.1, so other machines can connect "
                             "(the server has no authentication)")


def bridge_spec(args: argparse.Namespace):
    """The bridge's :class:`~wheelchair_ros.launch.NodeSpec`, or None without ``--foxglove``."""
    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.launch import NodeSpec
    from wheelchair_ros.nodes.foxglove_bridge import DEFAULT_HOST, MODULE, NODE_NAME, bind_problem

    if args.foxglove is None:
        if args.foxglove_host:
            raise OptionError("--foxglove-host", args.foxglove_host, "needs --foxglove [PORT]")
        return None
    host = args.foxglove_host or DEFAULT_HOST
    problem = bind_problem(host, allow_remote=bool(args.foxglove_host))
    if problem:
        raise OptionError("--foxglove-host", host, problem)
    port_problem = _bind_check(host, args.foxglove)
    if port_problem:
        raise OptionError("--foxglove", args.foxglove, f"cannot serve on {host}:{args.foxglove}: {port_problem} "
                                                       f"(choose another port: --foxglove PORT)")
    return NodeSpec(NODE_NAME, {"host": host, "port": args.foxglove, "allow_remote": bool(args.foxglove_host)},
                    module=MODULE, stop_timeout=5.0)


def _bind_check(host: str, port: int) -> str:
    """Why a server could not listen on ``host:port`` now ('' when it can), tried with a socket."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        return exc.strerror or str(exc)
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)     # as the SDK's listener (a TIME_WAIT port is free)
        try:
            s.bind(address)
        except OSError as exc:
            return exc.strerror or str(exc)
    return ""
