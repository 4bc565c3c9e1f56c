"""The subject's own athlete: segment lengths from the landmarks, masses from the body mass (thesis 4.5).

The thesis measured its athlete's segment lengths on the individual and took the masses and
centres of mass from Dempster's cadaver fractions of body mass (4.5, Tables 4.1-4.2). ``analyze``
does the same for the subject of a trial:

* **Lengths** (:func:`measure_lengths`): the median over the trial of the distance between the
  chain's joint centres (:func:`wheelchair_ros.analysis.angles.joint_centres`; thesis 3.1.1, 4.3.2):
  shoulder = the TUB role, elbow = the mean of LEP and MEP, wrist = the mean of RAD and ULN. The
  spread (5, 25, 75, 95 % points) goes into the report. A length whose roles the trial does not
  serve, or serves with one stand-in point for a pair (a glove centre for both styloids), is not
  measured; the athlete file's value is used and reported as such.
* **Masses** (:data:`MASS_TABLES`): ``--body-mass KG`` through a named table: the thesis's own
  Table 4.1 (Dempster 1955, the default) or de Leva (1996), which needs the sex. The hand (0.6 % in
  Table 4.1) is kept apart: the model's forearm ends at the wrist, which holds the pushrim (6.5.2),
  and Table 4.2's forearm (1.692 kg = 2.2 % of 76.9 kg) carries no hand. Without a body mass the
  masses are the athlete file's; a centre of mass keeps the file's fraction of the length.
* **Chair** values no marker gives (wheel mass and radius, chair mass, the free-wheel deceleration)
  come from the athlete file, a chair file (``--chair``: its ``wheel:`` section) or ``--set``. The
  pushrim radius, the wrist-hub distance on the rim, is measured: the fitted grip radius when the
  hub was fitted (:mod:`hubfit`), else the push detection's push distance (:mod:`cycles`). The hub
  position (parameters 2-3, 9.1) is the trial's median.

:func:`subject_athlete` gives a :class:`SubjectAthlete`: the athlete-file mapping (the layout of
``config/athlete_piston.yaml``, read by :func:`wheelchair_ros.model.config.load_config`), where each
value came from, and the :class:`~wheelchair_ros.analysis.energies.BodyParameters` of the energies.
Origins (:data:`ORIGINS`): ``measured`` (from the trial), ``option`` (a command-line value),
``table`` (body mass times a table's fraction), ``file`` (a file the user named), ``trial`` (a value
the trial file states) and ``assumed`` (the default athlete file: the thesis's athlete, not the
subject).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
import yaml

from wheelchair_ros.analysis.deceleration import KEY as DECELERATION_KEY
from wheelchair_ros.analysis.deceleration import FreeWheelDeceleration
from wheelchair_ros.analysis.errors import AnalysisError

if TYPE_CHECKING:          # the model package is imported when needed: the CLI reads this module's tables
    from wheelchair_ros.analysis.energies import BodyParameters
    from wheelchair_ros.model.config import BodyConfig

DEFAULT_ATHLETE = "athlete_piston"
ORIGINS = ("measured", "option", "table", "file", "trial", "assumed")
ARM = ("upper_arm", "forearm")
SEXES = ("female", "male")
MIN_FRAMES = 25
"""Frames with both joint centres a length needs at least (about 0.2 s at 120 Hz)."""
SPREAD_WARNING = 0.10
"""A length whose 5-95 % range exceeds this fraction of its median carries a warning (skin movement,
a misplaced or swapped landmark)."""
BODY_MASS_PLAUSIBLE = (20.0, 200.0)
"""kg: a body mass outside this range carries a warning (grams or pounds given for kilograms?)."""


# --------------------------------------------------------------------------- mass tables

@dataclass(frozen=True)
class SegmentFraction:
    """One segment of a mass table: ``mass`` as a fraction of body mass, ``com`` as a fraction of the
    segment length from its proximal end."""

    mass: float
    com: float


@dataclass(frozen=True)
class MassTable:
    """Segment fractions by sex (the key ``None`` when the table does not distinguish the sexes)."""

    name: str
    source: str
    fractions: Mapping[str | None, Mapping[str, SegmentFraction]]

    @property
    def needs_sex(self) -> bool:
        return None not in self.fractions

    def segments(self, sex: str | None) -> Mapping[str, SegmentFraction]:
        """The fractions for ``sex`` (refused when the table needs one and none, or an unknown one, is given)."""
        if not self.needs_sex:
            if sex is not None:
                raise AnalysisError(f"mass table {self.name}: does not distinguish the sexes; leave out --sex")
            return self.fractions[None]
        if sex not in self.fractions:
            raise AnalysisError(f"mass table {self.name}: needs the sex (--sex {' or --sex '.join(SEXES)}), "
                                f"got {sex!r}")
        return self.fractions[sex]


MASS_TABLES = {
    "thesis": MassTable(
        "thesis", "thesis Table 4.1 (Dempster 1955): upper arm 2.7 % with its centre of mass at 43.6 %, forearm "
                  "2.2 % at 43.0 %, hand 0.6 % at 50.6 % (kept apart), from the proximal end",
        {None: {"upper_arm": SegmentFraction(0.027, 0.436), "forearm": SegmentFraction(0.022, 0.430),
                "hand": SegmentFraction(0.006, 0.506)}}),
    # de Leva P. (1996) Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters. J Biomech
    # 29(9):1223-1230, Table 4: masses of body mass, centres of mass from the proximal joint centre
    # (upper arm SJC-EJC, forearm EJC-WJC, hand WJC to the 3rd metacarpale), the joint centres this chain
    # uses. Values as reproduced by the Visual3D wiki, "Adjusted Zatsiorsky-Seluyanov's segment inertia
    # parameters" (wiki.has-motion.com).
    "de_leva_1996": MassTable(
        "de_leva_1996", "de Leva (1996) J Biomech 29:1223, Table 4 (joint-centre based, by sex)",
        {"female": {"upper_arm": SegmentFraction(0.0255, 0.5754), "forearm": SegmentFraction(0.0138, 0.4559),
                    "hand": SegmentFraction(0.0056, 0.7474)},
         "male": {"upper_arm": SegmentFraction(0.0271, 0.5772), "forearm": SegmentFraction(0.0162, 0.4574),
                  "hand": SegmentFraction(0.0061, 0.7900)}}),
}
DEFAULT_TABLE = "thesis"


@dataclass(frozen=True)
class BodyMass:
    """``--body-mass KG`` through a named table (:data:`MASS_TABLES`), with the sex when it needs one."""

    kg: float
    table: str = DEFAULT_TABLE
    sex: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.kg, bool) or not isinstance(self.kg, (int, float)) or not (math.isfinite(self.kg)
                                                                                    and self.kg > 0):
            raise AnalysisError(f"--body-mass {self.kg!r}: the subject's body mass must be a positive number of "
                                f"kilograms (e.g. --body-mass 70)")
        if self.table not in MASS_TABLES:
            raise AnalysisError(f"--mass-table {self.table!r}: choose one of {', '.join(MASS_TABLES)}")
        MASS_TABLES[self.table].segments(self.sex)          # the sex the table needs

    @property
    def fractions(self) -> Mapping[str, SegmentFraction]:
        return MASS_TABLES[self.table].segments(self.sex)

    @property
    def described(self) -> str:
        sex = f", {self.sex}" if self.sex else ""
        return f"--body-mass {self.kg:g} kg ({self.table} table{sex})"

    def as_dict(self) -> dict[str, Any]:
        return {"body_mass_kg": self.kg, "table": self.table, "source": MASS_TABLES[self.table].source,
                **({"sex": self.sex} if self.sex else {})}


# --------------------------------------------------------------------------- measured lengths

JOINTS = {"shoulder": ("TUB",), "elbow": ("LEP", "MEP"), "wrist": ("RAD", "ULN")}
SEGMENT_JOINTS = {"upper_arm": ("shoulder", "elbow"), "forearm": ("elbow", "wrist")}
ROLE_MEANING = {"TUB": "greater tubercle of the humerus", "LEP": "lateral epicondyle", "MEP": "medial epicondyle",
                "RAD": "radius at the wrist", "ULN": "ulna at the wrist"}      # thesis 3.1, Figure 3.1


@dataclass(frozen=True)
class SegmentLength:
    """One segment's length measured over a trial (m), or why not (``reason``)."""

    segment: str
    points: str                     # which landmarks define the two joint centres
    median: float = math.nan
    percentiles: tuple[float, float, float, float] = (math.nan,) * 4   # 5, 25, 75, 95 %
    planar_median: float = math.nan  # the same distance in the sagittal plane (the planar model's view)
    frames: int = 0
    reason: str = ""                # why not measured ("" when measured)

    @property
    def measured(self) -> bool:
        return not self.reason

    @property
    def warning(self) -> str:
        """A note when the length varies more than :data:`SPREAD_WARNING` of itself over the trial."""
        if not self.measured:
            return ""
        p5, _, _, p95 = self.percentiles
        if p95 - p5 <= SPREAD_WARNING * self.median:
            return ""
        return (f"{self.segment} length varies {1000 * (p95 - p5):.0f} mm (5-95 %) over the trial, more than "
                f"{100 * SPREAD_WARNING:.0f} % of its {self.median:.4f} m median: check the landmarks "
                f"({self.points})")

    def as_dict(self) -> dict[str, Any]:
        if not self.measured:
            return {"measured": False, "points": self.points, "reason": self.reason}
        p5, p25, p75, p95 = (round(v, 5) for v in self.percentiles)
        return {"measured": True, "median_m": round(self.median, 5), "iqr_m": [p25, p75], "p5_p95_m": [p5, p95],
                "planar_median_m": round(self.planar_median, 5), "frames": self.frames, "points": self.points}


