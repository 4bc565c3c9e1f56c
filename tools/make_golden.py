"""Write test/golden/sample_trial.json: what the node suite must output for bags/sample_trial.mcap.

Runs the nodes' own computations (:class:`~wheelchair_ros.nodes.filter_projection.FilterProjection`
and :class:`~wheelchair_ros.nodes.kinematics.KinematicsStream`) in this process on the bag's frames,
with the shipped parameters of config/pipeline.yaml, and stores every event, every cycle's ten
clinical parameters, and the angles, rates and total energy of every 25th frame, with the
tolerances the regression test applies. Re-run it only when a change of the output is intended:

    .venv/bin/python tools/make_golden.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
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
    from wheelchair_ros.nodes.convert import marker_frame_to_arrays
    from wheelchair_ros.nodes.filter_projection import FilterProjection, marker_set_from_parameter
    from wheelchair_ros.nodes.kinematics import _KEYS, KinematicsStream, Plane, stroke_parameters_fields
    from wheelchair_ros.nodes.session import bag_frames

    fp_p, km_p = node_parameters("filter_projection"), node_parameters("kinematics")
    frames = [marker_frame_to_arrays(deserialize_message(d, MarkerFrame)) for _, d in bag_frames(bag)]
    labels = frames[0].names
    fp = FilterProjection(labels, fp_p["rate"], marker_set_from_parameter(fp_p["marker_set"]), fp_p["cutoff"],
                          fp_p["max_gap"], fp_p["gap_mode"])
    ks = KinematicsStream(labels, km_p["rate"], marker_set_from_parameter(km_p["marker_set"]), km_p["push_distance"],
                          km_p["tolerance"])
    kinds = {"contact": 0, "release": 1, "cycle": 2}
    events, angles, totals, cycles = [], [], [], []
    for k, f in enumerate(frames):
        p = fp.step(f.positions, f.valid)
        out = ks.step(np.where(p.valid[:, None], p.xy, np.nan), Plane(p.origin, p.normal, p.e_x, p.e_y), p.out_of_plane)
        events += [[kinds[kind], frames[i].frame_number] for kind, _, i in out.events]
        if out.cycle is not None:
            fields = stroke_parameters_fields(out.cycle)
            cycles.append([fields[c] for c in CYCLE_FIELDS])
        if out.rates is not None and (k - 1) % EVERY == 0:
            stamp = frames[k - 1].stamp_ns
            angles.append([stamp, [out.rated[key] for key in _KEYS], [out.rates[key] for key in _KEYS]])
            totals.append([stamp, float(sum(e.potential + e.kinetic + e.rotational for e in out.energies.values()))])
    return {"bag": str(bag.relative_to(ROOT)), "generator": "tools/make_golden.py", "tolerances": TOLERANCES,
            "events": events, "cycle_fields": list(CYCLE_FIELDS), "cycles": cycles, "angles": angles,
            "energy_totals": totals}


def main() -> int:
    out = ROOT / "test" / "golden" / "sample_trial.json"
    data = golden(ROOT / "bags" / "sample_trial.mcap")
    out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {out}: {len(data['events'])} events, {len(data['cycles'])} cycles, {len(data['angles'])} sampled frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
