"""Write test/golden/sample_trial.json: what the node suite must output for bags/sample_trial.mcap.

Runs the nodes' own stages (:class:`~wheelchair_ros.analysis.streaming.StreamingAnalyzer`: the
normalisation, projection and kinematics stages the two nodes run) in this process on the bag's
frames, with the shipped parameters of config/pipeline.yaml and the bag's rate (120 Hz), and stores every event, every cycle's ten
clinical parameters, and the angles, rates and total energy of every 25th frame, with the
tolerances the regression test applies. Re-run it only when a change of the output is intended:

    .venv/bin/python tools/make_golden.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EVERY = 25
TOLERANCES = {"angle_rad": 1e-9, "rate_rad_s": 1e-7, "energy_J": 1e-7, "cycle_parameter": 1e-9}
CYCLE_FIELDS = ("wheel_speed", "hub_distance", "hub_angle", "cycle_time", "recovery_time", "wheel_contact_angle",
                "wheel_release_angle", "elbow_limit", "upper_arm_end_angle", "release1_time")


def node_parameters(node: str) -> dict:
    doc = yaml.safe_load((ROOT / "config" / "pipeline.yaml").read_text())
    return doc[f"/**/{node}"]["ros__parameters"]


def golden(bag: Path) -> dict:
    from rclpy.serialization import deserialize_message

    from wheelchair_msgs.msg import MarkerFrame
    from wheelchair_ros.analysis.clinical import clinical_parameters
    from wheelchair_ros.analysis.kinematics import SEGMENTS
    from wheelchair_ros.analysis.streaming import StreamingAnalyzer, StreamOptions
    from wheelchair_ros.nodes.convert import marker_frame_to_arrays
    from wheelchair_ros.nodes.filter_projection import marker_set_from_parameter
    from wheelchair_ros.nodes.session import bag_frames

    options = StreamOptions.from_params_file(ROOT / "config" / "pipeline.yaml")
    frames = [marker_frame_to_arrays(deserialize_message(d, MarkerFrame)) for _, d in bag_frames(bag)]
    sa = StreamingAnalyzer(frames[0].names, marker_set_from_parameter(node_parameters("kinematics")["marker_set"]),
                           rate=120.0, options=options)
    kinds = {"contact": 0, "release": 1, "cycle": 2}
    events, angles, totals, cycles = [], [], [], []
    for k, f in enumerate(frames):
        out = sa.step(f.positions, f.valid).kinematics
        events += [[kinds[kind], frames[i].frame_number] for kind, _, i in out.events]
        if out.cycle is not None:
            cp = clinical_parameters(out.cycle, wheel_speed=options.wheel_speed)
            cycles.append([getattr(cp, c) for c in CYCLE_FIELDS])
        if out.rates is not None and (k - 1) % EVERY == 0:
            stamp = frames[k - 1].stamp_ns
            angles.append([stamp, out.rated.tolist(), out.rates.tolist()])
            totals.append([stamp, float(out.energies[:len(SEGMENTS)].sum())])
    return {"bag": str(bag.relative_to(ROOT)), "generator": "tools/make_golden.py",
            "what": "regression baseline: pinned from a run of the stages, not an independent truth",
            "tolerances": TOLERANCES, "events": events, "cycle_fields": list(CYCLE_FIELDS), "cycles": cycles,
            "angles": angles, "energy_totals": totals}


def main() -> int:
    out = ROOT / "test" / "golden" / "sample_trial.json"
    data = golden(ROOT / "bags" / "sample_trial.mcap")
    out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {out}: {len(data['events'])} events, {len(data['cycles'])} cycles, {len(data['angles'])} sampled frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
