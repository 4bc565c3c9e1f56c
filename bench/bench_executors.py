"""Message rate one subscriber takes in: rclpy's SingleThreadedExecutor versus its EventsExecutor.

runtime.make_executor says the EventsExecutor takes "about 3.7x the message rate" of the
single-threaded executor, and filter_projection, kinematics and the recorder say "~3x": this
bench measures that claim (the ratio events/single printed at the end).

Per run, two processes over real DDS (localhost discovery, a private ROS_DOMAIN_ID):

* the publisher sends ``--count`` MarkerFrames of 18 markers (the synthetic trial's labels,
  serialized once with the project's CDR writer and published raw, as the capture nodes do), as
  fast as it can (or at ``--rate`` Hz), with RELIABLE KEEP_LAST depth 10000 QoS;
* the subscriber (same QoS, ``raw=True`` as the recorder and filter_projection subscribe) spins
  the executor under test the way every node does (``runtime.spin_until``) and counts the
  messages and the time from the first to the last one it received.

Printed per run and as the median over ``--repeats`` runs of each executor (run alternately:
single, events, single, events, ...): messages received of sent, msgs/s (first to last message),
the subscriber process's CPU time over that window, and the ratio events/single, the baseline
being the single-threaded executor measured in the same run. A subscriber slower than the
publisher loses what it lags behind by more than the depth (reliable KEEP_LAST), so "received"
can be below "sent" while msgs/s is still the subscriber's own rate; a msgs/s close to the
publisher's is marked "publisher-bound" (then the subscriber could take more).

    .venv/bin/python bench/bench_executors.py [--count 20000] [--repeats 3] [--rate 0]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EXECUTORS = ("single", "events")
DEPTH = 10000                        # KEEP_LAST depth of both ends (the project's stream depth)
TOPIC = "/wheelchair/bench_executors/markers"   # a topic of its own: nothing else on the domain
FIRST_MESSAGE_TIMEOUT = 30.0         # [s] subscriber: no message at all -> give up
IDLE_END = 1.0                       # [s] subscriber: no message for this long after one -> done
MATCH_TIMEOUT = 30.0                 # [s] publisher: no subscriber matched -> give up
LINGER = 60.0                        # [s] publisher: stays alive (reliable resends) at most this long
PUBLISHER_BOUND = 0.9                # subscriber rate >= this x the send rate: limited by the publisher


def qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def marker_frame() -> bytes:
    """One MarkerFrame of the synthetic trial's 18 markers, serialized once (CDR) as a capture node does."""
    import numpy as np

    from wheelchair_ros.analysis import synth
    from wheelchair_ros.nodes.cdr import MarkerWriter, header_bytes

    trial, _ = synth.generate(synth.SynthConfig(rate=100.0, duration=0.1, n_gaps=0, seed=3))
    labels = tuple(trial.labels)
    return MarkerWriter().marker_frame(header_bytes(time.time_ns(), "lab"), 1, labels, trial.positions[0],
                                       np.ones(len(labels), bool))


def emit(record: dict) -> None:
    print(json.dumps(record), flush=True)


# ---------------------------------------------------------------- subscriber process

def run_subscriber(args) -> int:
    """Count raw MarkerFrames while ``runtime.spin_until`` spins the executor under test."""
    from wheelchair_ros.nodes import runtime

    _, stop = runtime.init([sys.argv[0]])
    import rclpy
    import rclpy.logging

    from wheelchair_msgs.msg import MarkerFrame

    rclpy.logging.set_logger_level("bench_executors_sub", rclpy.logging.LoggingSeverity.WARN)
    node = rclpy.create_node("bench_executors_sub")
    stamps: list[float] = []
    append, clock, cpu_clock = stamps.append, time.perf_counter, time.process_time
    cpu = {"first": None, "end": None}
    count = args.count

    def on_frame(raw: bytes) -> None:
        append(clock())
        n = len(stamps)
        if n == 1:
            cpu["first"] = cpu_clock()
        elif n >= count:
            cpu["end"] = cpu_clock()
            stop.set()

    node.create_subscription(MarkerFrame, TOPIC, on_frame, qos(), raw=True)
    hard_deadline = time.monotonic() + FIRST_MESSAGE_TIMEOUT + count / 200.0 + 10.0   # >= 200 msgs/s

    def watchdog() -> None:
        """Ends the run when the stream has stopped: bounded whatever the publisher does."""
        start = time.monotonic()
        while not stop.wait(0.05):
            now = time.monotonic()
            last = stamps[-1] if stamps else None
            if (last is None and now - start > FIRST_MESSAGE_TIMEOUT) or now > hard_deadline or \
                    (last is not None and clock() - last > IDLE_END):
                cpu["end"] = cpu_clock()
                stop.set()

    threading.Thread(target=watchdog, name="watchdog", daemon=True).start()
    emit({"ready": True})
    runtime.spin_until([node], stop, args.executor)     # the nodes' own spin loop; shuts rclpy down
    n = len(stamps)
    window = stamps[-1] - stamps[0] if n > 1 else 0.0
    max_gap = max((b - a for a, b in zip(stamps, stamps[1:])), default=0.0)
    emit({"executor": args.executor, "received": n, "window_s": window,
          "rate": (n - 1) / window if window > 0 else 0.0, "max_gap_s": max_gap,
          "cpu_s": (cpu["end"] - cpu["first"]) if cpu["first"] is not None and cpu["end"] is not None else 0.0})
    return 0


