"""Run a command while CPU hogs occupy every core, as on a lab PC that also runs the capture software.

    .venv/bin/python tools/under_load.py [--hogs N] -- COMMAND ...

Each hog is a separate process spinning at normal priority (the same scheduling class as the
nodes). The hogs are stopped when the command ends; the command's exit code is returned, and the CPU
time the hogs got is printed, so a run shows it was really under load.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

HOG = "while True: pass"


UNDER_LOAD_ENV = "WHEELCHAIR_UNDER_LOAD"   # set for the command: tests may add the variants only run here


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--hogs", type=int, default=os.cpu_count() or 2, help="CPU-bound processes (default: one per core)")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="the command to run (after --)")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("no command given (put it after --)")
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(max(args.hogs, 0))]
    print(f"[under_load] {len(hogs)} CPU hog(s) running at normal priority (pids {', '.join(str(h.pid) for h in hogs)})",
          flush=True)
    t0 = time.monotonic()
    try:
        rc = subprocess.call(command, env={**os.environ, UNDER_LOAD_ENV: "1"})
    finally:
        cpu = []
        for h in hogs:
            try:
                with open(f"/proc/{h.pid}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
                cpu.append((int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK"))
            except OSError:
                pass
            h.send_signal(signal.SIGKILL)
            h.wait()
    wall = time.monotonic() - t0
    print(f"[under_load] {wall:.0f} s; the hogs used {sum(cpu):.0f} CPU-s ({sum(cpu) / max(wall, 1e-9):.2f} cores)",
          flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main())
