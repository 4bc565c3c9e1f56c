"""What the chain can compute from the roles a trial serves, and why the rest is unavailable.

A missing role disables only what needs it. :data:`NEEDS` lists, for each output of the chain,
the roles it reads (generic names: ``TUB`` is the analysed side's); :func:`availability` returns
the outputs computed, each with the definitions that served it, and the outputs not computed,
each with its first missing role and why that role is missing.
"""

from __future__ import annotations

from dataclasses import dataclass

from wheelchair_ros.analysis.markerset import RIM_POINTS, MarkerSet, RoleMap

ARM = ("TUB", "LEP", "MEP", "RAD", "ULN")
PLANAR_ARM = "planar arm angles (5.4: horizon angles, elbow angle)"
SHOULDER_ANGLE = "shoulder angle (5.4, against the trunk line to L5)"
ELBOW_3D = "3D elbow angles (Grood-Suntay, upper arm -> forearm)"
SHOULDER_3D = "3D shoulder angles (Grood-Suntay, trunk -> upper arm)"
ARM_ENERGIES = "arm segment energies (Table 5.1, 3D point and frustum)"
PUSHES = "pushes and cycles (3.1.1)"
HUB_VECTOR = "hub distance and angle (parameters 2-3)"
WHEEL = "wheel angle, speed and energy (parameter 1, 4.5.1)"
NEEDS: dict[str, tuple[str, ...]] = {
    PLANAR_ARM: ARM, SHOULDER_ANGLE: ARM[:3] + ("L5",), ELBOW_3D: ARM, SHOULDER_3D: ("C7", "L5") + ARM[:3],
    ARM_ENERGIES: ARM, PUSHES: ("RAD", "ULN", "HUB"), HUB_VECTOR: ("TUB", "RAD", "ULN", "HUB"), WHEEL: ("HUB", "RIM"),
}


@dataclass(frozen=True)
class Availability:
    """``computed``: output -> how its roles were served; ``not_computed``: output -> why not."""

    computed: dict[str, str]
    not_computed: dict[str, str]
    blocked_by: dict[str, str]        # output -> its first missing role

    def can(self, output: str) -> bool:
        return output in self.computed

    def by_missing_role(self) -> dict[str, list[str]]:
        """First missing role -> the outputs it disables (one line per cause, for messages)."""
        out: dict[str, list[str]] = {}
        for output, role in self.blocked_by.items():
            out.setdefault(role, []).append(output)
        return out

    def as_dict(self) -> dict:
        return {"computed": dict(self.computed), "not_computed": dict(self.not_computed)}


def served_by(markers: MarkerSet, roles: RoleMap, role: str) -> str:
    """How one (side-specific) role is served: its label, or its definition."""
    if role == markers.role("HUB") and markers.hub.kind != "marker":
        return f"hub {markers.hub.describe(markers.side)}"
    if role == markers.role("RIM") and markers.wheel.kind == "cluster":
        return f"wheel {markers.wheel.describe(markers.side)}"
    return f"{role} = {roles.label[role]}"


def availability(markers: MarkerSet, roles: RoleMap) -> Availability:
    """Which outputs the served roles allow (module docstring)."""
    computed, missing, blocked = {}, {}, {}
    for output, generic in NEEDS.items():
        if output == PUSHES:
            generic = RIM_POINTS[markers.rim_point] + ("HUB",)
        need = [markers.role(r) for r in generic]
        absent = [r for r in need if not roles.has(r)]
        if absent:
            why = roles.reasons.get(absent[0], "not in the marker set")
            missing[output] = f"needs {', '.join(absent)} ({absent[0]}: {why})"
            blocked[output] = absent[0]
        else:
            computed[output] = "; ".join(served_by(markers, roles, r) for r in need)
    return Availability(computed, missing, blocked)


def availability_messages(can: Availability, roles: RoleMap) -> list[str]:
    """One line per missing role, naming everything it disables."""
    return [f"{role} not served ({roles.reasons.get(role, 'not in the marker set')}): unavailable: {'; '.join(outputs)}"
            for role, outputs in can.by_missing_role().items()]


def definitions_used(markers: MarkerSet) -> dict[str, str]:
    """Plane, hub, wheel -> the definition the marker set gives it (for reports)."""
    return {"plane": markers.plane.describe(), "hub": markers.hub.describe(markers.side),
            "wheel": markers.wheel.describe(markers.side)}
