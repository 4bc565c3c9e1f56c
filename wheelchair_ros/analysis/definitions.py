"""Role definitions: which markers serve the sagittal plane, the hub and the wheel angle.

The thesis takes all three from taped markers (5.2: the plane through the tubercles, C7 and L5;
3.1.1: a hub marker; a rim marker for the wheel angle). Lab sessions often lack some of them, so a
marker set may say, per role, which definition serves it:

==========  ==================================================================================
plane       ``trunk`` (5.2, the default); ``chair``: the chair's plane of symmetry from its two
            rear markers and its front marker, moved ``offset`` metres to the analysed side; or
            ``lab``: a fixed plane with a given ``normal`` (lab axes as recorded, pointing to the
            athlete's left).
hub         ``marker`` (the default); ``chair``: a point fixed in the chair frame (``position``,
            given or copied from a previous analysis's report); ``fit``: offline only, the centre
            of the circle the wrist follows during the pushes (:mod:`hubfit`).
wheel       ``rim`` (the default); ``cluster``: a rigid cluster on the wheel, whose first two
            markers give its rotation about the axle; ``none``.
==========  ==================================================================================

A definition that is not a marker becomes a *virtual marker*: a column computed from the frame's
measured markers before gap filling and filtering, so the offline chain, its causal twin and the
live nodes treat it exactly like a taped one. Virtual markers are also a marker set's own
``virtual`` section (a label defined as the mean of others, e.g. a hand cluster's centre standing
in for the wrist). Their labels carry a dot and the definition's name (``LHUB.chair``).

The chair frame is :func:`wheelchair_ros.analysis.chairframe.chair_frame`'s: origin midway between
the rear markers, x forward (toward the front marker), y to the left, z up, right-handed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


PLANE_KINDS = ("trunk", "chair", "lab")
HUB_KINDS = ("marker", "chair", "fit")
WHEEL_KINDS = ("rim", "cluster", "none")
CHAIR_ROLES = ("CHAIR_REAR_R", "CHAIR_REAR_L", "CHAIR_FRONT")   # chairframe.chair_frame's order
TRUNK_PLANE_ROLES = ("LTUB", "RTUB", "C7", "L5")


@dataclass(frozen=True)
class PlaneDefinition:
    """How the sagittal plane is found (module docstring); ``normal`` only for ``lab``."""

    kind: str = "trunk"
    offset: float = 0.0                                  # m toward the analysed side (chair, lab)
    normal: tuple[float, float, float] | None = None     # lab axes as recorded (lab)

    def roles(self) -> tuple[str, ...]:
        return {"trunk": TRUNK_PLANE_ROLES, "chair": CHAIR_ROLES, "lab": ()}[self.kind]

    def describe(self) -> str:
        if self.kind == "trunk":
            return "trunk: through the tubercles' midpoint, C7 and L5 (thesis 5.2)"
        if self.kind == "chair":
            return f"chair: the chair's plane of symmetry moved {self.offset:g} m to the analysed side"
        return f"lab: fixed, normal {list(self.normal)} (lab axes as recorded), {self.offset:g} m from the origin"


@dataclass(frozen=True)
class HubDefinition:
    kind: str = "marker"
    position: tuple[float, float, float] | None = None   # m in the chair frame (chair)

    def describe(self, side: str) -> str:
        if self.kind == "marker":
            return f"marker: the {side}HUB role"
        if self.kind == "chair":
            return f"chair: fixed at {[round(v, 4) for v in self.position]} m in the chair frame"
        return "fit: the centre of the wrist's circle during the pushes (offline)"


@dataclass(frozen=True)
class WheelDefinition:
    kind: str = "rim"
    labels: tuple[str, ...] = ()                         # cluster markers (cluster)

    def describe(self, side: str) -> str:
        if self.kind == "rim":
            return f"rim: the {side}RIM role's angle about the hub"
        if self.kind == "cluster":
            return f"cluster: the turn of the line {self.labels[0]} -> {self.labels[1]} about the axle"
        return "none: no wheel measurement"


def _vector(value, what: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{what} must be three numbers, got {value!r}") from None
    if len(v) != 3 or not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be three finite numbers, got {value!r}")
    return v


def _spec(value, default: str, kinds: tuple[str, ...], what: str, keys: dict[str, str]) -> tuple[str, dict]:
    """(kind, mapping) of a definition entry: a kind name or ``{from: kind, ...}``; ``keys`` maps
    each further key to the kind it belongs to (``"*"``: any kind)."""
    value = {"from": default} if value is None else value
    value = {"from": value} if isinstance(value, str) else value
    if not isinstance(value, dict) or value.get("from", default) not in kinds:
        raise ValueError(f"{what} must be one of {', '.join(kinds)} or a mapping with 'from: <one of them>', "
                         f"got {value!r}")
    kind = value.get("from", default)
    unknown = set(value) - {"from"} - set(keys)
    if unknown:
        raise ValueError(f"{what}: unknown key(s) {', '.join(sorted(unknown))} (known: from, {', '.join(keys)})")
    for key, owner in keys.items():
        if key in value and owner not in ("*", kind):
            raise ValueError(f"{what}: {key} is only for 'from: {owner}', not {kind!r}")
    return kind, value


def parse_plane(value) -> PlaneDefinition:
    """A marker set's ``plane`` entry (``trunk``, ``{from: chair, offset: 0.25}``, ``{from: lab, normal: [...]}``)."""
    kind, spec = _spec(value, "trunk", PLANE_KINDS, "plane", {"offset": "*", "normal": "lab"})
    offset = spec.get("offset", 0.0)
    if isinstance(offset, bool) or not isinstance(offset, (int, float)) or not np.isfinite(offset):
        raise ValueError(f"plane: offset must be a number of metres, got {offset!r}")
    if kind == "chair" and offset < 0:
        raise ValueError(f"plane: a chair plane's offset is a distance toward the analysed side (>= 0), got {offset!r}")
    normal = None
    if kind == "lab":
        normal = _vector(spec.get("normal"), "plane: a lab plane's normal")
        if not np.any(normal):
            raise ValueError("plane: a lab plane's normal must not be zero")
    return PlaneDefinition(kind, float(offset), normal)