def _served_by(markers, roles, role: str) -> str:
    label = roles.label[role]
    parts = markers.virtual.get(label)
    return f"{label} (the mean of {', '.join(parts)})" if parts else label


def _joint(markers, roles, joint: str) -> tuple[tuple[str, ...], str, str]:
    """The roles of a joint centre, how they are served (for the report), and why it is not available."""
    names = tuple(markers.role(g) for g in JOINTS[joint])
    absent = [r for r in names if not roles.has(r)]
    what = " and ".join(f"{r} ({ROLE_MEANING[g]})" for r, g in zip(names, JOINTS[joint]))
    head = f"{joint} centre = {'the mean of ' if len(names) > 1 else ''}{what}"
    if absent:
        return names, head, f"{head}: {absent[0]} not served ({roles.reasons.get(absent[0], 'not in the marker set')})"
    served = [_served_by(markers, roles, r) for r in names]
    if len(names) > 1 and len({roles.label[r] for r in names}) == 1:
        return names, head, (f"{head}: both served by one point, {served[0]}, a stand-in rather than the "
                             f"landmarks' midpoint")
    return names, f"{head}, served by {' and '.join(served)}", ""


def measure_lengths(result, markers) -> dict[str, SegmentLength]:
    """Upper arm and forearm lengths from an :class:`~wheelchair_ros.analysis.pipeline.AnalysisResult`:
    the median over the frames where both joint centres are finite of their 3D distance, with its
    spread; a length needs :data:`MIN_FRAMES` such frames. ``points`` names the roles and the labels
    serving them (e.g. ``shoulder centre = LTUB (greater tubercle of the humerus), served by LACR``)."""
    roles, pos = result.roles, result.filtered
    centres, described, missing = {}, {}, {}
    for joint in JOINTS:
        names, described[joint], missing[joint] = _joint(markers, roles, joint)
        if not missing[joint]:
            centres[joint] = np.mean([pos[:, roles.index[r]] for r in names], axis=0)
    out = {}
    for seg, (prox, dist) in SEGMENT_JOINTS.items():
        points = f"{described[prox]}; {described[dist]}"
        why = "; ".join(m for m in (missing[prox], missing[dist]) if m)
        if why:
            out[seg] = SegmentLength(seg, points, reason=why)
            continue
        d = np.linalg.norm(centres[dist] - centres[prox], axis=-1)
        ok = np.isfinite(d)
        if ok.sum() < MIN_FRAMES:
            out[seg] = SegmentLength(seg, points, frames=int(ok.sum()),
                                     reason=f"only {int(ok.sum())} frames with both joint centres (need {MIN_FRAMES})")
            continue
        planar = np.linalg.norm(result.points2d[dist] - result.points2d[prox], axis=-1)
        out[seg] = SegmentLength(seg, points, median=float(np.median(d[ok])),
                                 percentiles=tuple(float(v) for v in np.percentile(d[ok], (5, 25, 75, 95))),
                                 planar_median=float(np.nanmedian(planar[ok])), frames=int(ok.sum()))
    return out