# ---------------------------------------------------------------- publisher process

def run_publisher(args) -> int:
    """Publish ``--count`` copies of one serialized MarkerFrame, then stay until stdin closes."""
    from wheelchair_ros.nodes import runtime

    _, stop = runtime.init([sys.argv[0]])
    import rclpy
    from rclpy.serialization import deserialize_message

    from wheelchair_msgs.msg import MarkerFrame

    raw = marker_frame()
    n_markers = len(deserialize_message(raw, MarkerFrame).names)   # the bytes are a valid MarkerFrame
    node = rclpy.create_node("bench_executors_pub")
    pub = node.create_publisher(MarkerFrame, TOPIC, qos())
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT
        while pub.get_subscription_count() < 1 and not stop.is_set() and time.monotonic() < deadline:
            time.sleep(0.02)
        if pub.get_subscription_count() < 1:
            emit({"error": f"no subscriber matched within {MATCH_TIMEOUT:g} s"})
            return 1
        from wheelchair_ros.nodes.session import MATCH_GRACE

        time.sleep(MATCH_GRACE)           # for the subscriber's side of the match, as the tests do
        publish, rate, sent = pub.publish, args.rate, 0
        t0 = time.perf_counter()
        for k in range(args.count):
            if rate > 0:
                left = t0 + k / rate - time.perf_counter()
                if left > 0:
                    time.sleep(left)
            if stop.is_set():
                break
            publish(raw)
            sent += 1
        seconds = time.perf_counter() - t0
        emit({"sent": sent, "seconds": seconds, "bytes": len(raw), "markers": n_markers})
        # reliable: the writer must live until the reader has everything; the bench closes stdin then
        end = time.monotonic() + LINGER
        while not stop.is_set() and time.monotonic() < end:
            readable, _, _ = select.select([sys.stdin], [], [], 0.1)
            if readable and not sys.stdin.readline():
                break
        return 0
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


# ---------------------------------------------------------------- the bench

def private_domain_id() -> tuple[int, object]:
    """An inherited ROS_DOMAIN_ID, else a private one held by the lock file the tests use
    (``rosenv.reserve_private_domain_id``). Returns the id and the lock (kept for the run)."""
    if os.environ.get("ROS_DOMAIN_ID"):
        return int(os.environ["ROS_DOMAIN_ID"]), None
    from wheelchair_ros import rosenv

    return rosenv.reserve_private_domain_id()


class Child:
    """A bench process in its own session; its stdout lines (JSON) on a queue."""

    def __init__(self, argv: list[str], env: dict, log: Path, stdin=subprocess.DEVNULL) -> None:
        self.log = log
        with open(log, "w") as err:
            self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), *argv], env=env, cwd=ROOT,
                                         stdin=stdin, stdout=subprocess.PIPE, stderr=err, text=True,
                                         start_new_session=True)
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                self.lines.put(json.loads(line))
            except ValueError:
                pass
        self.lines.put(None)

    def record(self, timeout: float) -> dict:
        """The next JSON line; RuntimeError on timeout or when the process ended without one."""
        try:
            rec = self.lines.get(timeout=timeout)
        except queue.Empty:
            rec = {"error": f"nothing after {timeout:g} s"}
        if rec is None:
            rec = {"error": f"exited with code {self.proc.wait()}"}
        if "error" in rec:
            tail = self.log.read_text(errors="replace").strip().splitlines()[-5:]
            raise RuntimeError(f"{self.log.stem}: {rec['error']}" + "".join(f"\n    {t}" for t in tail))
        return rec

    def end(self, timeout: float = 10.0) -> bool:
        """Wait for the process, SIGINT then SIGKILL its process group if it does not end; True if killed."""
        try:
            self.proc.wait(timeout)
            return False
        except subprocess.TimeoutExpired:
            pass
        for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait)
                break
            except subprocess.TimeoutExpired:
                continue
        return True


def run_case(executor: str, args, env: dict, logs: Path, index: int) -> dict:
    common = ["--count", str(args.count)]
    sub = Child(["--role", "sub", "--executor", executor, *common], env, logs / f"sub_{index}_{executor}.log")
    pub = None
    killed = False
    try:
        sub.record(60.0)                                         # {"ready": true}
        pub = Child(["--role", "pub", "--rate", str(args.rate), *common], env, logs / f"pub_{index}.log",
                    stdin=subprocess.PIPE)
        sent = pub.record(MATCH_TIMEOUT + 30.0 + args.count / 200.0)
        result = sub.record(FIRST_MESSAGE_TIMEOUT + args.count / 200.0 + 30.0)
        return {**result, **sent}
    finally:
        if pub is not None:
            try:
                pub.proc.stdin.close()                           # the publisher may go
            except OSError:
                pass
            killed |= pub.end()
        killed |= sub.end()
        if killed:
            args.killed = True


