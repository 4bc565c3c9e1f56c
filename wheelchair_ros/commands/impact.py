"""`wheelchair-ros impact`: velocities, impulse and energy loss of an impact (thesis 8.4-8.5)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from wheelchair_ros.commands._options import bounded

NAME = "impact"
MAX_ANGLE_DEG = 3600.0
"""Largest |horizon angle| taken: ten turns (an angle is only meaningful modulo 360 deg)."""
MAX_VELOCITY_DEG_S = 1.0e5
"""Largest |angular velocity| taken: 280 turns/s, some 50 times a racer's fastest wheel or arm
(about 2000 deg/s); beyond it the energies are no physical reading (1e308 gives inf J)."""
HELP = "project pre-impact velocities onto a constraint (projection theorem, Eq. 8.18)"
DESCRIPTION = """\
Project the velocities just before an impact onto the tangent space of the constraints that
engage (thesis Eq. 8.18, computed as in section 8.5) and print the velocities just after, the
impulse and the kinetic energy lost.

The default is the pushrim contact of the thesis: the pre-impact state belongs to the recovery
system (arm + free wheel) and the post-impact state to the push system (wheel attached at the
wrist, hub fixed). Angles are horizon angles in degrees (counterclockwise from the forward
horizontal, proximal to distal end; the wheel angle points from the wrist to the hub), one per
coordinate of the system, in configuration order (e.g. upper_arm forearm wheel).

Example (thesis Table 9.1):
  wheelchair-ros impact --angles-deg -43.575 -85.825 37.711 \\
      --velocities-deg -509.160 686.557 1211.613 --hub chain
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="athlete_piston",
                        help="system configuration: a name in config/ or a YAML path "
                             "(default: %(default)s)")
    parser.add_argument("--system", choices=("push", "recovery", "arm"), default="push",
                        help="post-impact system: push (wheel attached, hub fixed), recovery "
                             "(arm + free wheel) or arm (body segments only); default: push")
    parser.add_argument("--before", choices=("recovery", "same"), default=None,
                        help="pre-impact system: recovery (default for --system push) or the "
                             "same as the post-impact system (default otherwise)")
    parser.add_argument("--hub", default="configured",
                        help="fixed hub position for --system push: 'configured' (D and "
                             "theta_hub of the config), 'chain' (where the chain ends at the "
                             "given angles), 'none' (no hub constraint) or 'X,Y' in metres "
                             "(default: %(default)s)")
    parser.add_argument("--lock", action="append", default=[], metavar="PROX:DIST",
                        help="also lock the joint between segment PROX and its child DIST at "
                             "its current angle (repeatable), e.g. upper_arm:forearm")
    parser.add_argument("--angles-deg", type=bounded(MAX_ANGLE_DEG, "ten turns"), nargs="+", required=True,
                        metavar="DEG",
                        help="horizon angle of every coordinate at impact, degrees")
    parser.add_argument("--velocities-deg", type=bounded(MAX_VELOCITY_DEG_S, "280 turns/s: no physical reading"),
                        nargs="+", required=True, metavar="DEG_PER_S",
                        help="angular velocity of every coordinate just before impact, deg/s "
                             f"(|value| <= {MAX_VELOCITY_DEG_S:g})")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object instead of the table")


def _constraints(args, system, theta):
    from wheelchair_ros.model import FixedHub, InvalidParameterError, JointLimit

    out = []
    if args.system == "push" and args.hub != "none":
        if args.hub == "configured":
            out.append(FixedHub(system))
        elif args.hub == "chain":
            out.append(FixedHub.at_configuration(system, theta))
        else:
            try:
                xy = [float(v) for v in args.hub.split(",")]
            except ValueError:
                xy = []
            if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
                raise InvalidParameterError("--hub", args.hub, "must be configured, chain, none or X,Y "
                                            "(two finite numbers, m)")
            out.append(FixedHub(system, xy))
    for spec in args.lock:
        parts = spec.split(":")
        if len(parts) != 2:
            raise InvalidParameterError("--lock", spec, "must be PROX:DIST")
        probe = JointLimit(system, parts[0], parts[1], 0.0)
        out.append(JointLimit(system, parts[0], parts[1], probe.angle(theta), "max"))
    return out


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.errors import OptionError
    from wheelchair_ros.model import ConstraintViolationError, InvalidParameterError, build_system, impact, load_config

    try:
        cfg = load_config(args.config)
        mode = {"push": "attached", "recovery": "free", "arm": "none"}[args.system]
        system = build_system(cfg, mode)
        before_kind = args.before or ("recovery" if args.system == "push" else "same")
        before = build_system(cfg, "free") if before_kind == "recovery" else system
        for option, values in (("--angles-deg", args.angles_deg),
                               ("--velocities-deg", args.velocities_deg)):
            if len(values) != system.n:
                raise InvalidParameterError(option, values, f"needs {system.n} values, one per "
                                            f"coordinate ({', '.join(system.coordinates)})")
        theta = np.radians(np.asarray(args.angles_deg, dtype=float))
        omega = np.radians(np.asarray(args.velocities_deg, dtype=float))
        constraints = _constraints(args, system, theta)
        res = impact(system, constraints, theta, omega, before=before)
    except ConstraintViolationError as exc:
        if exc.constraint == "fixed_hub" and args.hub == "configured":
            raise OptionError("--hub", args.hub, f"{exc}; --hub chain puts the hub where the chain ends") from exc
        raise
    names = system.coordinates
    result = {
        "config": cfg.name, "system": args.system, "before": before_kind,
        "constraints": [c.name for c in constraints],
        "coordinates": list(names),
        "velocity_before_deg_s": [math.degrees(v) for v in res.omega_minus],
        "velocity_after_deg_s": [math.degrees(v) for v in res.omega_plus],
        "generalized_impulse_N_m_s": res.generalized_impulse.tolist(),
        "impulses": [{"constraint": c.name, **{k: v for k, v in imp.items()},
                      "units": [f"{u} s" for u in c.reaction_units]}
                     for c, imp in zip(constraints, res.impulses)],
        "energy_before_J": res.energy_before, "energy_after_J": res.energy_after,
        "energy_loss_J": res.energy_loss, "success": res.success, "status": int(res.status), "message": res.message,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{cfg.name}: {before_kind} -> {args.system}, constraints: "
          f"{', '.join(result['constraints']) or 'none'}")
    print(f"{'coordinate':12s} {'before deg/s':>14s} {'after deg/s':>14s} {'impulse N m s':>14s}")
    for i, n in enumerate(names):
        print(f"{n:12s} {result['velocity_before_deg_s'][i]:14.3f} "
              f"{result['velocity_after_deg_s'][i]:14.3f} {res.generalized_impulse[i]:14.5f}")
    for c, imp in zip(constraints, res.impulses):
        parts = ", ".join(f"{k} = {v:.5f} {u} s"
                          for (k, v), u in zip(imp.items(), c.reaction_units))
        print(f"impulse of {c.name}: {parts}")
    print(f"kinetic energy: {res.energy_before:.4f} J before, {res.energy_after:.4f} J after, "
          f"{res.energy_loss:.4f} J lost")
    return 0