def parse_hub(value) -> HubDefinition:
    """A marker set's ``hub`` entry (``marker``, ``{from: chair, position: [x, y, z]}``, ``fit``)."""
    kind, spec = _spec(value, "marker", HUB_KINDS, "hub", {"position": "chair"})
    if kind == "chair":
        return HubDefinition(kind, _vector(spec.get("position"), "hub: a chair-fixed hub's position"))
    return HubDefinition(kind)


def parse_wheel(value) -> WheelDefinition:
    """A marker set's ``wheel`` entry (``rim``, ``{from: cluster, labels: [a, b, ...]}``, ``none``)."""
    kind, spec = _spec(value, "rim", WHEEL_KINDS, "wheel", {"labels": "cluster"})
    if kind == "cluster":
        labels = spec.get("labels")
        if not isinstance(labels, list) or len(labels) < 2 or not all(isinstance(x, str) for x in labels):
            raise ValueError(f"wheel: a cluster needs a list of at least two marker labels, got {labels!r}")
        return WheelDefinition(kind, tuple(labels))
    return WheelDefinition(kind)


def parse_virtual(value) -> dict[str, tuple[str, ...]]:
    """A marker set's ``virtual`` section: ``{NewLabel: [label, label, ...]}``, each the mean of its labels."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"virtual must map new labels to lists of labels, got {value!r}")
    out = {}
    for name, members in value.items():
        if not isinstance(members, list) or not members or not all(isinstance(x, str) for x in members):
            raise ValueError(f"virtual marker {name!r}: expected a non-empty list of labels, got {members!r}")
        out[str(name)] = tuple(members)
    return out