# --------------------------------------------------------------------------- the athlete file

@dataclass(frozen=True)
class Sourced:
    """A value of the subject's athlete and where it came from (``origin`` one of :data:`ORIGINS`)."""

    value: Any
    origin: str
    source: str
    file: str = ""          # the file it was read from (origins file and assumed)

    def as_dict(self) -> dict[str, Any]:
        v = round(self.value, 6) if isinstance(self.value, float) else self.value
        return {"value": v, "origin": self.origin, "source": self.source, **({"file": self.file} if self.file else {})}


@dataclass(frozen=True)
class AthleteSpec:
    """What the command line says about the athlete: the athlete file (``given``: named by the user,
    else the default thesis athlete), a chair file, a body mass, chair values (``wheel`` keys ->
    number, from ``--set wheel.KEY=X``) and the ``--set`` deceleration."""

    athlete: str = DEFAULT_ATHLETE
    given: bool = False
    chair: str | None = None
    body_mass: BodyMass | None = None
    wheel: Mapping[str, float] = field(default_factory=dict)
    deceleration: FreeWheelDeceleration | None = None


CHAIR_KEYS = ("mass", "radius", "chair_mass", "rest_mass", "pushrim_radius", "attached_to", DECELERATION_KEY, "hub")
SET_KEYS = {"wheel.mass": "kg", "wheel.radius": "m", "wheel.chair_mass": "kg"}
"""The chair values ``--set`` takes (besides the free-wheel deceleration), with their units."""


