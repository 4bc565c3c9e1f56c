"""Marker sets: lab labels -> the roles the thesis needs (Table 3.1), with alternatives.

A marker-set YAML file (``config/markers_*.yaml``) lists, per role, candidate labels in order of
preference (e.g. ``[LTUB, LACR]``: acromion when the tubercle marker is absent), whether the role
is optional, the lab's up axis and the side analysed (Table 4.2 is the left side). Roles:

=========  ==========================================================
C7, L5     trunk and sagittal plane (with the mean of the two TUBs)
<S>TUB     greater tubercle (shoulder joint centre)
<S>LEP/MEP lateral/medial epicondyle (elbow joint centre = their mean)
<S>RAD/ULN radius/ulna styloid (wrist joint centre = their mean)
<S>MET1    first metacarpal (hand)
<S>HUB     wheel hub marker; <S>RIM marker on the wheel
=========  ==========================================================

with ``<S>`` = ``L`` or ``R``. :func:`resolve` maps roles to marker indices of a trial and fails
with :class:`MissingRoleError` (naming the role and the labels found) for a missing required role.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wheelchair_ros.analysis import definitions as df
from wheelchair_ros.analysis.definitions import CHAIR_ROLES
from wheelchair_ros.analysis.errors import EmptyMarkerError, MarkerSetError, MissingRoleError
from wheelchair_ros.analysis.trial import Trial

SIDE_ROLES = ("TUB", "LEP", "MEP", "RAD", "ULN", "MET1", "HUB", "RIM")
ROLES = ("C7", "L5") + CHAIR_ROLES + tuple(f"{s}{r}" for s in "LR" for r in SIDE_ROLES)
RIM_POINTS = {"wrist": ("RAD", "ULN"), "hand": ("MET1",)}
"""What rides the pushrim during a push, and its roles: the thesis's wrist centre (3.1.1), or the
hand (a racing glove rolls on the rim while the wrist swings about it): push detection and the
hub fit use it."""
SEGMENT_ROLES = {  # markers moving with one segment, for rigid-body gap filling (Table 3.1)
    "trunk": ("C7", "L5", "LTUB", "RTUB"),
    "L_upper_arm": ("LTUB", "LLEP", "LMEP"), "R_upper_arm": ("RTUB", "RLEP", "RMEP"),
    "L_forearm": ("LLEP", "LMEP", "LRAD", "LULN"), "R_forearm": ("RLEP", "RMEP", "RRAD", "RULN"),
    "L_hand": ("LRAD", "LULN", "LMET1"), "R_hand": ("RRAD", "RULN", "RMET1"),
}


@dataclass(frozen=True)
class RoleSpec:
    labels: tuple[str, ...]
    optional: bool = False


@dataclass(frozen=True)
class MarkerSet:
    """Roles -> candidate labels; ``side`` is the body side analysed ('L' or 'R')."""

    name: str
    roles: dict[str, RoleSpec]
    side: str = "L"
    up_axis: str = "z"
    horizon_reference: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    segments: dict[str, tuple[str, ...]] = field(default_factory=lambda: dict(SEGMENT_ROLES))
    source: str = ""                 # the file it was read from ("" when built in code)
    ignore_label_prefix: bool = False  # match "BodyL:C7" as "C7" (OptiTrack asset, Vicon subject prefixes)
    plane: df.PlaneDefinition = df.PlaneDefinition()     # which markers give the sagittal plane
    hub: df.HubDefinition = df.HubDefinition()           # ... the wheel hub
    wheel: df.WheelDefinition = df.WheelDefinition()     # ... the wheel angle
    virtual: dict[str, tuple[str, ...]] = field(default_factory=dict)   # label -> the labels it is the mean of
    rim_point: str = "wrist"         # what rides the pushrim: the wrist centre (3.1.1) or the hand (the MET1 role)

    def role(self, generic: str) -> str:
        """Side-specific role name for the analysed side (``'LEP'`` -> ``'LLEP'``)."""
        return generic if generic in ROLES else f"{self.side}{generic}"


def load_marker_set(path: str | Path | None = None) -> MarkerSet:
    """Load a marker-set YAML file (default: ``config/markers_thesis.yaml``)."""
    from wheelchair_ros.share import DataNotFoundError, config_file
    from wheelchair_ros.yamlsafe import YamlError, read_yaml

    try:
        path = config_file("markers_thesis.yaml" if path is None else path)
    except DataNotFoundError as exc:
        raise MarkerSetError(str(path), str(exc)) from None
    try:
        doc = read_yaml(path)
    except YamlError as exc:
        raise MarkerSetError(str(path), exc.located_problem) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("roles"), dict):
        raise MarkerSetError(str(path), "expected a mapping with a 'roles' mapping")
    roles = {}
    for role, spec in doc["roles"].items():
        if role not in ROLES:
            raise MarkerSetError(str(path), f"unknown role {role!r}; known roles: {', '.join(ROLES)}")
        if isinstance(spec, (str, list)):
            spec = {"labels": spec}
        if not isinstance(spec, dict):
            raise MarkerSetError(str(path), f"role {role!r}: expected a label, a list of labels or a "
                                            f"mapping with 'labels', got {spec!r}")
        labels = spec.get("labels")
        labels = [labels] if isinstance(labels, str) else labels
        if not isinstance(labels, list) or not labels or not all(isinstance(x, str) for x in labels):
            raise MarkerSetError(str(path), f"role {role!r} needs a non-empty list of labels, got {labels!r}")
        optional = spec.get("optional", False)
        if not isinstance(optional, bool):
            raise MarkerSetError(str(path), f"role {role!r}: optional must be true or false, got {optional!r}")
        roles[role] = RoleSpec(tuple(labels), optional)
    side = str(doc.get("side", "L")).upper()[:1]
    if side not in ("L", "R"):
        raise MarkerSetError(str(path), f"side must be L or R, got {doc.get('side')!r}")
    up = str(doc.get("up_axis", "z")).lower()
    if up not in ("x", "y", "z"):
        raise MarkerSetError(str(path), f"up_axis must be x, y or z, got {up!r}")
    raw_ref = doc.get("horizon_reference", (-1.0, 0.0, 0.0))
    try:
        ref = tuple(float(v) for v in raw_ref)
    except (TypeError, ValueError, OverflowError):
        raise MarkerSetError(str(path), f"horizon_reference must be three numbers, got {raw_ref!r}") from None
    if len(ref) != 3 or not np.all(np.isfinite(ref)) or not np.any(ref):
        raise MarkerSetError(str(path), f"horizon_reference must be a finite, non-zero 3-vector, got {ref}")
    ignore_prefix = doc.get("ignore_label_prefix", False)
    if not isinstance(ignore_prefix, bool):
        raise MarkerSetError(str(path), f"ignore_label_prefix must be true or false, got {ignore_prefix!r}")
    try:
        plane, hub = df.parse_plane(doc.get("plane")), df.parse_hub(doc.get("hub"))
        wheel, virtual = df.parse_wheel(doc.get("wheel")), df.parse_virtual(doc.get("virtual"))
    except ValueError as exc:
        raise MarkerSetError(str(path), str(exc)) from None
    for needed in plane.roles():
        if needed not in roles:
            raise MarkerSetError(str(path), f"role {needed!r} is needed by the {plane.kind} plane: list its label, "
                                            f"or choose another 'plane' definition ({', '.join(df.PLANE_KINDS)})")
    for needed in CHAIR_ROLES if hub.kind in ("chair", "fit") else ():
        if needed not in roles:
            raise MarkerSetError(str(path), f"role {needed!r} is needed by hub: {hub.kind} (the hub is fixed in the "
                                            f"chair frame): list its label, or choose hub: marker")
    rim_point = doc.get("rim_point", "wrist")
    if not isinstance(rim_point, str) or rim_point not in RIM_POINTS:
        raise MarkerSetError(str(path), f"rim_point must be one of {', '.join(RIM_POINTS)}, got {rim_point!r}")
    bad = [x for x in virtual if "." in x]
    if bad:
        raise MarkerSetError(str(path), f"virtual marker {bad[0]!r}: a dot is reserved for the definitions' "
                                        f"own markers (e.g. LHUB.chair)")
    return MarkerSet(name=str(doc.get("name", path.stem)), roles=roles, side=side, up_axis=up,
                     horizon_reference=ref, source=str(path), ignore_label_prefix=ignore_prefix, plane=plane,
                     hub=hub, wheel=wheel, virtual=virtual, rim_point=rim_point)


PREFIX_SEPARATOR = ":"
"""Between an asset or subject name and the marker's own label (``BodyL:C7``, ``Subject1:LELB``)."""


