"""System description from YAML: the segment tree, the wheel and the fixed hub (thesis 6.2-6.3).

A configuration file (see ``config/athlete_piston.yaml``) lists the body segments root first, or
in any order where each parent is listed somewhere. Each segment gives its length and its mass
either explicitly (``mass``, kg) or as a Dempster fraction of body mass (``mass_fraction``, Table
4.1, optionally times ``share``, e.g. 0.5 for one side of the trunk); its centre of mass either as a
distance from the proximal end (``com``, m) or as a fraction of the length (``com_fraction``). The
root segment says which of its ends is the model origin (``origin_end``: proximal or distal). The
wheel is a uniform disk with its own wheel radius (inertia, distance travelled) and pushrim
radius (the push chain), attached during push to the distal end of ``attached_to``. Angles in the
file are degrees (keys ending in ``_deg``; the wheel's ``free_wheel_deceleration_deg_s2`` is in
deg/s^2); everything the loader returns is SI, radians.

Files are read through :mod:`wheelchair_ros.yamlsafe` (size, depth and alias bounds); every
problem raises :class:`~wheelchair_ros.model.errors.ConfigError` naming the file. A
:class:`BodyConfig` names what it was read from (``source``: the file's path, or what the caller
says, e.g. ``config_yaml``).
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Any, Mapping

from wheelchair_ros.model.errors import ConfigError, InvalidParameterError, UnknownSegmentError

FREE_DECELERATION_KEY = "free_wheel_deceleration_deg_s2"
"""The wheel's key for the coasting wheel's constant deceleration (deg/s^2, Eq. 3.1), read by the model
and the analysis alike."""


@dataclass(frozen=True)
class SegmentSpec:
    """One body segment: a point mass at ``com`` from the proximal end (thesis 6.2)."""

    name: str
    parent: str | None
    length: float
    mass: float
    com: float
    origin_end: str = "proximal"
    joint_viscosity: float = 0.0
    proximal_radius: float | None = None
    distal_radius: float | None = None


@dataclass(frozen=True)
class JointRangeSpec:
    """Anatomical range of the joint between ``proximal`` and its child ``distal`` (radians)."""

    proximal: str
    distal: str
    minimum: float
    maximum: float


@dataclass(frozen=True)
class WheelSpec:
    """The half chair as one uniform disk plus the hub point mass (thesis 6.3, Table 4.3).

    ``hub_mass`` is m_wh + m_rest / 2; ``hub_distance`` / ``hub_angle`` place the fixed hub relative
    to the model origin (D and theta_hub of 6.5.2); ``free_deceleration`` (rad/s^2) is the
    coasting wheel's constant deceleration (Eq. 3.1), the file's ``free_wheel_deceleration_deg_s2``;
    a file that does not state it gives 0 here (no rolling resistance in the model) and
    ``free_deceleration_stated`` False, so the analysis reports parameter 1's Eq. 3.1 form
    unavailable instead of assuming a value (:mod:`wheelchair_ros.analysis.deceleration`).
    """

    mass: float
    radius: float
    pushrim_radius: float
    hub_mass: float
    attached_to: str
    hub_distance: float
    hub_angle: float
    free_deceleration: float
    free_deceleration_stated: bool = True


@dataclass(frozen=True)
class BodyConfig:
    """A validated system description: the segment tree and (optionally) the wheel."""

    name: str
    body_mass: float
    gravity: float
    segments: tuple[SegmentSpec, ...]
    wheel: WheelSpec | None
    joint_ranges: tuple[JointRangeSpec, ...] = ()
    source: str = ""
    """Where the description came from: the file's path, or e.g. ``config_yaml`` (a request's text)."""

    @property
    def segment_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.segments)

    def segment(self, name: str) -> SegmentSpec:
        for s in self.segments:
            if s.name == name:
                return s
        raise UnknownSegmentError(name, self.segment_names)


def config_path(name: str | pathlib.Path) -> pathlib.Path:
    """A configuration: a bare name (``.yaml`` optional) from the installed ``config/``, a path as
    typed (:func:`wheelchair_ros.share.config_file`; never a bare name from the working directory)."""
    from wheelchair_ros.share import DataNotFoundError, config_file

    try:
        return config_file(name)
    except DataNotFoundError as exc:
        raise ConfigError(str(exc)) from None


def load_config(source: str | pathlib.Path | Mapping[str, Any]) -> BodyConfig:
    """Read and validate a system description from a YAML path, a config name or a mapping."""
    if isinstance(source, Mapping):
        return parse_config(source)
    data, path = read_mapping(source)
    return parse_config(data, default_name=path.stem, source=str(path))


def read_mapping(name, what: str = "configuration") -> tuple[dict[str, Any], pathlib.Path]:
    """The YAML mapping of a config name or path (through :mod:`wheelchair_ros.yamlsafe`) and its path."""
    from wheelchair_ros.yamlsafe import YamlError, read_yaml

    path = config_path(name)
    try:
        data = read_yaml(path)
    except YamlError as exc:
        raise ConfigError(str(exc)) from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: the {what} file's top level must be a mapping, got {type(data).__name__}")
    return dict(data), path


def _number(where: str, data: Mapping[str, Any], key: str, *, sign: str = "positive",
            default: float | None = None) -> float:
    """A finite number; ``sign`` is "positive", "nonnegative" or "any"."""
    if key not in data:
        if default is None:
            raise ConfigError(f"{where}: missing required key {key!r}")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidParameterError(f"{where}.{key}", value, "must be a number")
    try:
        value = float(value)
    except OverflowError:          # an integer beyond the float range
        value = math.inf
    if not math.isfinite(value):
        raise InvalidParameterError(f"{where}.{key}", value, "must be finite")
    if sign == "positive" and not value > 0.0:
        raise InvalidParameterError(f"{where}.{key}", value, "must be positive")
    if sign == "nonnegative" and value < 0.0:
        raise InvalidParameterError(f"{where}.{key}", value, "must not be negative")
    return value


def _mapping(where: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: expected a mapping of keys, got {value!r}")
    return value


def _segment(data: Mapping[str, Any], body_mass: float) -> SegmentSpec:
    if not isinstance(data, Mapping) or "name" not in data:
        raise ConfigError(f"each segment must be a mapping with a 'name'; got {data!r}")
    name = str(data["name"])
    where = f"segments.{name}"
    length = _number(where, data, "length")
    if "mass" in data:
        mass = _number(where, data, "mass")
    elif "mass_fraction" in data:
        mass = (_number(where, data, "mass_fraction") * _number(where, data, "share", default=1.0)
                * body_mass)
    else:
        raise ConfigError(f"{where}: give 'mass' (kg) or 'mass_fraction' (of body mass)")
    if "com" in data:
        com = _number(where, data, "com")
    elif "com_fraction" in data:
        com = _number(where, data, "com_fraction") * length
    else:
        raise ConfigError(f"{where}: give 'com' (m from proximal end) or 'com_fraction'")
    if com > length:
        raise InvalidParameterError(f"{where}.com", com, f"must not exceed the length {length}")
    origin_end = str(data.get("origin_end", "proximal"))
    if origin_end not in ("proximal", "distal"):
        raise InvalidParameterError(f"{where}.origin_end", origin_end, "must be proximal or distal")
    if origin_end == "distal" and not com < length:
        # the point mass would sit on the origin and the segment would carry no inertia
        raise InvalidParameterError(f"{where}.com", com, "must be below the length when the "
                                    "origin is the distal end")
    parent = data.get("parent")
    radii = {k: (_number(where, data, k) if k in data else None)
             for k in ("proximal_radius", "distal_radius")}
    return SegmentSpec(name=name, parent=None if parent is None else str(parent), length=length,
                       mass=mass, com=com, origin_end=origin_end,
                       joint_viscosity=_number(where, data, "joint_viscosity", sign="nonnegative",
                                               default=0.0), **radii)


def _tree_order(segments: list[SegmentSpec]) -> tuple[SegmentSpec, ...]:
    """Parents before children, otherwise in file order; exactly one root."""
    names = [s.name for s in segments]
    if len(set(names)) != len(names):
        raise ConfigError(f"duplicate segment names in {names}")
    for s in segments:
        if s.parent is not None and s.parent not in names:
            raise UnknownSegmentError(s.parent, names)
    roots = [s.name for s in segments if s.parent is None]
    if len(roots) != 1:
        raise ConfigError(f"need exactly one root segment (parent: null); got {roots}")
    ordered: list[SegmentSpec] = []
    placed: set[str] = set()
    while len(ordered) < len(segments):
        ready = [s for s in segments
                 if s.name not in placed and (s.parent is None or s.parent in placed)]
        if not ready:
            raise ConfigError(f"segment tree has a cycle among {sorted(set(names) - placed)}")
        for s in ready:
            ordered.append(s)
            placed.add(s.name)
    return tuple(ordered)


def parse_config(data: Mapping[str, Any], default_name: str = "system", source: str = "") -> BodyConfig:
    """Validate a configuration mapping (the parsed YAML) into a :class:`BodyConfig`; ``source``
    says where it came from (kept in :attr:`BodyConfig.source`)."""
    if not isinstance(data.get("segments"), list) or not data["segments"]:
        raise ConfigError("configuration needs a non-empty 'segments' list")
    body_mass = _number("config", data, "body_mass")
    gravity = _number("config", data, "gravity", default=9.81)
    segments = _tree_order([_segment(s, body_mass) for s in data["segments"]])
    names = [s.name for s in segments]
    wheel = None
    if data.get("wheel") is not None:
        w = _mapping("wheel", data["wheel"])
        attached = str(w.get("attached_to", segments[-1].name))
        if attached not in names:
            raise UnknownSegmentError(attached, names)
        if "free_deceleration_deg" in w:
            raise ConfigError(f"wheel.free_deceleration_deg: renamed {FREE_DECELERATION_KEY} (deg/s^2, Eq. 3.1)")
        mass = _number("wheel", w, "mass")
        hub = _mapping("wheel.hub", w.get("hub") or {})
        seg_total = sum(s.mass for s in segments) + mass
        if "rest_mass" in w:
            rest = _number("wheel", w, "rest_mass", sign="nonnegative")
        else:
            # Thesis 6.3: the athlete/chair mass not carried by the modelled segments of both
            # sides (symmetric stroke), half of it at each hub.
            rest = body_mass + _number("wheel", w, "chair_mass", sign="nonnegative", default=0.0) \
                - 2.0 * seg_total
            if rest < 0.0:
                raise InvalidParameterError("wheel.rest_mass", rest,
                                            "body + chair mass is less than the modelled segments")
        wheel = WheelSpec(
            mass=mass, radius=_number("wheel", w, "radius"),
            pushrim_radius=_number("wheel", w, "pushrim_radius"), hub_mass=mass + 0.5 * rest,
            attached_to=attached, hub_distance=_number("wheel.hub", hub, "distance"),
            hub_angle=math.radians(_number("wheel.hub", hub, "angle_deg", sign="any")),
            free_deceleration=math.radians(_number("wheel", w, FREE_DECELERATION_KEY,
                                                   sign="nonnegative", default=0.0)),
            free_deceleration_stated=FREE_DECELERATION_KEY in w)
    ranges = []
    if not isinstance(data.get("joint_ranges") or [], list):
        raise ConfigError(f"joint_ranges: expected a list of ranges, got {type(data['joint_ranges']).__name__}")
    for r in data.get("joint_ranges") or ():
        r = _mapping("joint_ranges entry", r)
        for key in ("proximal", "distal"):
            if r.get(key) not in names:
                raise UnknownSegmentError(str(r.get(key)), names)
        distal = segments[names.index(r["distal"])]
        if distal.parent != r["proximal"]:
            raise ConfigError(f"joint range: {r['distal']!r} is not a child of {r['proximal']!r}")
        lo = _number("joint_ranges", r, "min_deg", sign="any")
        hi = _number("joint_ranges", r, "max_deg", sign="any")
        if not lo < hi:
            raise InvalidParameterError("joint_ranges.min_deg", lo, f"must be below max_deg {hi}")
        ranges.append(JointRangeSpec(r["proximal"], r["distal"], math.radians(lo),
                                     math.radians(hi)))
    return BodyConfig(name=str(data.get("name", default_name)), body_mass=body_mass,
                      gravity=gravity, segments=segments, wheel=wheel, joint_ranges=tuple(ranges), source=source)
