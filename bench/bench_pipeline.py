"""Markers through the node pipeline at 120 Hz and 1000 Hz with the recorder running.

For each rate and for both layouts (every node its own process; all nodes in one process) this
streams a synthetic 18-marker trial (analysis.synth at that rate) as MarkerFrames stamped with
the wall-clock capture time, and prints

* messages lost per topic (reliable QoS), counted at the bench's own subscriber and in the
  recorder's bag;
* latency p50/p99 from the capture stamp to ``energies`` received here: "e2e" from the frame the
  energies belong to (includes the one-frame wait of the central difference, 1/rate, unless
  ``--rate-estimate backward``), and "processing" from the frame whose arrival produced them;
* the one-hop baseline measured in the same run (capture stamp -> ``markers/filtered``) and the
  ratio of the processing latency to it;
* CPU per process (% of one core over the streaming window, from /proc) and its CPU policy.

    .venv/bin/python bench/bench_pipeline.py [--duration 60] [--rates 120 1000] [--modes processes one]
        [--rate-estimate central|backward] [--save DIR] [--foxglove [--repeats 3]]

``--foxglove``: what the Foxglove bridge (nodes/foxglove_bridge.py) adds to the live chain's
latency. Each rate and mode runs without the bridge, with the bridge and no client, and with the
bridge and a client (its own process) subscribed to every channel it advertises, ``--repeats``
times each, interleaved; it prints each run and the medians over the repeats.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COUNTED = ("markers/filtered", "sagittal", "angles", "energies", "events", "cycles")


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_policy(pid: int) -> str:
    """The Linux scheduling policy of a process's main thread (runtime.CPU_POLICIES names)."""
    from wheelchair_ros.nodes.runtime import CPU_POLICIES

    policy = os.sched_getscheduler(pid)
    return next((name for name, const in CPU_POLICIES.items() if getattr(os, const) == policy), str(policy))


def start_nodes(mode: str, rate: float, bag_dir: Path, executor: str = "single", rate_estimate: str = "central",
                bridge_port: int | None = None):
    """The pipeline's processes (name -> Popen); ``one``: a single process running every node.
    ``bridge_port``: also the Foxglove bridge, serving on that port."""
    import subprocess

    from wheelchair_ros import rosenv
    from wheelchair_ros.launch import Launcher, NodeSpec, default_params_file
    from wheelchair_ros.nodes import foxglove_bridge

    specs = [NodeSpec("recorder", {"output": str(bag_dir)}), NodeSpec("filter_projection", {"rate": rate}),
             NodeSpec("kinematics", {"rate": rate, "rate_estimate": rate_estimate}), NodeSpec("stroke_solver", {"warm_up": False})]
    if bridge_port is not None:
        specs.append(NodeSpec(foxglove_bridge.NODE_NAME, {"port": bridge_port}, module=foxglove_bridge.MODULE))
    params = default_params_file()
    if mode == "processes":
        launcher = Launcher(specs, params, out=open(os.devnull, "w"))
        launcher.start()
        return {c.spec.name: c.proc for c in launcher.children}
    code = ("import sys; from wheelchair_ros.launch import NodeSpec, run_one_process; "
            f"specs = [NodeSpec(n, p, m) for n, p, m in {[(s.name, s.params, s.module) for s in specs]!r}]; "
            f"sys.exit(run_one_process(specs, {str(params)!r}, {executor!r}))")
    env = rosenv.ros_environment()
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    return {"one_process": proc}


def stop_nodes(procs) -> None:
    import signal

    for name in ("foxglove_client", "foxglove_bridge", "stroke_solver", "kinematics", "filter_projection", "recorder",
                 "one_process"):
        p = procs.get(name)
        if p is None or p.poll() is not None:
            continue
        os.killpg(p.pid, signal.SIGINT)
        try:
            p.wait(20)
        except Exception:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def bag_counts(bag_dir: Path) -> dict[str, int]:
    from wheelchair_ros.bags.reading import iter_messages

    deadline = time.monotonic() + 10
    while not (bag_dir / "metadata.yaml").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    counts: dict[str, int] = {}
    for m in iter_messages(bag_dir):
        counts[m.topic] = counts.get(m.topic, 0) + 1
    return counts


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def foxglove_client(port: int) -> None:
    """A Foxglove viewer: subscribes to every channel the bridge advertises and reads every message
    until SIGINT; then prints how many it received."""
    import asyncio
    import json
    import signal

    import websockets

    async def run() -> None:
        stop = asyncio.Event()
        asyncio.get_running_loop().add_signal_handler(signal.SIGINT, stop.set)
        count, next_id = 0, 1
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None)
                break
            except OSError:
                await asyncio.sleep(0.1)

        async def read() -> None:
            nonlocal count, next_id
            async for frame in ws:
                if isinstance(frame, bytes):
                    count += 1
                    continue
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    subs = [{"id": next_id + k, "channelId": c["id"]} for k, c in enumerate(msg["channels"])]
                    next_id += len(subs)
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

        task = asyncio.create_task(read())
        await stop.wait()
        task.cancel()
        print(count, flush=True)

    asyncio.run(run())