def bare_label(label: str) -> str:
    """``label`` without its asset or subject prefix (``BodyL:C7`` -> ``C7``)."""
    return label.rsplit(PREFIX_SEPARATOR, 1)[-1]


def label_lookup(markers: MarkerSet, labels: tuple[str, ...]) -> tuple[dict[str, str], dict[str, list[str]]]:
    """(marker-set label -> the trial's label that serves it, bare name -> the prefixed labels
    that share it). A label matches itself; with ``ignore_label_prefix`` also without its
    prefix, unless the bare name is itself a label or several prefixed labels share it (two
    assets with a ``Marker1`` each): such a name serves no role until the marker set names one in
    full."""
    lookup = {x: x for x in labels}
    shared: dict[str, list[str]] = {}
    if not markers.ignore_label_prefix:
        return lookup, shared
    by_bare: dict[str, list[str]] = {}
    for x in labels:
        if PREFIX_SEPARATOR in x:
            by_bare.setdefault(bare_label(x), []).append(x)
    for bare, full in by_bare.items():
        if bare in lookup:
            continue
        if len(full) > 1:
            shared[bare] = full
        else:
            lookup[bare] = full[0]
    return lookup, shared


@dataclass(frozen=True)
class RoleMap:
    """Result of matching a marker set to a trial: role -> marker index (absent roles omitted);
    ``reasons`` says why each unavailable role could not be served."""

    index: dict[str, int]
    label: dict[str, str]
    unavailable: tuple[str, ...]
    reasons: dict[str, str] = field(default_factory=dict)

    def has(self, role: str) -> bool:
        return role in self.index