def clean_fastdds_shm() -> None:
    """Remove Fast DDS shared-memory files whose owners are gone (as test/ros_helpers does)."""
    tool = Path(sys.prefix) / "bin" / "fastdds"
    if tool.exists():
        env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
        subprocess.run([str(tool), "shm", "clean"], env=env, capture_output=True, timeout=60)


def line(r: dict) -> str:
    bound = " publisher-bound" if r["rate"] >= PUBLISHER_BOUND * r["sent"] / r["seconds"] else ""
    per_msg = 1e6 * r["cpu_s"] / r["received"] if r["received"] else float("nan")
    return (f"{r['received']:6d}/{r['sent']} received, {r['rate']:8.0f} msgs/s over {r['window_s']:.2f} s{bound} "
            f"(max gap {1e3 * r['max_gap_s']:.1f} ms), subscriber CPU {r['cpu_s']:.2f} s ({per_msg:.0f} us/msg); "
            f"sent at {r['sent'] / r['seconds']:.0f} msgs/s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--count", type=int, default=20000, help="messages per run (default 20000)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each executor, alternately; median reported (default 3)")
    ap.add_argument("--rate", type=float, default=0.0, help="publish rate in Hz (default 0: as fast as it can)")
    ap.add_argument("--role", choices=["sub", "pub"], help=argparse.SUPPRESS)       # the bench's own child processes
    ap.add_argument("--executor", choices=EXECUTORS, default="single", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.count < 2 or args.repeats < 1:
        ap.error("--count must be at least 2 and --repeats at least 1")
    if args.role == "sub":
        return run_subscriber(args)
    if args.role == "pub":
        return run_publisher(args)

    from wheelchair_ros import rosenv

    t_start = time.monotonic()
    domain, lock = private_domain_id()
    args.killed = False
    results: dict[str, list[dict]] = {e: [] for e in EXECUTORS}
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_executors_") as tmp:
        logs = Path(tmp)
        env = rosenv.ros_environment(domain_id=domain, log_dir=str(logs / "ros_log"))   # localhost discovery
        env["PYTHONUNBUFFERED"] = "1"
        print(f"ROS_DOMAIN_ID {domain}, discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, "
              f"{env['RMW_IMPLEMENTATION']}; {args.count} messages per run, RELIABLE KEEP_LAST {DEPTH}, publisher "
              + (f"at {args.rate:g} Hz" if args.rate > 0 else "as fast as it can"), flush=True)
        try:
            for i in range(args.repeats):
                for executor in EXECUTORS:
                    r = run_case(executor, args, env, logs, i)
                    if i == 0 and executor == EXECUTORS[0]:
                        print(f"MarkerFrame of {r['markers']} markers, {r['bytes']} bytes CDR, serialized once, "
                              f"published and subscribed raw", flush=True)
                    results[executor].append(r)
                    print(f"run {i + 1} {executor:6s}: {line(r)}", flush=True)
        finally:
            if args.killed:
                clean_fastdds_shm()
            if lock is not None:
                lock.close()

    med = {e: {k: statistics.median(r[k] for r in rs) for k in ("received", "sent", "rate", "cpu_s")}
           for e, rs in results.items()}
    print(f"median of {args.repeats}:")
    for e in EXECUTORS:
        m = med[e]
        print(f"  {e:6s}: {m['received']:.0f}/{m['sent']:.0f} received, {m['rate']:.0f} msgs/s, "
              f"subscriber CPU {m['cpu_s']:.2f} s ({1e6 * m['cpu_s'] / m['received']:.0f} us/msg)")
    # the claim under test: runtime.make_executor's "about 3.7x the message rate" (the nodes say ~3x)
    pairs = [e["rate"] / s["rate"] for s, e in zip(results["single"], results["events"]) if s["rate"] > 0]
    ratio = med["events"]["rate"] / med["single"]["rate"] if med["single"]["rate"] > 0 else float("nan")
    print(f"ratio events/single (msgs/s, medians): {ratio:.2f}x; per pair of runs: "
          + ", ".join(f"{p:.2f}" for p in pairs))
    cpu_per = {e: med[e]["cpu_s"] / med[e]["received"] for e in EXECUTORS if med[e]["received"]}
    if len(cpu_per) == 2:
        print(f"subscriber CPU per message events/single: {cpu_per['events'] / cpu_per['single']:.2f}")
    print(f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}; {time.monotonic() - t_start:.0f} s in all"
          + ("; a child had to be killed" if args.killed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
