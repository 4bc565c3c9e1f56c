"""`wheelchair-ros launch pipeline`: start the pipeline's nodes and supervise them.

    wheelchair-ros launch pipeline --source bag:bags/SAMPLE.mcap --record out/
    wheelchair-ros launch pipeline --source file:trial.c3d --rate 2 --loop
    wheelchair-ros --dds-discovery subnet launch pipeline --source qtm:192.168.1.20 --record out/

Each node runs as its own process (logs prefixed with its name; a node that dies is restarted up to
three times, --max-restarts, and reported while the others keep running), or all in one process
with --one-process. A node that stops with a configuration or input error (exit code 2: a source
file or bag that cannot be read, a bad parameter) is not restarted, since retrying cannot help,
and its one error line is shown once. When the source ends for good (that error, or its restarts
used up: a capture system that cannot be reached) the whole pipeline is shut down within seconds. A bag or file replay never leads its slowest consumer (recorder, filter_projection,
kinematics; the stroke solver too with --solve-each-cycle) by more than a window of frames, so nothing is lost however busy the machine; without
--loop it ends when every stage has taken in the last frame. Ctrl-C ends the stream the same way
(a second Ctrl-C stops at once). DDS discovery stays on this machine unless
`wheelchair-ros --dds-discovery subnet launch ...` is given.

Exit code: 0 every stage processed every frame the source sent; 3 the run completed but data is
missing (a node was restarted, a consumer missed frames, or the end's hang guard fired; every gap
is named: topic, frames, why); 1 the source or a node failed for good (its restarts used up, or a
configuration or input error of a node; the last line names each failed node and why); 2 a usage
error of this command (an unknown node, a source that is not KIND:TARGET).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wheelchair_ros.commands import _foxglove
from wheelchair_ros.commands._options import finite_positive, whole

NAME = "launch"
HELP = "start the node pipeline (separate processes or one) from a bag, a trial file or QTM"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("what", choices=["pipeline"], help="what to launch (the only launch: pipeline)")
    parser.add_argument("--source", required=True,
                        help="bag:FILE (MarkerFrame bag), file:TRIAL (.c3d/.trc/.csv), qtm:HOST[:PORT] "
                             "(Qualisys QTM) or mocap4r2:TOPIC (relay of mocap4r2_msgs/Markers)")
    parser.add_argument("--record", metavar="DIR", help="record every topic of the pipeline into a bag under DIR")
    parser.add_argument("--one-process", action="store_true", help="run all nodes in this process, one executor")
    parser.add_argument("--executor", choices=["single", "events"], default="single",
                        help="executor of --one-process (default: single)")
    parser.add_argument("--nodes", help="comma-separated node names to run (default: every installed node)")
    parser.add_argument("--params-file", help="ROS parameters for the nodes (default: config/pipeline.yaml)")
    parser.add_argument("--markers", metavar="FILE", help="marker-set YAML of every node that reads one (labels, "
                                                          "side, up axis; as analyze --markers)")
    parser.add_argument("--calibration", metavar="FILE", help="a CAST calibration (`wheelchair-ros calibrate`) whose "
                                                              "landmarks filter_projection tracks per frame (as analyze "
                                                              "--calibration)")
    parser.add_argument("--rate", type=finite_positive, help="playback speed factor of a bag/file source (default: 1); the "
                                                   "replay waits for its slowest consumer, so it may take longer")
    parser.add_argument("--loop", action="store_true", help="loop a bag/file source")
    parser.add_argument("--solve-each-cycle", action="store_true",
                        help="the stroke solver solves every completed cycle in the background and publishes its "
                             "cost on cycle_solutions (live it skips cycles when it falls behind, counted on "
                             "/diagnostics; a bag/file replay solves every cycle and waits for the solutions)")
    parser.add_argument("--max-restarts", type=whole(0), default=3, metavar="N",
                        help="restarts of a node that dies (exit code 1 or a signal) before it is given up "
                             "(default: 3); a source given up ends the launch with exit code 1. A node's "
                             "configuration or input error (its exit code 2) is never restarted")
    _foxglove.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.launch import Launcher, default_params_file, pipeline_specs, run_one_process

    source_params = {}
    if args.rate is not None:
        source_params["rate"] = args.rate
    if args.loop:
        source_params["loop"] = True
    specs = pipeline_specs(args.source, args.record, args.nodes.split(",") if args.nodes else None,
                           source_params, args.markers, args.calibration, solve_each_cycle=args.solve_each_cycle)
    specs += filter(None, [_foxglove.bridge_spec(args)])
    for spec in specs:
        spec.max_restarts = args.max_restarts
    params_file = args.params_file or default_params_file()
    if params_file:
        _check_params_file(params_file)
    print(f"[launch] nodes: {', '.join(s.name for s in specs)}"
          + (f"; parameters from {params_file}" if params_file else ""), flush=True)
    if args.one_process:
        return run_one_process(specs, params_file, args.executor)
    return Launcher(specs, params_file, discovery_range=args.dds_discovery).run()


def _check_params_file(path: str) -> None:
    """Refuse a ROS parameters file the nodes could not read before starting any (else each node
    start fails on it): it must exist and hold a YAML mapping (node name -> ros__parameters)."""
    import yaml

    from wheelchair_ros.errors import OptionError

    if not Path(path).is_file():
        raise OptionError("--params-file", path, "is a directory" if Path(path).is_dir() else "no such file")
    with open(path, "rb") as fh:             # bytes: yaml names the file in a syntax or decode error
        doc = yaml.safe_load(fh)
    if not isinstance(doc, dict):
        raise OptionError("--params-file", path, f"must be a mapping of node names to ros__parameters, "
                                                 f"got a {type(doc).__name__}")