@dataclass(frozen=True)
class SubjectAthlete:
    """The subject's athlete: ``data`` (the athlete-file mapping), ``config`` (it, validated),
    ``values`` (dotted key -> :class:`Sourced`), ``lengths`` (as measured, when measured) and
    ``notes`` (what the user should know: values assumed, warnings)."""

    data: Mapping[str, Any]
    config: BodyConfig
    params: BodyParameters
    values: Mapping[str, Sourced]
    lengths: Mapping[str, SegmentLength] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    hand_kg: float | None = None         # the hand's mass, kept apart (not in the forearm)
    athlete_file: str = ""               # the athlete file the values not measured or given come from
    body_mass: BodyMass | None = None    # --body-mass through its table, when given
    default_file: bool = True            # the athlete file is the default (the thesis's athlete), not named

    def by_origin(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for key, v in self.values.items():
            out.setdefault(v.origin, []).append(key)
        return out

    def report(self) -> dict[str, Any]:
        """report.yaml's ``athlete`` section."""
        return {"athlete_file": self.athlete_file, "athlete_file_is_default": self.default_file,
                "values": {k: v.as_dict() for k, v in self.values.items()},
                "lengths": {k: v.as_dict() for k, v in self.lengths.items()},
                "mass_table": self.body_mass.as_dict() if self.body_mass else None,
                "origins": self.by_origin(),
                **({"hand_kept_apart_kg": round(self.hand_kg, 4)} if self.hand_kg is not None else {}),
                "notes": list(self.notes)}

    def note(self) -> str:
        """One line: which values were measured, taken from which file or option, and assumed."""
        groups = self.by_origin()
        parts = []
        for origin in ORIGINS:
            keys = groups.get(origin, [])
            if not keys:
                continue
            sources = sorted({self.values[k].file for k in keys if self.values[k].file})
            tail = f" (from {'; '.join(sources)})" if sources else ""
            if origin == "assumed" and self.default_file:
                tail = f" (from {self.athlete_file}, the default: the thesis's athlete, not the subject)"
            parts.append(f"{origin}: {', '.join(keys)}{tail}")
        lengths = [f"{name} {m.median:.4f} m (IQR {m.percentiles[1]:.4f}-{m.percentiles[2]:.4f}, {m.frames} frames)"
                   for name, m in self.lengths.items() if m.measured]
        return "athlete: " + "; ".join(parts) + (f"; lengths measured: {', '.join(lengths)}" if lengths else "")

    def write(self, out: str | Path) -> Path:
        """``out/athlete.yaml``, in the athlete file's layout, each value's origin in its header; its path."""
        path = Path(out) / "athlete.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        head = ["# The subject's athlete and chair, written by `wheelchair-ros analyze` (wheelchair_ros.analysis.athlete).",
                "# Read by `solve` (stroke_parameters.yaml's `system`) and `analyze --athlete`. Units: SI; degrees where",
                "# the key ends in _deg. Where each value came from (measured | option | table | file | trial | assumed):"]
        head += [f"#   {k} = {_shown(v.value)}: {v.origin}, {v.source}" for k, v in self.values.items()]
        if self.hand_kg is not None:
            head.append(f"# The hand ({self.hand_kg:.3f} kg) is kept apart: the model's forearm ends at the wrist.")
        head += [f"# NOTE: {n}" for n in self.notes]
        origins = {"origins": {origin: keys for origin, keys in self.by_origin().items()}}   # solve labels them
        path.write_text("\n".join(head) + "\n" + yaml.safe_dump(_plain({**self.data, **origins}, digits=9),
                                                                 sort_keys=False))
        return path