def run_case(mode: str, rate: float, duration: float, executor: str, rate_estimate: str = "central",
             bridge: str = "none") -> dict:
    """One streaming run; ``bridge``: none, idle (the Foxglove bridge, no client) or client (a
    client subscribed to every channel)."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelchair_msgs.msg import MarkerFrame, SegmentEnergies
    from wheelchair_ros.nodes.cdr import MarkerWriter, header_bytes, stamp_and_frame_number
    from wheelchair_ros.analysis import synth
    from wheelchair_ros.analysis.derivatives import STREAMING_DIFFERENCES
    from wheelchair_ros.nodes import runtime, session

    load_start = os.getloadavg()[0]
    trial, _ = synth.generate(synth.SynthConfig(rate=rate, duration=max(2.0, min(duration, 10.0)), n_gaps=0, seed=3))
    n_frames = int(round(duration * rate))
    bag_dir = Path(tempfile.mkdtemp(prefix="bench_pipeline_")) / "bag"
    port = free_port() if bridge != "none" else None
    procs = start_nodes(mode, rate, bag_dir, executor, rate_estimate, port)
    lag = STREAMING_DIFFERENCES[rate_estimate].lag    # frames between a rate's frame and the one producing it
    node = Node("bench_pipeline", namespace=session.NAMESPACE)
    ex = runtime.make_executor("events")
    ex.add_node(node)
    qos = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)   # a lag never overwrites history
    counts = {t: 0 for t in COUNTED}
    sent_ns: dict[int, int] = {}
    e2e, proc_lat, hop, e2e_frames = [], [], [], []

    def counter(t):
        def cb(data):
            counts[t] += 1
        return cb

    for t in COUNTED:
        if t not in ("energies", "markers/filtered"):
            node.create_subscription(session.message_class(session.OUTPUT_TOPICS[t]),
                                     session.topic(t), counter(t), qos, raw=True)

    def on_energies(raw):
        now = time.time_ns()
        counts["energies"] += 1
        fn = stamp_and_frame_number(raw)[1]
        if fn in sent_ns:
            e2e.append((now - sent_ns[fn]) * 1e-6)
            e2e_frames.append(fn)
        if fn + lag in sent_ns:
            proc_lat.append((now - sent_ns[fn + lag]) * 1e-6)

    def on_filtered(raw):
        now = time.time_ns()
        counts["markers/filtered"] += 1
        hop.append((now - stamp_and_frame_number(raw)[0]) * 1e-6)

    node.create_subscription(SegmentEnergies, session.topic("energies"), on_energies, qos, raw=True)
    node.create_subscription(MarkerFrame, session.topic("markers/filtered"), on_filtered, qos, raw=True)
    pub = node.create_publisher(MarkerFrame, session.topic("markers/raw"), qos)
    required = session.pipeline_requirements(recorder=True, extra={session.topic(t): ("bench_pipeline",) for t in COUNTED})
    required[session.topic("markers/raw")] = ("filter_projection", "recorder")
    session.wait_for_subscribers(node, ex, required, 90.0)
    if bridge == "client":
        import subprocess

        from wheelchair_ros import rosenv
        from wheelchair_ros.nodes.foxglove_bridge import NODE_NAME as BRIDGE

        procs["foxglove_client"] = subprocess.Popen([sys.executable, __file__, "--foxglove-client", str(port)],
                                                    env=rosenv.ros_environment(), stdout=subprocess.PIPE, text=True,
                                                    start_new_session=True)
        viewed = [session.topic(t) for t in (*COUNTED, "markers/raw", "stick_figure")]
        if not session.spin_until(ex, lambda: all(any(i.node_name == BRIDGE for i in node.get_subscriptions_info_by_topic(t))
                                                  for t in viewed), 60.0):
            raise TimeoutError("the Foxglove client's subscriptions did not reach the bridge within 60 s")
    session.spin_until(ex, lambda: False, 1.0)
    pids = {name: p.pid for name, p in procs.items()}
    pids["bench (publisher + subscriber)"] = os.getpid()
    cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
    policies = {name: cpu_policy(pid) for name, pid in pids.items()}
    labels, valid = tuple(trial.labels), np.ones(len(trial.labels), bool)
    writer = MarkerWriter()
    done = threading.Event()

    def publisher() -> None:
        """The capture system: each frame serialized as it would arrive from a driver (CDR)."""
        t0 = time.monotonic()
        for k in range(n_frames):
            due = t0 + k / rate
            left = due - time.monotonic()
            if left > 0:
                time.sleep(left)
            stamp = time.time_ns()
            sent_ns[k + 1] = stamp
            pub.publish(writer.marker_frame(header_bytes(stamp, "lab"), k + 1, labels,
                                            trial.positions[k % trial.n_frames], valid))
        done.set()

    t_start = time.monotonic()
    th = threading.Thread(target=publisher, daemon=True)
    th.start()
    while not done.is_set():
        ex.spin_once(timeout_sec=0.05)
    window = time.monotonic() - t_start
    cpu1 = {name: cpu_seconds(pid) for name, pid in pids.items()}
    session.spin_until(ex, lambda: counts["energies"] >= n_frames - 1 - lag, 15.0)
    session.spin_until(ex, lambda: False, 1.0)
    stop_nodes(procs)
    viewer = procs.get("foxglove_client")
    client_messages = int(viewer.stdout.read().strip() or -1) if viewer is not None else None
    recorded = bag_counts(bag_dir)
    shutil.rmtree(bag_dir.parent, ignore_errors=True)
    ex.remove_node(node)
    node.destroy_node()
    ex.shutdown()
    expected = {"markers/raw": n_frames, "markers/filtered": n_frames, "sagittal": n_frames, "angles": n_frames - 1 - lag,
                "energies": n_frames - 1 - lag}
    return {"mode": mode, "bridge": bridge, "client_messages": client_messages, "executor": executor, "rate": rate, "rate_estimate": rate_estimate, "load": (load_start, os.getloadavg()[0]), "frames": n_frames, "window_s": window,
            "lost_bench": {t: expected[t] - counts[t] for t in expected if t != "markers/raw"},
            "lost_recorder": {t: expected[t] - recorded.get(session.topic(t), 0) for t in expected},
            "events": counts["events"], "cycles": counts["cycles"],
            "e2e": np.percentile(e2e, [50, 99]) if e2e else [np.nan] * 2,
            "e2e_series": (np.array(e2e_frames), np.array([sent_ns[f] for f in e2e_frames]), np.array(e2e)),
            "processing": np.percentile(proc_lat, [50, 99]) if proc_lat else [np.nan] * 2,
            "hop": np.percentile(hop, [50, 99]) if hop else [np.nan] * 2,
            "cpu": {name: 100.0 * (cpu1[name] - cpu0[name]) / window for name in pids}, "policies": policies}


def report(r: dict) -> None:
    bridge = {"none": "", "idle": ", Foxglove bridge (no client)", "client": ", Foxglove bridge + client"}[r["bridge"]]
    print(f"\n== {r['rate']:.0f} Hz, {r['mode']}{bridge}{' (' + r['executor'] + ' executor)' if r['mode'] == 'one' else ''}: {r['frames']} frames in {r['window_s']:.1f} s "
          f"(1-min load average at start {r['load'][0]:.2f}, at end {r['load'][1]:.2f}; 2 cores)")
    print("  lost at the bench subscriber: " + ", ".join(f"{t} {n}" for t, n in r["lost_bench"].items()))
    print("  lost in the recorder's bag:   " + ", ".join(f"{t} {n}" for t, n in r["lost_recorder"].items()))
    print(f"  events {r['events']}, cycles {r['cycles']}")
    wait = (f"incl. 1 frame = {1e3 / r['rate']:.1f} ms of central difference" if r["rate_estimate"] == "central"
            else "backward difference: no wait")
    print(f"  latency to energies, e2e ({wait}): "
          f"p50 {r['e2e'][0]:.2f} ms, p99 {r['e2e'][1]:.2f} ms")
    print(f"  latency to energies from the frame that produced them: p50 {r['processing'][0]:.2f} ms, "
          f"p99 {r['processing'][1]:.2f} ms")
    print(f"  baseline one hop (raw -> markers/filtered): p50 {r['hop'][0]:.2f} ms, p99 {r['hop'][1]:.2f} ms; "
          f"processing / baseline p50 {r['processing'][0] / r['hop'][0]:.2f}x")
    print("  CPU (% of one core): " + ", ".join(f"{n} {c:.0f}" for n, c in r["cpu"].items()))
    if r["client_messages"] is not None:
        print(f"  Foxglove client received {r['client_messages']} messages")
    batch = [n for n, p in r["policies"].items() if p != "normal"]
    print("  CPU policy: " + (", ".join(f"{n} {r['policies'][n]}" for n in batch) + "; others normal" if batch else "all normal"))


def save_series(directory: Path, r: dict) -> None:
    """frame_number, capture time, e2e latency [ms] of every energies message of one case (to find what causes the tail)."""
    directory.mkdir(parents=True, exist_ok=True)
    frames, sent, lat = r["e2e_series"]
    path = directory / f"{r['rate']:.0f}_{r['mode']}{'' if r['bridge'] == 'none' else '_' + r['bridge']}.csv"
    np.savetxt(path, np.column_stack([frames, sent, lat]), fmt=["%d", "%d", "%.4f"], delimiter=",",
               header="frame,capture_time_ns,e2e_ms", comments="")
    print(f"  per-frame latency: {path}")


BRIDGE_CASES = ("none", "idle", "client")


def bridge_summary(results: list[dict]) -> None:
    """Medians over the repeats of each bridge case, and what the bridge adds to the case without it."""
    rate, mode = results[0]["rate"], results[0]["mode"]
    print(f"\n== Foxglove bridge, {rate:.0f} Hz, {mode}: medians of {len(results) // len(BRIDGE_CASES)} repeats "
          f"(latency to energies, ms)")
    print(f"  {'case':<24}{'e2e p50':>9}{'e2e p99':>9}{'proc p50':>10}{'proc p99':>10}{'lost':>6}{'bridge CPU %':>14}")
    med = {}
    for case in BRIDGE_CASES:
        rs = [r for r in results if r["bridge"] == case]
        med[case] = [float(np.median([r[key][i] for r in rs])) for key, i in
                     (("e2e", 0), ("e2e", 1), ("processing", 0), ("processing", 1))]
        lost = max(sum(r["lost_bench"].values()) for r in rs)
        cpu = np.median([r["cpu"].get("foxglove_bridge", np.nan) for r in rs])
        print(f"  {case:<24}" + "".join(f"{v:9.2f}" if k < 2 else f"{v:10.2f}" for k, v in enumerate(med[case]))
              + f"{lost:6d}{cpu:14.0f}")
    for case in BRIDGE_CASES[1:]:
        print(f"  added by the bridge ({case}): " + ", ".join(
            f"{name} {b - a:+.2f} ms" for name, a, b in zip(("e2e p50", "e2e p99", "proc p50", "proc p99"),
                                                             med["none"], med[case])))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--foxglove-client"]:
        foxglove_client(int(argv[1]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds streamed per case (default 60)")
    ap.add_argument("--rates", type=float, nargs="+", default=[120.0, 1000.0], help="capture rates in Hz")
    ap.add_argument("--modes", nargs="+", default=["processes", "one"], choices=["processes", "one"],
                    help="separate processes and/or one process")
    ap.add_argument("--executor", choices=["single", "events"], default="events",
                    help="executor of the one-process mode (default events)")
    ap.add_argument("--rate-estimate", choices=["central", "backward"], default="central",
                    help="kinematics' rate_estimate (default central: the thesis; backward: no one-frame wait)")
    ap.add_argument("--foxglove", action="store_true",
                    help="measure the Foxglove bridge: without it, with it and no client, with a client subscribed to "
                         "every channel; --repeats runs of each, and their medians")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each --foxglove case (default 3)")
    ap.add_argument("--save", metavar="DIR", help="also write each case's per-frame latency to DIR/<rate>_<mode>.csv")
    args = ap.parse_args(argv)
    from wheelchair_ros.nodes import runtime

    runtime.init([sys.argv[0]])
    try:
        for rate in args.rates:
            for mode in args.modes:
                results = []
                for _ in range(args.repeats if args.foxglove else 1):
                    for case in BRIDGE_CASES if args.foxglove else ("none",):
                        result = run_case(mode, rate, args.duration, args.executor, args.rate_estimate, case)
                        report(result)
                        results.append(result)
                        if args.save:
                            save_series(Path(args.save), result)
                if args.foxglove:
                    bridge_summary(results)
    finally:
        import rclpy

        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