def definition_labels(markers: MarkerSet) -> dict[str, str]:
    """Role -> the virtual label a definition serves it with (``LHUB.chair``, ``LRIM.cluster``)."""
    out = {}
    if markers.hub.kind != "marker":
        out[markers.role("HUB")] = f"{markers.role('HUB')}.{markers.hub.kind}"
    if markers.wheel.kind == "cluster":
        out[markers.role("RIM")] = f"{markers.role('RIM')}.cluster"
    return out


def resolve(markers: MarkerSet, trial: Trial) -> RoleMap:
    """Match roles to the trial's labels.

    The first candidate label that is present and has at least one valid sample serves the role
    (with ``ignore_label_prefix``, ``BodyL:C7`` serves a candidate ``C7``: :func:`label_lookup`).
    A hub or wheel served by a definition (:mod:`definitions`) is served by its virtual marker,
    which the trial must already hold (:func:`wheelchair_ros.analysis.virtual.with_virtual`).
    A role the plane needs raises :class:`MissingRoleError` (no label at all) or
    :class:`EmptyMarkerError` (label present, never valid), naming the other plane definitions.
    Any other role that cannot be served is listed in ``unavailable``, with its reason: it disables
    only what needs it.
    """
    index, label, reasons = {}, {}, {}
    lookup, shared = label_lookup(markers, trial.labels)
    defined = definition_labels(markers)
    wanted = dict(markers.roles)
    for role, virtual in defined.items():
        wanted[role] = RoleSpec((virtual,), wanted.get(role, RoleSpec((virtual,))).optional)
    if markers.wheel.kind == "none":
        wanted.pop(markers.role("RIM"), None)
        reasons[markers.role("RIM")] = "the marker set's wheel definition is none"
    hint = (f" (the {markers.plane.kind} plane needs it: choose another 'plane' definition in the marker set, "
            f"{', '.join(k for k in ('trunk', 'chair', 'lab') if k != markers.plane.kind)})")
    for role, spec in wanted.items():
        needed = role in markers.plane.roles()
        clash = [x for x in spec.labels if x in shared]
        if clash:
            full = shared[clash[0]]
            raise MarkerSetError(markers.source or markers.name,
                                 f"role {role!r}: with ignore_label_prefix, {', '.join(full)} all match "
                                 f"{clash[0]!r}: name the one to use in full (e.g. {full[0]!r})")
        present = [lookup[x] for x in spec.labels if x in lookup]
        usable = [x for x in present if trial.valid[:, trial.index(x)].any()]
        if usable:
            index[role], label[role] = trial.index(usable[0]), usable[0]
            continue
        prefixed = [x for x in trial.labels if bare_label(x) in spec.labels and x not in spec.labels]
        if prefixed and not markers.ignore_label_prefix:
            raise MarkerSetError(markers.source or markers.name,
                                 f"role {role!r}: the trial has {prefixed[0]!r}, a label with an asset or "
                                 f"subject prefix; set ignore_label_prefix: true in the marker set")
        if needed and present:
            raise EmptyMarkerError(role, present[0], hint)
        if needed:
            raise MissingRoleError(role, spec.labels, trial.labels, hint)
        reasons[role] = (f"label {present[0]} has no valid sample" if present
                         else f"none of its labels ({', '.join(spec.labels)}) is in the trial")
    unavailable = tuple(r for r in reasons if r not in index)
    return RoleMap(index=index, label=label, unavailable=unavailable, reasons=reasons)