def _shown(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _plain(value: Any, digits: int | None = None) -> Any:
    """Plain YAML types (numpy scalars to Python, tuples to lists), floats rounded to ``digits`` decimals."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, digits) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and digits is not None:
        return round(value, digits)
    return value


def _read_mapping(name: str, what: str) -> tuple[dict[str, Any], str]:
    from wheelchair_ros.model.config import read_mapping

    data, path = read_mapping(name, what)
    return data, str(path)


def _chair(name: str) -> tuple[dict[str, Any], str]:
    """The ``wheel:`` section of a chair file (the athlete file's layout); unknown keys refused."""
    from wheelchair_ros.model.errors import ConfigError

    data, path = _read_mapping(name, "chair")
    wheel = data.get("wheel")
    if not isinstance(wheel, Mapping) or not wheel:
        raise ConfigError(f"{path}: a chair file states the chair under 'wheel:' (keys {', '.join(CHAIR_KEYS)}), "
                          f"as config/athlete_piston.yaml does")
    unknown = [str(k) for k in wheel if k not in CHAIR_KEYS]
    if unknown:
        raise ConfigError(f"{path}: unknown wheel key(s) {', '.join(map(repr, unknown))}; known: {', '.join(CHAIR_KEYS)}")
    return dict(wheel), path


def _segment(data: dict[str, Any], name: str) -> dict[str, Any]:
    for s in data.get("segments") or ():
        if isinstance(s, Mapping) and s.get("name") == name:
            return s
    raise AnalysisError(f"athlete file: no segment {name!r} (the analysis needs upper_arm and forearm)")


def build(spec: AthleteSpec, *, lengths: Mapping[str, SegmentLength] | None = None,
          pushrim: Sourced | None = None, hub: tuple[Sourced, Sourced] | None = None,
          deceleration: FreeWheelDeceleration | None = None, name: str | None = None) -> SubjectAthlete:
    """The subject's athlete from ``spec`` and what the trial measured (``lengths``, the pushrim radius,
    the hub distance and angle, the deceleration the analysis resolved); see the module docstring.
    Before the analysis (no measurements) it gives the parameters the energies start from."""
    from wheelchair_ros.analysis.energies import BodyParameters
    from wheelchair_ros.model.config import parse_config

    base, base_path = _read_mapping(spec.athlete, "athlete")
    file_cfg = parse_config(base, source=base_path)              # the file as given is valid
    data = copy.deepcopy(base)
    data["name"] = name or f"subject_{Path(base_path).stem}"
    file_origin = "file" if spec.given else "assumed"
    file_src = base_path
    values: dict[str, Sourced] = {}
    notes: list[str] = []
    hand = None
    bm = spec.body_mass
    if bm is not None:
        data["body_mass"] = float(bm.kg)
        values["body_mass"] = Sourced(float(bm.kg), "option", "--body-mass")
        lo, hi = BODY_MASS_PLAUSIBLE
        if not lo <= bm.kg <= hi:
            notes.append(f"--body-mass {bm.kg:g} kg is outside {lo:g}-{hi:g} kg: is it in kilograms?")
        hand = bm.fractions["hand"].mass * bm.kg
    else:
        values["body_mass"] = Sourced(float(data["body_mass"]), file_origin, file_src, base_path)
    lengths = lengths or {}
    for seg_name in ARM:
        seg = _segment(data, seg_name)
        orig = file_cfg.segment(seg_name)
        measured = lengths.get(seg_name)
        if measured is not None and measured.measured and not spec.given:
            length = measured.median
            values[f"{seg_name}.length"] = Sourced(length, "measured", f"median over {measured.frames} frames, "
                                                   f"{measured.points}")
        else:
            length = orig.length
            if measured is not None and measured.measured:
                src = (f"{file_src} (--athlete wins; measured {measured.median:.4f} m, "
                       f"{1000 * (measured.median - length):+.1f} mm)")
            elif measured is not None:
                src = f"{file_src} (not measured: {measured.reason})"
            else:
                src = file_src
            values[f"{seg_name}.length"] = Sourced(length, file_origin, src, base_path)
        seg["length"] = float(length)
        for key in ("mass_fraction", "share", "com_fraction"):
            seg.pop(key, None)
        if bm is not None:
            f = bm.fractions[seg_name]
            seg["mass"] = f.mass * bm.kg
            seg["com"] = f.com * length
            values[f"{seg_name}.mass"] = Sourced(seg["mass"], "table", f"{f.mass * 100:g} % of {bm.described}")
            values[f"{seg_name}.com"] = Sourced(seg["com"], "table", f"{f.com * 100:g} % of the length ({bm.table} table)")
        else:
            seg["mass"] = orig.mass
            seg["com"] = orig.com / orig.length * length
            values[f"{seg_name}.mass"] = Sourced(orig.mass, file_origin, file_src, base_path)
            values[f"{seg_name}.com"] = Sourced(seg["com"], file_origin,
                                                f"{100 * orig.com / orig.length:.1f} % of the length ({orig.com:g} m of "
                                                f"{orig.length:g} m in {file_src})", base_path)
        for key in ("proximal_radius", "distal_radius"):
            if key in seg:
                values[f"{seg_name}.{key}"] = Sourced(float(seg[key]), file_origin, file_src, base_path)
    wheel = dict(data.get("wheel") or {})
    wheel_src = {k: (file_origin, file_src, base_path) for k in wheel}
    if spec.chair:
        chair, chair_path = _chair(spec.chair)
        wheel.update(chair)
        wheel_src.update({k: ("file", chair_path, chair_path) for k in chair})
    for key, value in spec.wheel.items():
        wheel[key.removeprefix("wheel.")] = float(value)
        wheel_src[key.removeprefix("wheel.")] = ("option", f"--set {key}", "")
    for key in ("mass", "radius", "chair_mass", "rest_mass"):
        if key in wheel:
            values[f"wheel.{key}"] = Sourced(float(wheel[key]), *wheel_src[key])
    if pushrim is not None:
        wheel["pushrim_radius"] = float(pushrim.value)
        values["wheel.pushrim_radius"] = pushrim
        if pushrim.origin == "assumed":
            notes.append(f"pushrim radius {pushrim.value:.4f} m assumed: {pushrim.source}")
    elif "pushrim_radius" in wheel:
        values["wheel.pushrim_radius"] = Sourced(float(wheel["pushrim_radius"]), *wheel_src["pushrim_radius"])
    decel = spec.deceleration or deceleration
    if decel is None and DECELERATION_KEY in wheel:
        decel = FreeWheelDeceleration.from_text(wheel[DECELERATION_KEY], origin="athlete",
                                                source=f"{wheel_src[DECELERATION_KEY][1]} (wheel.{DECELERATION_KEY})")
        wheel_decel_src = wheel_src[DECELERATION_KEY]
    else:
        wheel_decel_src = None
    if decel is None:
        wheel.pop(DECELERATION_KEY, None)
        notes.append(f"no free-wheel deceleration (wheel.{DECELERATION_KEY}) stated: the model's recovery wheel "
                     f"coasts without one; give it with --set {DECELERATION_KEY}=X or a chair file (--chair)")
    else:
        wheel[DECELERATION_KEY] = round(math.degrees(decel.value), 9)
        where = ((decel.origin, decel.source, "") if decel.origin in ("option", "trial") else
                 wheel_decel_src or wheel_src.get(DECELERATION_KEY, (file_origin, decel.source, base_path)))
        values[f"wheel.{DECELERATION_KEY}"] = Sourced(wheel[DECELERATION_KEY], *where)
    if hub is not None and isinstance(wheel.get("hub"), Mapping):
        root = file_cfg.segments[0].name
        if root == "upper_arm":
            wheel["hub"] = {**wheel["hub"], "distance": float(hub[0].value), "angle_deg": float(hub[1].value)}
            values["wheel.hub.distance"], values["wheel.hub.angle_deg"] = hub
        else:
            notes.append(f"hub position kept from {file_src}: its model origin is the {root}, not the shoulder the "
                         f"measured hub distance is taken from")
    if isinstance(wheel.get("hub"), Mapping) and "wheel.hub.distance" not in values:
        origin, src, path = wheel_src.get("hub", (file_origin, file_src, base_path))
        if lengths and hub is None:              # after an analysis: say why the trial did not give it
            src += " (not measured: no cycle gave the hub distance and angle, parameters 2-3)"
        for key in ("distance", "angle_deg"):
            if key in wheel["hub"]:
                values[f"wheel.hub.{key}"] = Sourced(float(wheel["hub"][key]), origin, src, path)
    data["wheel"] = wheel
    ignored = [f"{s} {lengths[s].median:.4f} m" for s in ARM if spec.given and s in lengths and lengths[s].measured]
    if ignored:
        notes.append(f"--athlete {spec.athlete}: its segment lengths are used, not the measured {', '.join(ignored)}; "
                     f"leave out --athlete to use the measured ones")
    cfg = parse_config(data, default_name=data["name"], source=f"the subject's athlete from {base_path}")
    params = replace(BodyParameters.from_config(cfg), free_wheel_deceleration=decel)
    return SubjectAthlete(data=data, config=cfg, params=params, values=values, lengths=dict(lengths),
                          notes=tuple(notes), hand_kg=hand, athlete_file=base_path, body_mass=bm,
                          default_file=not spec.given)


def _pushrim(result, *, given: bool, fallback: float, file: str) -> Sourced:
    """The pushrim radius (the wrist-hub distance on the rim, the model's R_p): the analysis's
    (:attr:`pipeline.AnalysisResult.pushrim_radius`: measured, or given with --push-distance), else the
    athlete file's, labelled assumed. With a fitted hub the fit's grip radius is the radius of what
    rides the rim (the wrist, or the hand), reported with the fit."""
    d = float(result.pushrim_radius)
    if math.isfinite(d):
        if given:
            return Sourced(d, "option", "--push-distance")
        return Sourced(d, "measured", result.pushrim_radius_source)
    return Sourced(float(fallback), "assumed", f"not measured ({result.pushes.message or 'no pushes'}); "
                                               f"the athlete file's value", file)


def subject_athlete(result, markers, spec: AthleteSpec, *, push_distance_given: bool = False) -> SubjectAthlete:
    """The subject's athlete after an analysis: :func:`build` with the lengths measured from ``result``
    (:func:`measure_lengths`), its pushrim radius, the median hub distance and angle of its cycles and
    the deceleration the analysis used."""
    from wheelchair_ros.analysis import deceleration
    from wheelchair_ros.analysis.report.tables import median_clinical_parameters

    lengths = measure_lengths(result, markers)
    base = build(spec)
    hub = None
    median = median_clinical_parameters(result)
    if median is not None and math.isfinite(median.hub_distance) and math.isfinite(median.hub_angle):
        src = f"median over {len(result.cycles)} cycles (clinical parameters 2-3, thesis 9.1)"
        hub = (Sourced(float(median.hub_distance), "measured", src),
               Sourced(math.degrees(median.hub_angle), "measured", src))
    subject = build(spec, lengths=lengths, hub=hub, name=f"subject_{Path(str(result.trial.source)).stem}",
                    pushrim=_pushrim(result, given=push_distance_given,
                                     fallback=base.config.wheel.pushrim_radius, file=base.athlete_file),
                    deceleration=deceleration.resolve(result.trial, base.params.free_wheel_deceleration))
    notes = list(subject.notes)
    for seg, m in lengths.items():
        if not m.measured:
            used = subject.values[f"{seg}.length"]
            notes.append(f"{seg} length not measured ({m.reason}); {used.value:.4f} m {used.origin} from "
                         f"{subject.athlete_file}")
        elif m.warning:
            notes.append(m.warning)
    from wheelchair_ros.analysis.availability import WHEEL
    if not result.availability.can(WHEEL):
        notes.append(f"wheel speed (parameter 1) not measured: {result.availability.not_computed[WHEEL]}; give it to "
                     f"solve with --set wheel_speed_deg_s=X")
    if spec.body_mass is None:
        notes.append(f"segment masses from the athlete file {subject.athlete_file} (its {subject.values['body_mass'].value:g} "
                     f"kg body mass); for the subject's, give --body-mass KG")
    return replace(subject, notes=tuple(notes))


def append_report(report: str | Path, subject: SubjectAthlete) -> None:
    """Add the ``athlete`` section to a report.yaml already written."""
    path = Path(report)
    with open(path, "a") as fh:
        fh.write(yaml.safe_dump({"athlete": _plain(subject.report())}, sort_keys=False))
