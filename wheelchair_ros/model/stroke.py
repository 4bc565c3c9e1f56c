"""The three-phase stroke of thesis 9.1-9.2: Release 1, Release 2 and Push, assembled into a cycle.

Library entry point (used by the CLI and by the ROS service nodes)::

    from wheelchair_ros.model.stroke import solve_stroke, load_stroke_parameters
    params = load_stroke_parameters("piston_cycle_1.yaml")      # or StrokeParameters(...)
    result = solve_stroke(params)                               # -> StrokeResult
    result.success, result.status, result.message, result.ledger.table(), result.phases["release1"].v0
    result.trajectory(500)                                      # dense cycle, Figures 9.5-9.9

``solve_stroke(params, *, system_config=None, guess=None, systems=None)``: ``system_config`` is
a :class:`~wheelchair_ros.model.BodyConfig`, a path or a config name (default: ``params.system``);
``guess`` a neighbouring :class:`StrokeResult` whose velocities seed every phase (continuation,
e.g. in the Table 9.2 grid); ``systems`` reuses :func:`build_systems` output (one per thread).
Bad parameters raise :class:`~wheelchair_ros.model.clinical.StrokeParameterError`; a phase that
does not converge gives ``success = False`` (``status`` PART_FAILED, :mod:`wheelchair_ros.results`)
and a message naming the phase and the parameters that set it (nothing raises, nothing hangs); a
SciPy or NumPy failure inside a phase (e.g. a root finder meeting a NaN) is that phase's failure,
with a message saying what stopped it (:func:`.bvp.guarded`).  A wrist that cannot reach the rim
raises :class:`~wheelchair_ros.model.clinical.UnreachableRimError` naming the arm lengths, the hub,
the pushrim radius and where the lengths came from (:func:`explain_unreachable`); a parameter file
that lacks parameters raises :class:`MissingParametersError` listing each with ``--set NAME=VALUE``.  ``result.as_dict()`` is the JSON form.

The default lock rule (``min_cost``) scans the family, locates its edge (where the elbow reaches
the limit with zero speed: no lock loss) with Brent's method and refines an interior minimum with a
bounded Brent search; for the Piston-Cycle-1 parameters the minimum is the edge (lock about
0.017 s after release, lock loss about 0 J), for short Release 1 times with a high end angle it can
be the end of the phase.  The section 9.2 text's 0.374 J lock loss is another member of the family
(lock about 0.12 s); set ``lock_time_s`` to choose a member explicitly.  :func:`lock_family`
solves one stroke per lock time across the family (lock loss, muscle energy, cost per member, plus
the rule's choice) so that the family is visible (``wheelchair-ros solve --lock-family``).

Modelling choices (each is named in ``result.notes``):

* cycle order Push -> Release 1 -> Release 2; the boundary configurations come from
  :mod:`.clinical` (inverse kinematics onto the pushrim with the configured R_p, elbow-lock
  relation for the end of Release 1);
* Push is shot in its one free coordinate (a tangent-space speed aimed at the release wheel angle);
  a zero-length Push is the bare projection (contact = release angle);
* Release 2 is a free-arm BVP, solved by multiple shooting from the straight line, with
  solve_bvp relaxation as the fallback;
* Release 1 is free motion until the elbow reaches its limit (armed from inside when the release
  elbow is already past it, policy ``arm_from_inside``; ``strict`` refuses), the lock impact
  (projection 8.18), then the locked arm.  Its end lies on the lock manifold, so the lock time
  indexes a one-parameter family (docs/modelling-choices.md#lock-rule): ``params.lock_time_s`` fixes it, the
  default picks the member of least stroke muscle energy (rule ``min_cost``);
* the free wheel decelerates at the configured constant rate in recovery; during Push the model
  core's resistive torque acts on the coupled wheel; dE = dKE at every jump (docs/modelling-choices.md#ledger-choices).
"""

from __future__ import annotations

import math
import pathlib
import re
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.optimize import minimize_scalar

from wheelchair_ros.model import (BodyConfig, ConfigError, FixedHub, JointLimit, QuadraticForm, arm_system,
                                  config_path, fast, impact, kinetic_energy, load_config, mass_matrix,
                                  project_velocity, push_system, recovery_system, tangent_basis)
from wheelchair_ros.model.bvp import (SEARCH_RTOL, TIGHT_RTOL, Arc, CompiledSystem, LinearLimit, LockShooting,
                                      PhaseSolution, SearchJudgement, SearchRun, guarded, relax_constrained,
                                      relax_free, relax_locked, shoot_constrained, shoot_free)
from wheelchair_ros.model.clinical import (ArmGeometry, BoundaryConfigurations, StrokeParameterError,
                                           StrokeParameters, UnreachableRimError, boundary_configurations,
                                           unmeasured_reasons)
from wheelchair_ros.model.integrate import STATUS_LIMIT, Flow, entry_point, kernel_array
from wheelchair_ros.model.ledger import Ledger, LedgerEntry
from wheelchair_ros.model.shooting_kernels import (ROOT_APPROACH, ROOT_DEPTH, ROOT_NAN, ROOT_NOT_CONVERGED, ROOT_SIGN,
                                                   limit_excursion)
from wheelchair_ros.results import Result, Status

PHASES = ("push", "release1", "release2")
PHASE_PARAMETERS = {
    "push": ("contact_angle_deg", "release_angle_deg", "cycle_time_s", "recovery_time_s"),
    "release1": ("release_angle_deg", "elbow_limit_deg", "upper_arm_end_deg", "release1_time_s", "lock_time_s"),
    "release2": ("upper_arm_end_deg", "elbow_limit_deg", "contact_angle_deg", "recovery_time_s", "release1_time_s"),
}
"""The clinical parameters that define each phase's BVP (named when a phase fails)."""
PHASE_TITLES = {"push": "Push", "release1": "Release 1", "release2": "Release 2"}
THESIS_ATHLETE = "athlete_piston.yaml"
"""The thesis's athlete (Tables 4.1-4.3): the default ``system``, not any subject's arm."""


# ----------------------------------------------------------------------------------------------
# Parameters and systems


PARAMETER_FILE_KEYS = ("base", "system", "pushrim_radius_m", "parameters", "solver")
"""The keys of a stroke parameter file that the solver reads."""
DESCRIPTIVE_KEYS = ("source", "cycles", "note", "wheel_speed_definition")
"""Keys ``analyze`` writes into its stroke_parameters.yaml to say where the values came from (not read)."""
MAX_BASE_FILES = 8


def load_stroke_parameters(path: str | pathlib.Path, overrides: Mapping[str, Any] | None = None
                           ) -> StrokeParameters:
    """Read a stroke parameter file (see ``config/piston_cycle_1.yaml``); ``overrides`` replace
    single values (the CLI's ``--set name=value``).

    The file is a mapping with the keys :data:`PARAMETER_FILE_KEYS` (and :data:`DESCRIPTIVE_KEYS`,
    ignored): ``parameters`` (the ten clinical parameters of thesis 9.1), ``solver``
    (``lock_time_s``, ``limit_policy``), ``system`` and ``pushrim_radius_m``. It must state all
    ten parameters, or name a base file explicitly: ``base: piston_cycle_1.yaml`` (a bare name
    from the installed ``config/``, a path as typed, like every name in a file) supplies what the
    file does not state; the file's values replace the base's, key by key (a base may have a base
    of its own, up to :data:`MAX_BASE_FILES`). An empty file, an unknown key (e.g. ``parameter:``)
    or a missing parameter raises :class:`~wheelchair_ros.model.errors.ConfigError` naming the
    file and the keys. The result's ``files`` are the file and its bases, in that order.
    """
    flat, files = _parameter_file(config_path(path), ())
    flat.update(overrides or {})
    missing = [name for name in StrokeParameters.CLINICAL if name not in flat]
    if missing:
        raise MissingParametersError(files[0], missing, unmeasured_reasons(files[0]))
    return replace(StrokeParameters.from_mapping(flat), files=files)


class MissingParametersError(ConfigError):
    """A stroke parameter file (with its bases and the ``--set`` overrides) lacks some of the ten
    parameters: ``missing`` names them, ``reasons`` says why for those the file marks as not
    measured (:data:`.clinical.UNMEASURED`). The message lists every one and how to give it."""

    def __init__(self, path: str, missing: Sequence[str], reasons: Mapping[str, str]) -> None:
        self.path, self.missing = str(path), tuple(missing)
        self.reasons = {k: reasons[k] for k in self.missing if k in reasons}
        how = " ".join(f"--set {name}=VALUE" for name in self.missing)
        why = "; ".join(f"{k}: {v}" for k, v in self.reasons.items())
        super().__init__(f"{path}: missing {len(self.missing)} of the ten stroke parameters: {', '.join(self.missing)} "
                         f"(give each on the command line: {how}; or state them under 'parameters:', or name a base "
                         f"file, e.g. base: piston_cycle_1.yaml)" + (f"; not measured: {why}" if why else ""))


def _parameter_file(path: pathlib.Path, seen: tuple[str, ...]) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The values one parameter file states, over its base's; and the files read (this one first)."""
    from wheelchair_ros.yamlsafe import YamlError, read_yaml

    if str(path.resolve()) in seen:
        raise ConfigError(f"{path}: names itself as a base (through {', '.join(seen)})")
    if len(seen) >= MAX_BASE_FILES:
        raise ConfigError(f"{path}: more than {MAX_BASE_FILES} base files in a chain (the limit MAX_BASE_FILES)")
    try:
        data = read_yaml(path)
    except YamlError as exc:
        raise ConfigError(str(exc)) from None
    if data is None:
        raise ConfigError(f"{path}: empty; a stroke parameter file states the ten parameters under 'parameters:' "
                          f"(or names a base file, e.g. base: piston_cycle_1.yaml)")
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: the top level must be a mapping ({', '.join(PARAMETER_FILE_KEYS)}), "
                          f"got a {type(data).__name__}")
    unknown = [str(k) for k in data if k not in PARAMETER_FILE_KEYS + DESCRIPTIVE_KEYS]
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(map(repr, unknown))}; known keys: "
                          f"{', '.join(PARAMETER_FILE_KEYS)}")
    flat: dict[str, Any] = {}
    files: tuple[str, ...] = ()
    if data.get("base") is not None:
        if not isinstance(data["base"], str):
            raise ConfigError(f"{path}: base must be a file name, got {type(data['base']).__name__}")
        flat, files = _parameter_file(config_path(data["base"]), (*seen, str(path.resolve())))
    for section in ("parameters", "solver"):
        values = data.get(section)
        if values is not None and not isinstance(values, Mapping):
            raise ConfigError(f"{path}: '{section}' must be a mapping of names to values, got {type(values).__name__}")
        flat.update(values or {})
    for key in ("system", "pushrim_radius_m"):
        if key in data:
            flat[key] = data[key]
    return flat, (str(path.absolute()), *files)


def compiled_system(name: str, system: Any, constraints: Sequence[Any] = ()) -> CompiledSystem:
    """A model system with active constraints as a :class:`CompiledSystem` (aux = multipliers)."""
    packed = fast.pack(system, constraints)
    scratch = np.zeros(fast.work_size(packed))
    params = np.concatenate([[float(len(packed))], packed, scratch])
    return CompiledSystem(name, fast.system_rhs(params), params, system.n, n_aux=int(packed[1]))


@dataclass(frozen=True)
class StrokeSystems:
    """Everything the three phases need, built once per (configuration, R_p, hub, elbow limit).

    Not thread-safe: the compiled systems carry their scratch space in their parameter arrays, so
    concurrent solves need one StrokeSystems each."""

    config: BodyConfig
    arm: Any
    recovery: Any
    push: Any
    hub: FixedHub
    elbow: JointLimit
    arm_c: CompiledSystem
    locked_c: CompiledSystem
    push_c: CompiledSystem
    limit: LinearLimit


def _configured(params: StrokeParameters, system_config: BodyConfig | str | None) -> BodyConfig:
    cfg = system_config if isinstance(system_config, BodyConfig) else load_config(system_config or params.system)
    if cfg.wheel is None:
        raise StrokeParameterError("system", cfg.name, "the configuration has no wheel")
    wheel = replace(cfg.wheel, hub_distance=params.hub_distance_m, hub_angle=math.radians(params.hub_angle_deg),
                    **({} if params.pushrim_radius_m is None else {"pushrim_radius": params.pushrim_radius_m}))
    return replace(cfg, wheel=wheel)


def build_systems(params: StrokeParameters, system_config: BodyConfig | str | None = None) -> StrokeSystems:
    """Model systems (reference, for energies and impacts) and compiled systems (for the BVPs)."""
    cfg = _configured(params, system_config)
    arm, rec, push = arm_system(cfg), recovery_system(cfg), push_system(cfg)
    if arm.n != 2:
        raise StrokeParameterError("system", cfg.name, f"the three-phase stroke needs the 2-segment arm, got {arm.coordinates}")
    hub = FixedHub(push)
    elbow = JointLimit(arm, arm.coordinates[0], arm.coordinates[1], math.radians(params.elbow_limit_deg), "max")
    arm_c = compiled_system("arm", arm)
    locked_c = compiled_system("arm locked at the elbow limit", arm, [elbow])
    push_c = compiled_system("push (fixed hub)", push, [hub])

    # the lock's tangent space does not depend on q, so off-limit iterates project cleanly, and
    # its basis is computed once
    basis = tangent_basis(elbow.jacobian(np.zeros(2)))

    def project(q, v):
        return project_velocity(mass_matrix(arm, q), None, v, basis=basis)

    # elbow <= alpha  <=>  g(q) = -(q_up - q_fore) + (pi - alpha) <= 0
    limit = LinearLimit(np.array([-1.0, 1.0]), -(math.pi - elbow.limit), project, basis, arm.mass_coupling,
                        "elbow limit")
    return StrokeSystems(cfg, arm, rec, push, hub, elbow, arm_c, locked_c, push_c, limit)


# ----------------------------------------------------------------------------------------------
# The three phases


def _zero_push(S: StrokeSystems, q: np.ndarray, v: np.ndarray) -> PhaseSolution:
    y = np.concatenate([q, v])[None, :]
    flow = Flow(0, 0.0, y, np.zeros(1), y.copy(), np.zeros_like(y), -1)
    return PhaseSolution("push", True, Status.SUCCESS, "zero-length Push: the pushrim projection only", "projection", 0,
                         0.0, q, q, 0.0, v.copy(), [Arc(S.push_c.name, flow)])


def solve_push(S: StrokeSystems, bc: BoundaryConfigurations, guess: PhaseSolution | None = None, *,
               relaxation: bool = True) -> PhaseSolution:
    """Push: contact -> release with the hub fixed, shot on its one tangent-space speed (docs/modelling-choices.md#push-shooting);
    if shooting fails, relaxation seeds it (unless ``relaxation`` is False, see :func:`solve_stroke`)."""
    q0, qf, T = bc.contact, bc.release, bc.push_time
    basis = tangent_basis(S.hub.jacobian(q0))
    if basis[2, 0] < 0:
        basis = -basis
    y0 = basis.T @ guess.v0 if guess is not None else np.array([(qf[2] - q0[2]) / T / basis[2, 0]])
    sol = shoot_constrained(S.push_c, q0, qf, T, basis, [2], y0, name="push")
    if not sol.success and not relaxation:
        return _not_relaxed(sol, T)
    if not sol.success:
        shooting = sol.message
        relaxed, _ = relax_constrained(S.push_c, q0, qf, T, basis, [2], name="push")
        retry = shoot_constrained(S.push_c, q0, qf, T, basis, [2], basis.T @ relaxed.v0, name="push")
        sol = retry if retry.success else relaxed
        sol = replace(sol, method=sol.method + " (seeded by relaxation)")
        if not sol.success:
            sol = _no_trajectory(sol, T, shooting, relaxed.message)
    return sol


def solve_release2(S: StrokeSystems, bc: BoundaryConfigurations, guess: PhaseSolution | None = None, *,
                   relaxation: bool = True) -> PhaseSolution:
    """Release 2: free arm from the end of Release 1 to the contact configuration."""
    return solve_free_phase(S, bc.release1_end, bc.contact[:2], bc.release2_time, guess, name="release2",
                            relaxation=relaxation)


def solve_free_phase(S: StrokeSystems, q0: np.ndarray, qf: np.ndarray, T: float,
                     guess: PhaseSolution | None = None, *, name: str = "release2",
                     relaxation: bool = True) -> PhaseSolution:
    """A free-arm phase: shooting from the guess's velocities if given, else multiple shooting
    from the straight line (8, then 16 segments), else (unless ``relaxation`` is False, see
    :func:`solve_stroke`) relaxation (solve_bvp) seeding shooting."""
    if guess is not None:
        sol = shoot_free(S.arm_c, q0, qf, T, guess.v0, name=name)
        if sol.success:
            return sol
    for segments in (8, 16):
        sol = shoot_free(S.arm_c, q0, qf, T, segments=segments, name=name)
        if sol.success:
            return sol
    if not relaxation:
        return _not_relaxed(sol, T)
    shooting = sol.message
    relaxed, _ = relax_free(S.arm_c, q0, qf, T, name=name)
    retry = shoot_free(S.arm_c, q0, qf, T, relaxed.v0, name=name)
    sol = retry if retry.success else relaxed
    sol = replace(sol, method=sol.method + " (seeded by relaxation)")
    return sol if sol.success else _no_trajectory(sol, T, shooting, relaxed.message)


def _not_relaxed(sol: PhaseSolution, T: float) -> PhaseSolution:
    """``sol`` (shooting failed) with a message that says relaxation was left for later."""
    return replace(sol, message=f"shooting found no ballistic trajectory joining the phase's boundary configurations "
                                f"in {T:.4g} s ({sol.message}); relaxation (solve_bvp) not tried yet: a search first "
                                f"solves the point again from a solved neighbour")


def _no_trajectory(sol: PhaseSolution, T: float, shooting: str, relaxation: str) -> PhaseSolution:
    """``sol`` (failed) with a message that says what was tried: shooting, then relaxation, whose
    own words (SciPy's solve_bvp) are quoted as the last cause."""
    return replace(sol, message=f"no ballistic trajectory joins the phase's boundary configurations in {T:.4g} s: "
                                f"shooting did not converge ({shooting}) and the relaxation fallback "
                                f"(solve_bvp) stopped ({relaxation.rstrip('.')})")


@dataclass(frozen=True)
class _Member:
    """One member of the Release 1 family: what its solver returned (``found``: a
    :class:`~.bvp.PhaseSolution`, or for a converged search member a :class:`~.bvp.SearchRun` whose
    solution is built when first asked for), approach speed into the limit at the lock (rad/s, > 0
    for a lock reached from inside), objective value (inf if inadmissible), reason."""

    found: PhaseSolution | SearchRun
    approach: float
    value: float
    reason: str

    @property
    def solution(self) -> PhaseSolution:
        return self.found.solution if isinstance(self.found, SearchRun) else self.found

    @property
    def success(self) -> bool:
        return self.found.success

    @property
    def v0(self) -> np.ndarray:
        return self.found.v0


def _refused(sol: PhaseSolution, message: str) -> PhaseSolution:
    """A copy of ``sol`` that failed with ``message``: INADMISSIBLE if ``sol`` had converged,
    else its own failure status."""
    return replace(sol, success=False, status=Status.INADMISSIBLE if sol.success else sol.status, message=message)


def _lock_member(S: StrokeSystems, P: LockShooting, t_lock, v_guess, objective, polish=True, judge=True) -> _Member:
    """Solve the lock phase ``P`` with the lock at ``t_lock`` and judge the member's admissibility: the
    elbow must reach the limit from inside at t_lock (approach speed > 0, no earlier armed arrival)
    and the lock torque must keep the sign that holds it until the end (else it would release).
    Without ``judge`` only the approach speed is computed (value nan: not yet judged)."""
    if polish:
        sol, judged = P.polished(t_lock, v_guess), None
    else:     # a search member: solved and judged in one compiled call
        sol, judged = P.search(t_lock, v_guess, judge_until=t_lock * (1.0 - 1e-6) if judge else 0.0)
    return _judged(S, P, t_lock, sol, judged, objective, polish=polish, judge=judge)


def _judged(S: StrokeSystems, P: LockShooting, t_lock, sol, judged: SearchJudgement | None, objective, *,
            polish: bool, judge: bool) -> _Member:
    """The member of :func:`_lock_member` from its solution ``sol`` and, for a search member, the
    judgement's runs made with it (``judged``; None: made here)."""
    if not sol.success:
        return _Member(sol, math.nan, math.inf, f"no convergence at lock time {t_lock:.5f} s: {sol.message}")
    approach = float(S.limit.a @ (sol.v_before if isinstance(sol, SearchRun) else sol.events[0].v_before))
    if not judge:
        return _Member(sol, approach, math.nan, "not judged")
    if approach <= 0.0:
        return _Member(sol, approach, math.inf,
                       f"at {t_lock:.5f} s the elbow enters its range instead of reaching the limit from inside")
    if judged is None:
        rtol = TIGHT_RTOL if polish else SEARCH_RTOL
        early = S.arm_c.flow(0.0, t_lock * (1.0 - 1e-6), np.concatenate([P.q0, sol.v0]), rtol=rtol,
                             atol=rtol * 0.1, events=S.limit.events(2))
        lam = S.locked_c.derivatives(sol.arcs[1].flow.t, sol.arcs[1].flow.y)[1][:, 0]
        judged = SearchJudgement(early.code, early.t_end, lam)
    if judged.early_code == STATUS_LIMIT:
        return _Member(sol, approach, math.inf, f"the elbow already reaches the limit from inside at "
                                                f"{judged.early_t:.5f} s < {t_lock:.5f} s")
    lam = judged.lock_multiplier
    if not S.elbow.holds_all(lam):
        holds = np.array([S.elbow.holds(x) for x in lam])  # the lock's sign test is a threshold
        return _Member(sol, approach, math.inf, f"the lock torque changes sign at "
                                                f"{sol.arcs[1].flow.t[np.argmin(holds)]:.5f} s (the lock would release)")
    return _Member(sol, approach, objective(sol), "")


@dataclass(frozen=True)
class JumpCost:
    """A lock phase's objective made of velocity jumps: ``jumps(solution)`` gives them signed (J),
    the cost is the sum of their magnitudes (the stroke's muscle energy, thesis 9.2).  Knowing the
    jumps lets the lock-time search tell a smooth minimum from the kink where a jump changes sign
    (:func:`_parabola_vertex`)."""

    jumps: Any

    def __call__(self, solution: PhaseSolution) -> float:
        return sum(abs(j) for j in self.jumps(solution))


def _check_start(S, q0, params) -> list[str]:
    if S.limit.g(q0) < -1e-12:
        return []
    elbow0 = math.degrees(S.elbow.angle(q0))
    if params.limit_policy == "strict":
        raise StrokeParameterError(
            "limit_policy", "strict",
            f"the release elbow {elbow0:.3f} deg is at or past the Release 1 limit {params.elbow_limit_deg:g} deg; "
            f"policy 'arm_from_inside' would arm the limit when the elbow comes back inside")
    return [f"release elbow {elbow0:.3f} deg is past the {params.elbow_limit_deg:g} deg limit: limit armed "
            f"when the elbow first comes back inside (policy arm_from_inside)"]


def _track_edge(member, approach, t_prev, lo, hi, T):
    """Warm start: the family's edge near a neighbour's edge, by secant iteration on the approach
    speed (then one member just inside); None if the secant leaves the bracket or fails."""
    a, b = t_prev, min(hi, t_prev + 0.02 * T)
    fa, fb = approach(a), approach(b)
    for _ in range(12):
        if not (math.isfinite(fa) and math.isfinite(fb)) or fa == fb:
            return None
        c = b - fb * (b - a) / (fb - fa)
        if not lo < c < hi:
            return None
        a, fa, b = b, fb, c
        fb = approach(b)
        if abs(b - a) < 1e-6 * T:
            edge = b + 1e-6 * T
            member(edge)
            member(min(hi, edge + 0.05 * T))
            return edge
    return None


def solve_release1(S: StrokeSystems, bc: BoundaryConfigurations, params: StrokeParameters,
                   objective, guess: PhaseSolution | None = None) -> PhaseSolution:
    """Release 1 (release configuration to the end of Release 1 on the lock manifold): see
    :func:`solve_lock_phase`."""
    return solve_lock_phase(S, bc.release[:2], bc.release1_end, bc.release1_time, params, objective, guess,
                            name="release1")


def solve_lock_phase(S: StrokeSystems, q0: np.ndarray, qf: np.ndarray, T: float, params: StrokeParameters,
                     objective, guess: PhaseSolution | None = None, *, name: str = "release1") -> PhaseSolution:
    """A free-arm phase that ends on the elbow limit, with the lock-time rule of docs/modelling-choices.md#lock-rule.

    With ``params.lock_time_s`` the member is fixed.  Otherwise (rule ``min_cost``)
    ``objective(solution)`` (the stroke's muscle energy) is minimised over the admissible lock
    times: a scan, the family's edge where the approach speed into the limit vanishes (located by
    Brent's root finder on that speed; the lock loss vanishes there), and a bounded Brent search
    around an interior minimum.  ``guess`` (a neighbouring solution) seeds velocities and lock time."""
    notes = _check_start(S, q0, params)
    v_line = (qf - q0) / T
    P = LockShooting(S.arm_c, S.locked_c, S.limit, q0, qf, T, name=name)
    if params.lock_time_s is not None:
        t_lock = params.lock_time_s
        m = _lock_member(S, P, t_lock, guess.v0 if guess is not None else v_line, objective)
        if not m.solution.success:
            relaxed, _ = relax_locked(S.arm_c, S.locked_c, S.limit, q0, qf, T, t_lock, name=name)
            m = _lock_member(S, P, t_lock, relaxed.v0, objective)
        sol = replace(m.solution, rule=f"lock time fixed at {t_lock:.6g} s (lock_time_s)",
                      notes=(*m.solution.notes, *notes))
        reason = m.reason or (_not_admissible(S, sol, params.lock_margin_deg) if sol.success else "")
        return _refused(sol, f"inadmissible lock time: {reason}") if reason else sol
    family: dict[float, _Member] = {}
    probes: dict[float, _Member] = {}

    def pool() -> list[tuple[float, bool, np.ndarray, bool]]:
        """The members a seed is taken from, in seed_for's order, as the compiled calls take them:
        (lock time, converged, v0, is a probe)."""
        return [(t, m.success, m.v0, t in probes) for t, m in {**probes, **family}.items()]

    def seed_for(t_lock: float) -> np.ndarray:
        pool = {**probes, **family}
        done = sorted((t for t in pool if pool[t].success), key=lambda t: abs(t - t_lock))
        if len(done) >= 2:  # secant predictor along the family
            (ta, tb), (va, vb) = done[:2], (pool[done[0]].v0, pool[done[1]].v0)
            return va + (vb - va) * (t_lock - ta) / (tb - ta)
        return pool[done[0]].v0 if done else (guess.v0 if guess is not None else v_line)

    def member(t_lock: float) -> _Member:
        t_lock = float(t_lock)
        if t_lock not in family:
            family[t_lock] = _lock_member(S, P, t_lock, seed_for(t_lock), objective, polish=False)
        return family[t_lock]

    def members(times) -> None:
        """``member`` at each of ``times`` in turn, in one compiled call (:meth:`.bvp.LockShooting.scan`)."""
        new = [t for t in dict.fromkeys(float(t) for t in times) if t not in family]
        for t, sol, judged in P.scan(new, pool(), guess.v0 if guess is not None else v_line):
            family[t] = _judged(S, P, t, sol, judged, objective, polish=False, judge=True)

    def approach(t_lock: float) -> float:
        """Approach speed only (root finding for the family's edge)."""
        t_lock = float(t_lock)
        if t_lock not in family and t_lock not in probes:
            probes[t_lock] = _lock_member(S, P, t_lock, seed_for(t_lock), objective, polish=False, judge=False)
        return (family.get(t_lock) or probes[t_lock]).approach

    def root(kind: int, a: float, b: float, known: dict[float, float], margin: float = 0.0) -> tuple[float, dict]:
        """brentq(f, a, b, xtol=1e-5 T) with f the approach speed (ROOT_APPROACH, as ``approach``)
        or the inside excursion minus ``margin`` (ROOT_DEPTH, of ``member``), ``known`` its values
        at the lock times solved, in one compiled call (:meth:`.bvp.LockShooting.family_root`); the
        members it solves join the probes or the family in turn, judged as ``approach`` and
        ``member`` judge them.  Returns the root and the new members' depths (ROOT_DEPTH); raises
        what SciPy's brentq raises (ValueError for a NaN value, RuntimeError for no convergence)."""
        outcome, t_root, new = P.family_root(kind, a, b, 1e-5 * T, pool(), known,
                                             guess.v0 if guess is not None else v_line, margin=margin)
        depths = {}
        for t, sol, judged, depth in new:
            m = _judged(S, P, t, sol, judged, objective, polish=False, judge=kind == ROOT_DEPTH)
            if kind == ROOT_DEPTH:
                family[t], depths[t] = m, depth
            else:
                probes[t] = m
        if outcome in (ROOT_NAN, ROOT_SIGN):
            raise ValueError(f"brentq stopped at lock time {t_root}: "
                             + ("a member did not converge" if outcome == ROOT_NAN else "no sign change"))
        if outcome == ROOT_NOT_CONVERGED:
            raise RuntimeError(f"Failed to converge after 100 iterations, value is {t_root}")
        return t_root, depths

    def usable(m: _Member) -> bool:
        """A member the rule could choose (the admissible rule: one that returns by the margin)."""
        if not math.isfinite(m.value):
            return False
        if params.lock_margin_deg is None or S.limit.g(q0) < 0.0:
            return True
        return _return_depth(S, m.found) >= math.radians(params.lock_margin_deg)

    lo_t, hi_t = 0.01 * T, T * (1.0 - 1e-4)
    edge = None
    if guess is not None and guess.events and guess.on_family_edge:
        edge = _track_edge(member, approach, min(max(guess.events[0].time, lo_t), hi_t), lo_t, hi_t, T)
    for scan in (np.linspace(0.06 * T, hi_t, 3), np.linspace(lo_t, hi_t, 16)):
        members(scan)
        times = sorted(family)
        for a, b in zip(times[:-1], times[1:]):
            ma, mb = family[a], family[b]
            if edge is None and ma.success and mb.success and ma.approach <= 0.0 < mb.approach:
                try:
                    known = {t: (family.get(t) or probes[t]).approach for t in {**probes, **family}}
                    t_star, _ = root(ROOT_APPROACH, a, b, known)
                except ValueError:        # the NaN approach of a member that did not converge
                    members(np.linspace(lo_t, hi_t, 16))   # the admissible members a fixed lock time could choose
                    return _edge_lost(family, probes, a, b, notes, PHASE_TITLES.get(name, name))
                edge = t_star + 1e-5 * T
                member(edge)
                break
        if any(usable(m) for m in family.values()) and not (params.lock_margin_deg is not None and S.limit.g(q0) < 0.0):
            break  # otherwise look again on a finer scan before giving up; a phase starting inside the limit
            # has no edge to guide the admissible rule, so it always takes the finer scan
    if params.lock_margin_deg is not None:
        return _admissible_choice(S, P, params, objective, family, member, root, edge, notes)
    admissible = [t for t in family if math.isfinite(family[t].value)]
    if not admissible:
        sol = family[max(family)].solution
        sol = replace(sol, rule="min_cost", notes=(*sol.notes, *notes))
        return _refused(sol, f"no admissible lock time: the model's {PHASE_TITLES.get(name, name)} (free arm, then locked at the "
                             f"{params.elbow_limit_deg:g} deg elbow limit, elbow_limit_deg) does not represent this "
                             f"phase: {_reasons(family)}" + "".join(f"; {n}" for n in notes))
    best = min(admissible, key=lambda t: family[t].value)
    if edge is not None and math.isfinite(family[edge].value) and family[edge].value <= family[best].value + 1e-9:
        best = edge
    times = sorted(family)
    i = times.index(best)
    if best != edge and 0 < i < len(times) - 1 and all(math.isfinite(family[t].value) for t in times[i - 1:i + 2]):
        minimize_scalar(lambda t: member(t).value, bounds=(times[i - 1], times[i + 1]), method="bounded",
                        options={"xatol": 1e-5 * T, "maxiter": 30})
        best = min((t for t in family if math.isfinite(family[t].value)), key=lambda t: family[t].value)
    at_edge = best == edge or family[best].approach < 1e-3
    polished = _lock_member(S, P, best, family[best].v0, objective)
    nudge = 1e-5 * T
    while at_edge and polished.approach <= 0.0 and nudge < 1e-2 * T:
        # the tight integration moved the edge past the loose one: step inside the family
        best += nudge
        polished = _lock_member(S, P, best, polished.v0, objective)
        nudge *= 4.0
    sol = _refused(polished.solution, polished.reason) if polished.reason else polished.solution
    where = ("the family's edge (zero approach speed, no lock loss)" if at_edge else
             "the end of the phase (lock on arrival)" if best >= hi_t else "an interior minimum")
    return replace(sol, rule=(f"min_cost: lock time {best:.6g} s minimises the stroke's muscle energy over the "
                              f"admissible lock times, at {where}; {len(family) + len(probes)} members solved"),
                   on_family_edge=at_edge,
                   iterations=sum(m.found.iterations for m in (*family.values(), *probes.values())),
                   notes=(*sol.notes, *notes))


REPRODUCE_TOL_RAD = 1e-8
"""How closely forward simulation from a member's own start state (:func:`.bvp.simulate_with_limit`,
policy arm_from_inside) must land on the phase's end configuration for the member to be admissible."""


def _return_depth(S: StrokeSystems, sol: PhaseSolution | SearchRun) -> float:
    """How far (rad) the elbow comes back inside its limit on the free arc before the lock: the
    largest -g(q) over that arc (cubic Hermite between the integrator's steps, 16 points a step)."""
    fl = sol.arcs[0].flow if isinstance(sol, PhaseSolution) else None
    run = (fl.t, fl.y, fl.f) if fl is not None else sol.free_run
    t, y, f, a = (kernel_array(x) for x in (*run, S.limit.a))
    return float(entry_point(limit_excursion)(t, y, f, a, float(S.limit.b), 16))


def _not_admissible(S: StrokeSystems, sol: PhaseSolution, margin_deg: float | None) -> str:
    """Why a converged lock member breaks the admissibility rule (docs/modelling-choices.md#lock-rule),
    or "" when it keeps it: (1) when the phase starts on or past the limit (the limit armed from
    inside), the elbow must come back inside by at least ``margin_deg`` before the lock
    (:func:`_short_of_margin`); (2) forward simulation with event detection from the member's own
    start state must reproduce it: one lock, no release, the end configuration within
    :data:`REPRODUCE_TOL_RAD` (:func:`_not_reproduced`)."""
    if margin_deg is None:
        return ""
    return _short_of_margin(S, sol, margin_deg) or _not_reproduced(S, sol)


def _short_of_margin(S: StrokeSystems, sol: PhaseSolution, margin_deg: float) -> str:
    """Condition (1) of :func:`_not_admissible` alone: why the member's elbow does not come back
    inside its limit by ``margin_deg`` before the lock, or "" (it does, or the phase starts inside)."""
    if S.limit.g(sol.q0) < 0.0:
        return ""
    depth = _return_depth(S, sol)
    if depth >= math.radians(margin_deg):
        return ""
    return (f"the elbow comes back inside its limit by {math.degrees(depth):.3g} deg before the lock at "
            f"{sol.events[0].time:.5f} s, less than the {margin_deg:g} deg margin (lock_margin_deg)")


def _not_reproduced(S: StrokeSystems, sol: PhaseSolution, *, events_only: bool = False) -> str:
    """"" when :func:`.bvp.simulate_with_limit` from (q0, v0) of ``sol`` gives one lock and ends
    within :data:`REPRODUCE_TOL_RAD` of the end configuration; else what it gives instead.  With
    ``events_only`` one lock is enough, whatever the end miss (for a member known only to the search
    tolerance, whose start state misses by that tolerance; its events are a finding all the same)."""
    from wheelchair_ros.model.bvp import simulate_with_limit

    try:
        arcs, events = simulate_with_limit(S.arm_c, S.locked_c, S.limit, sol.q0, sol.v0, sol.duration,
                                           policy="arm_from_inside")
    except RuntimeError as exc:
        return f"forward simulation from the member's start state fails ({exc})"
    miss = float(np.max(np.abs(arcs[-1].flow.y[-1, :2] - sol.qf)))
    kinds = [e.kind for e in events]
    if kinds == ["lock"] and (miss <= REPRODUCE_TOL_RAD or events_only):
        return ""
    seen = ("no lock event" if not kinds else
            ", ".join(f"{e.kind} at {e.time:.5f} s" for e in events))
    return (f"forward simulation with event detection from its start state (policy arm_from_inside) finds "
            f"{seen} and ends {miss:.3g} rad from the end configuration (> {REPRODUCE_TOL_RAD:g} rad)")


def _edge_refusal(S, P: LockShooting, edge: float, m: _Member, objective, margin_deg: float) -> str:
    """Why the family's edge (lock at ``edge``, search member ``m``) is inadmissible, "" if it is not
    (it is never chosen, docs/modelling-choices.md#lock-rule; the note reports it).  Both findings,
    the margin's first.  When the search member already falls short of the margin (the usual edge:
    a return of about 0 before a grazing arrival) that is decisive, so the member is not polished and
    forward simulation from its start state reports its events only (``events_only``); otherwise the
    edge is polished and judged in full, as a chosen member would be."""
    short = "" if m.reason else _short_of_margin(S, m.found, margin_deg)
    judged, events_only = m.found, True
    if not short:
        polished = _lock_member(S, P, edge, m.v0, objective)
        if polished.reason or not polished.solution.success:
            return polished.reason
        judged, events_only = polished.solution, False
        short = _short_of_margin(S, judged, margin_deg)
    return "; ".join(w for w in (short, _not_reproduced(S, judged, events_only=events_only)) if w)


def _admissible_choice(S, P: LockShooting, params, objective, family, member, root, edge, notes) -> PhaseSolution:
    """The admissible rule (docs/modelling-choices.md#lock-rule): the member of least stroke muscle
    energy among those that satisfy the two-arc conditions of :func:`_lock_member` and
    :func:`_not_admissible`.  The margin's boundary (where the inside excursion equals the margin)
    is located by Brent's method between scanned members; an interior minimum is refined by a
    bounded Brent search; the cheapest candidates are polished and forward-simulated in turn.  The
    family's edge, when there is one, is judged too and reported in ``notes``, never chosen."""
    q0, T, name = P.q0, P.duration, P.name
    title = PHASE_TITLES.get(name, name)
    margin = math.radians(params.lock_margin_deg)
    start_inside = S.limit.g(q0) < 0.0

    depths: dict[float, float] = {}

    def depth(t: float) -> float:
        t = float(t)
        if t not in depths:
            m = member(t)
            depths[t] = _return_depth(S, m.found) if m.success else math.nan
        return depths[t]

    def candidate(t: float) -> bool:
        # members between the root and the boundary lie within the root finder's tolerance of the margin
        return math.isfinite(family[t].value) and (start_inside or (depth(t) >= margin and
                                                                     (boundary is None or t >= boundary)))

    boundary = None
    if not start_inside:
        times = sorted(t for t in family if family[t].success and (edge is None or t >= edge))
        for a, b in zip(times[:-1], times[1:]):
            if depth(a) < margin <= depth(b) and math.isfinite(family[b].value):
                try:
                    t_star, new_depths = root(ROOT_DEPTH, a, b, {t: depth(t) - margin for t in family}, margin)
                except ValueError:   # a member between them did not converge (NaN depth)
                    break
                depths.update(new_depths)
                boundary = min(b, t_star + 1e-4 * T)
                member(boundary)
                break
    cands = sorted((t for t in family if candidate(t)), key=lambda t: family[t].value)
    tight: dict[float, _Member] = {}
    tight_ok: dict[float, bool] = {}
    interior = None
    if cands and cands[0] != boundary:
        times = sorted(family)
        i = times.index(cands[0])
        # bracket the cheapest scanned member by its neighbours; below the first scanned time the
        # family goes on down to the scan's lower end (the last time is the end of the phase itself)
        left = times[i - 1] if i > 0 else (0.01 * T if cands[0] > 0.01 * T else None)
        right = times[i + 1] if i < len(times) - 1 else None
        if left is not None and right is not None:
            def cost(t: float) -> float:
                member(t)
                return family[float(t)].value if candidate(float(t)) else math.inf

            minimize_scalar(cost, bounds=(left, right), method="bounded", options={"xatol": 1e-5 * T, "maxiter": 30})
            cands = sorted((t for t in family if candidate(t)), key=lambda t: family[t].value)
            c = cands[0]

            def polished(t: float) -> _Member:
                t = float(t)
                if t not in tight:
                    tight[t] = _lock_member(S, P, t, family[c].v0, objective)
                return tight[t]

            def tight_cost(t: float) -> float:
                t = float(t)
                if t not in tight_ok:   # judged once (the forward simulation is the dearest part of the judgement)
                    m = polished(t)
                    tight_ok[t] = math.isfinite(m.value) and not _not_admissible(S, m.solution, params.lock_margin_deg)
                return tight[t].value if tight_ok[t] else math.inf

            # then on polished members: where the cost is smooth about c, the vertex of the parabola
            # through three of them; else (a cost made of |jumps|, as the inverse's sub-phases, has a
            # kink at its minimum that the search tolerance blurs) a bounded Brent search to 1e-9 of the phase
            bounds = (max(left, c - 1e-4 * T), min(right, c + 1e-4 * T))
            interior = (_parabola_vertex(polished, tight_cost, c, bounds, objective.jumps)
                        if isinstance(objective, JumpCost) else None)
            if interior is None:
                found = minimize_scalar(tight_cost, bounds=bounds, method="bounded",
                                        options={"xatol": 1e-9 * T, "maxiter": 40})
                if math.isfinite(found.fun):
                    interior = min((t for t in tight if math.isfinite(tight_cost(t))), key=lambda t: tight[t].value)
    refused = []
    if edge is not None and family[edge].success:
        why = _edge_refusal(S, P, edge, family[edge], objective, params.lock_margin_deg)
        if why:
            refused.append(f"the family's edge (lock at {edge:.5f} s, no lock loss) is inadmissible: {why}")
    chosen = None
    if interior is not None:
        chosen, best = tight[interior], interior
    for t in cands[:4] if chosen is None else ():
        polished = _lock_member(S, P, t, family[t].v0, objective)
        why = polished.reason or _not_admissible(S, polished.solution, params.lock_margin_deg)
        if not why:
            chosen, best = polished, t
            break
        refused.append(f"lock at {t:.5f} s refused: {why}")
    solved = f"{len(family)} members solved"
    if chosen is None:
        sol = family[max(family)].solution
        sol = replace(sol, rule=f"min_cost (admissible, margin {params.lock_margin_deg:g} deg)",
                      notes=(*sol.notes, *notes, *refused))
        found = "; ".join(refused) if refused else "none converged"
        return _refused(sol, f"no admissible lock time: the model's {title} (free arm, then locked at the "
                             f"{params.elbow_limit_deg:g} deg elbow limit, elbow_limit_deg) does not represent this "
                             f"phase: {_reasons(family)}; no member returns inside the limit by the "
                             f"{params.lock_margin_deg:g} deg margin (lock_margin_deg) and is reproduced by forward "
                             f"simulation ({solved}; {found[:600]})" + "".join(f"; {n}" for n in notes))
    if best == boundary:
        where = "the margin's boundary (the elbow returns just the margin inside)"
    elif best >= T * (1.0 - 1e-4):
        where = "the end of the phase (lock on arrival)"
    else:
        where = ("an interior minimum (refined on polished members)" if best == interior else
                 "the least-cost admissible member found" if best == cands[0] else
                 "the cheapest member that forward simulation reproduces")
    sol = chosen.solution
    return replace(sol, rule=(f"min_cost (admissible, margin {params.lock_margin_deg:g} deg): lock time {best:.6g} s "
                              f"minimises the stroke's muscle energy over the admissible lock times, at {where}; "
                              f"inside excursion {math.degrees(_return_depth(S, sol)):.4g} deg; reproduced by forward "
                              f"simulation to {REPRODUCE_TOL_RAD:g} rad; {solved}"),
                   on_family_edge=False, iterations=sum(m.found.iterations for m in family.values()),
                   notes=(*sol.notes, *notes, *refused))


PARABOLA_AGREEMENT = 1e-3
"""How closely (a fraction of the rise from the middle sample to the dearer outer one) the cost at
the vertex must equal the parabola's value there for :func:`_parabola_vertex` to take it."""


def _parabola_vertex(polished, cost, c: float, bounds: tuple[float, float], jumps) -> float | None:
    """An interior minimum of the lock-time cost on polished members, by one parabolic step: the
    polished members (``polished(t).value``) at the two ends of ``bounds`` and at ``c`` (the loose
    search's minimum) fix a parabola; its vertex ``v`` is returned when (1) the middle sample is
    the cheapest of the three (the minimum lies between the ends), (2) every jump of the cost
    (``jumps(solution)``, signed) has one sign at the four members, so the sum of their magnitudes is
    smooth there (a jump changing sign puts a kink in the cost, which a parabola does not fit),
    (3) the cost at ``v`` is at most the middle one and equals the parabola's value there to
    :data:`PARABOLA_AGREEMENT` of the rise, and (4) ``cost(v)``, the full judgement with the forward
    simulation, is finite.  Otherwise None: the caller falls back to the bounded Brent search.

    For a smooth cost the vertex is off the minimum by the cubic term, to first order h^2 f3 / (6 f2)
    in time for a half-width h (f2, f3 the second and third derivatives), so its cost is off by f2/2
    times that squared: round-off for a half-width of 1e-4 of the phase (test_solver_admissible.py
    compares it with the Brent search's member: 2.5e-9 s and 7e-15 J apart at a 180 deg limit)."""
    a, b = bounds
    if not a < c < b:
        return None
    fa, fc, fb = (polished(t).value for t in (a, c, b))
    if not (math.isfinite(fa) and math.isfinite(fb) and fc < fa and fc < fb):
        return None
    p, q = (c - a) * (fc - fb), (c - b) * (fc - fa)
    v = c - 0.5 * ((c - a) * p - (c - b) * q) / (p - q)
    if not a < v < b:
        return None
    fv = polished(v).value
    signs = {tuple(np.sign(jumps(polished(t).solution))) for t in (a, c, b, v)}
    if len(signs) != 1 or 0.0 in next(iter(signs)):
        return None
    predicted = (fa * (v - c) * (v - b) / ((a - c) * (a - b)) + fc * (v - a) * (v - b) / ((c - a) * (c - b))
                 + fb * (v - a) * (v - c) / ((b - a) * (b - c)))
    if not (fv <= fc and abs(fv - predicted) <= PARABOLA_AGREEMENT * (max(fa, fb) - fc)):
        return None
    return float(v) if math.isfinite(cost(v)) else None


_TIMES = re.compile(r"(?: at)? -?\d+\.\d+ s(?: < -?\d+\.\d+ s)?|^at -?\d+\.\d+ s ")


def _reasons(family: dict[float, _Member]) -> str:
    """Why the members of a family were refused, one entry per kind of reason with the lock times
    it covers (a scan gives the same reason at many lock times)."""
    kinds: dict[str, list[float]] = {}
    for t in sorted(family):
        if family[t].reason:
            kinds.setdefault(_TIMES.sub("", family[t].reason).strip(), []).append(t)
    if not kinds:
        converged = sum(m.success for m in family.values())
        return (f"none of the {len(family)} lock times scanned ({min(family):.5f}-{max(family):.5f} s) gives an "
                f"admissible member ({converged} converged, none with a finite cost)")
    return "; ".join(f"{len(ts)} of {len(family)} lock times ({ts[0]:.5f}" + (f"-{ts[-1]:.5f}" if len(ts) > 1 else "")
                     + f" s): {kind}" for kind, ts in kinds.items())[:800]


def _edge_lost(family: dict[float, _Member], probes: dict[float, _Member], a: float, b: float,
               notes: list[str], title: str) -> PhaseSolution:
    """The family's edge lies between lock times ``a`` and ``b`` (approach speed <= 0 at a, > 0 at b),
    but a member between them did not converge, so the root finder cannot locate it: the phase
    fails, naming the member that stopped it and the best admissible member found (a lock time the
    user can fix), or saying that none is admissible."""
    pool = {**probes, **family}
    lost = [t for t in sorted(pool) if a < t < b and not math.isfinite(pool[t].approach)]
    where = (f"the member with the lock at {lost[0]:.5f} s does not converge ({pool[lost[0]].reason})" if lost
             else "a member between them does not converge")
    admissible = [t for t in family if math.isfinite(family[t].value)]
    if admissible:
        best = min(admissible, key=lambda t: family[t].value)
        remedy = (f"the best admissible member found locks at {best:.5f} s: fix it with --set lock_time_s={best:.5f}, "
                  f"or change the parameters that set the phase")
    else:
        remedy = (f"and no member on a scan of {len(family)} lock times is admissible ({_reasons(family)}), so the model's "
                  f"{title} (free arm, then locked at the elbow limit) does not represent this stroke")
    sol = family[b].solution
    return replace(sol, success=False, status=Status.NOT_CONVERGED, rule="min_cost", notes=(*sol.notes, *notes),
                   message=f"the lock rule min_cost cannot locate the {title} family's edge (the lock time at which "
                           f"the elbow reaches its limit at zero speed): it lies between lock times {a:.5f} s and "
                           f"{b:.5f} s, but {where}; {remedy}")


def explain_unreachable(exc: UnreachableRimError, config: BodyConfig, what: str = "") -> UnreachableRimError:
    """``exc`` with where the arm lengths came from (the configuration file) and, when that is the
    thesis's athlete, the remedy: the athlete file measured for this subject. ``what`` (e.g. "the
    recorded Push cannot be represented") leads the message."""
    source = config.source or config.name
    hint = f"; the arm lengths are from {source}"
    if pathlib.Path(source).name == THESIS_ATHLETE:
        hint += (" (the thesis's athlete, not this subject's arm): use the athlete file measured for this subject "
                 "(analyze writes athlete.yaml; pass it with --athlete, or as system: in the parameter file)")
    lead = f"{what}: " if what else ""
    return UnreachableRimError(exc.parameter, exc.value, lead + exc.problem + hint, geometry=exc.geometry,
                               hub_distance=exc.hub_distance, hub_angle=exc.hub_angle, distance=exc.distance)


# ----------------------------------------------------------------------------------------------
# Assembly of the cycle


@dataclass(frozen=True)
class StrokeResult(Result):
    """A solved (or failed) three-phase stroke (frozen; ``success``/``status``/``message`` as in
    :mod:`wheelchair_ros.results`: a failed phase gives ``Status.PART_FAILED``).

    ``phases`` maps 'push', 'release1', 'release2' to :class:`PhaseSolution` (phase time from the
    phase's start); ``ledger`` is None when a phase failed; ``pushrim_impact`` holds the Table 9.1
    velocities (deg/s) and the loss (J); ``notes`` name every modelling choice that was applied."""

    success: bool
    status: Status
    message: str
    parameters: StrokeParameters
    boundaries: BoundaryConfigurations
    phases: dict[str, PhaseSolution]
    ledger: Ledger | None
    pushrim_impact: dict[str, Any]
    notes: tuple[str, ...]
    systems: StrokeSystems = field(repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def files(self) -> tuple[str, ...]:
        """The files this stroke was built from: the parameter file and its bases (when the
        parameters came from one), then the athlete/chair configuration (its path, or what the
        caller named it, e.g. ``config_yaml``)."""
        config = self.systems.config.source
        return (*self.parameters.files, *((config,) if config else ()))

    @property
    def lock_time(self) -> float | None:
        r1 = self.phases.get("release1")
        locks = [e for e in r1.events if e.kind == "lock"] if r1 else []
        return locks[0].time if locks else None

    def wheel_angle(self, t_recovery: np.ndarray) -> np.ndarray:
        """Free wheel's angle (rad) at recovery time t (from release), Eq. 3.1 integrated."""
        a = self.systems.config.wheel.free_deceleration
        return self.boundaries.release[2] + self.boundaries.wheel_speed * t_recovery - 0.5 * a * t_recovery ** 2

    def sample_cycle(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Horizon angles (rad; upper arm, forearm, wheel), angular velocities (rad/s) and system
        kinetic energy (J) at cycle times (0 = pushrim contact).  The wheel angle is absolute: the
        wheel segment's angle during Push, then the free wheel's angle turning on from release."""
        bc, S = self.boundaries, self.systems
        tp, t1 = bc.push_time, bc.release1_time
        a = S.config.wheel.free_deceleration
        push, r1, r2 = (self.phases[k] for k in PHASES)
        times = np.atleast_1d(np.asarray(times, dtype=float))
        theta, omega, ke = np.empty((len(times), 3)), np.empty((len(times), 3)), np.empty(len(times))
        for i, ti in enumerate(times):
            if ti < tp:
                y = push.sample(np.array([ti]))[0]
                theta[i], omega[i] = y[:3], y[3:]
                ke[i] = kinetic_energy(S.push, y[:3], y[3:])
                continue
            tr = ti - tp
            y = r1.sample(np.array([tr]))[0] if tr <= t1 else r2.sample(np.array([tr - t1]))[0]
            theta[i] = (y[0], y[1], float(self.wheel_angle(tr)))
            omega[i] = (y[2], y[3], bc.wheel_speed - a * tr)
            ke[i] = kinetic_energy(S.recovery, theta[i], omega[i])
        return theta, omega, ke

    def trajectory(self, samples: int = 400) -> dict[str, np.ndarray]:
        """The cycle (Push, Release 1, Release 2) sampled uniformly: time (s), horizon angles
        (rad; upper arm, forearm, wheel turned since contact), angular velocities (rad/s), system
        kinetic energy (J) and the phase boundary times (Figures 9.5-9.9)."""
        bc = self.boundaries
        t = np.linspace(0.0, bc.push_time + bc.release1_time + bc.release2_time, samples)
        theta, omega, ke = self.sample_cycle(t)
        theta[:, 2] -= bc.contact[2]
        return {"t": t, "theta": theta, "omega": omega, "kinetic_energy": ke,
                "boundaries": np.array([bc.push_time, bc.push_time + bc.release1_time, t[-1]])}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the CLI's --json)."""
        deg = np.degrees
        phases = {}
        for name, ph in self.phases.items():
            phases[name] = {"success": ph.success, "status": int(ph.status), "message": ph.message,
                            "method": ph.method,
                            "iterations": ph.iterations, "residual_rad": ph.residual,
                            "duration_s": ph.duration, "initial_velocities_deg_s": deg(ph.v0).tolist(),
                            "final_velocities_deg_s": deg(ph.y_end[len(ph.q0):]).tolist(),
                            "rule": ph.rule,
                            "events": [{"kind": e.kind, "time_s": e.time,
                                        "velocities_before_deg_s": deg(e.v_before).tolist(),
                                        "velocities_after_deg_s": deg(e.v_after).tolist()} for e in ph.events],
                            "notes": list(ph.notes)}
        bc = self.boundaries
        out = {"success": self.success, "status": int(self.status), "message": self.message, "phases": phases,
               "boundaries": {"release_deg": deg(bc.release).tolist(), "contact_deg": deg(bc.contact).tolist(),
                              "release1_end_deg": deg(bc.release1_end).tolist(),
                              "durations_s": {"push": bc.push_time, "release1": bc.release1_time,
                                              "release2": bc.release2_time}},
               "pushrim_impact": self.pushrim_impact, "notes": list(self.notes), "files": list(self.files)}
        if self.ledger is not None:
            led = self.ledger.as_dict()
            out.update({k: led[k] for k in ("muscle_energy_J", "impact_loss_J", "distance_m", "cost_J_per_m",
                                            "power_W_per_m", "dissipated_J", "balance_residual_J")})
            out["ledger"] = led["entries"]
        else:
            out.update({k: None for k in ("muscle_energy_J", "impact_loss_J", "distance_m", "cost_J_per_m",
                                          "power_W_per_m")})
        return out


def _ke_rec(S, q_arm, v_arm, th_w, w):
    return kinetic_energy(S.recovery, np.array([q_arm[0], q_arm[1], th_w]), np.array([v_arm[0], v_arm[1], w]))


def systems_and_boundaries(params: StrokeParameters, *, system_config: BodyConfig | str | None = None,
                           systems: StrokeSystems | None = None
                           ) -> tuple[StrokeParameters, StrokeSystems, BoundaryConfigurations]:
    """The coerced parameters, the systems (``systems`` reused, else built) and the boundary
    configurations they imply; an unreachable rim point names where the arm lengths came from."""
    params = params.coerced()
    S = systems if systems is not None else build_systems(params, system_config)
    w = S.config.wheel
    try:
        bc = boundary_configurations(params, ArmGeometry(S.arm.config.segments[0].length,
                                                         S.arm.config.segments[1].length, w.pushrim_radius),
                                     w.free_deceleration)
    except UnreachableRimError as exc:
        raise explain_unreachable(exc, S.config) from None
    return params, S, bc


def solve_stroke(params: StrokeParameters, *, system_config: BodyConfig | str | None = None,
                 guess: StrokeResult | None = None, systems: StrokeSystems | None = None,
                 relaxation: bool = True) -> StrokeResult:
    """Solve the three-phase stroke for the ten clinical parameters (see module docstring).

    ``systems`` reuses systems built by :func:`build_systems` for the same configuration, hub
    and elbow limit (the grid search does).  ``relaxation`` False skips the last fallback of
    Push and Release 2 (relaxation by solve_bvp seeding shooting, which can take half a second
    to fail): the search engine's first pass over a point with no first guess, which it solves
    again from a solved neighbour, and only then with relaxation (:func:`.search.solve_chunk`)."""
    params, S, bc = systems_and_boundaries(params, system_config=system_config, systems=systems)
    w = S.config.wheel
    notes = [f"pushrim radius R_p = {w.pushrim_radius:g} m, wheel radius {w.radius:g} m (distance, inertia)"]
    files = [*(f"parameters {f}" for f in params.files), *([f"configuration {S.config.source}"] if S.config.source else [])]
    if files:
        notes.append(f"read from: {', '.join(files)}")
    g_phase = (lambda k: guess.phases.get(k) if guess is not None and guess.success else None)
    phases: dict[str, PhaseSolution] = {}
    a = w.free_deceleration
    t1, t2 = bc.release1_time, bc.release2_time
    w1, w2 = bc.wheel_speed - a * t1, bc.wheel_speed - a * (t1 + t2)
    th_w1 = bc.release[2] + bc.wheel_speed * t1 - 0.5 * a * t1 ** 2

    # Release 2 and the pushrim impact do not depend on Release 1
    r2 = _guarded_phase(lambda: solve_release2(S, bc, g_phase("release2"), relaxation=relaxation), "release2",
                        bc.release1_end, bc.contact[:2], bc.release2_time)
    phases["release2"] = r2
    pre = np.array([*r2.y_end[2:], w2])
    hit = impact(S.push, [S.hub], bc.contact, pre, before=S.recovery)
    if bc.push_time > 0.0:
        push = _guarded_phase(lambda: solve_push(S, bc, g_phase("push"), relaxation=relaxation), "push",
                              bc.contact, bc.release, bc.push_time)
    else:
        push = _zero_push(S, bc.contact, hit.omega_plus)
    phases["push"] = push
    ke_push_end = kinetic_energy(S.push, bc.release, push.y_end[3:])
    ke_r2_start = _ke_rec(S, bc.release1_end, r2.v0, th_w1, w1)

    # Release 1's two ends have fixed configurations: their mass matrices once, for every member
    m_release = mass_matrix(S.recovery, np.array([bc.release[0], bc.release[1], bc.release[2]]))
    m_end = mass_matrix(S.recovery, np.array([bc.release1_end[0], bc.release1_end[1], th_w1]))

    # A neighbour that did not converge has no end state: its y_end / v0 are wherever its solver
    # stopped (a diverged Push reaches 1e50 rad/s), so its jump is left out of Release 1's objective
    # and that is said, instead of a lock time (and an admissibility verdict) chosen by rounding noise
    r2_ok = r2.success
    push_ok = push.success and (bc.push_time > 0.0 or r2_ok)    # a zero-length Push projects Release 2's end

    ke_release, ke_end = QuadraticForm(m_release), QuadraticForm(m_end)

    def muscle_jumps(r1: PhaseSolution) -> tuple[float, float]:
        v0, y_end = r1.v0, r1.y_end
        ke0 = ke_release(float(v0[0]), float(v0[1]), float(bc.wheel_speed))
        ke1 = ke_end(float(y_end[2]), float(y_end[3]), float(w1))
        # the release and the Release 1 -> Release 2 jumps
        return (ke0 - ke_push_end if push_ok else 0.0), (ke_r2_start - ke1 if r2_ok else 0.0)

    muscle_cost = JumpCost(muscle_jumps)

    r1 = _guarded_phase(lambda: solve_release1(S, bc, params, muscle_cost, g_phase("release1")), "release1",
                        bc.release[:2], bc.release1_end, bc.release1_time)
    left_out = [f"the {j} jump ({why})" for j, why, ok in
                (("release", "Push did not converge" if bc.push_time > 0.0 else
                  "the zero-length Push projects a Release 2 that did not converge", push_ok),
                 ("Release 1 -> Release 2", "Release 2 did not converge", r2_ok)) if not ok]
    if left_out and params.lock_time_s is None:
        r1 = r1.noted(f"lock time chosen without {' and '.join(left_out)}: a phase that did not converge has "
                      f"no end state to jump from, so this member is not the stroke's min-cost one")
        notes.append(f"Release 1: {r1.notes[-1]}")
    phases["release1"] = r1
    phases = {k: phases[k] for k in PHASES}
    impact_info = {"pre_deg_s": np.degrees(pre).tolist(), "post_deg_s": np.degrees(hit.omega_plus).tolist(),
                   "energy_before_J": hit.energy_before, "energy_after_J": hit.energy_after,
                   "energy_loss_J": hit.energy_loss}
    failed = [k for k, ph in phases.items() if not ph.success]
    if failed:
        msg = "; ".join(f"{k} (set by {', '.join(PHASE_PARAMETERS[k])}): {phases[k].message}" for k in failed)
        return StrokeResult(False, Status.PART_FAILED, f"phase(s) did not converge: {msg}", params, bc, phases, None, impact_info,
                            notes, S)
    ledger = _ledger(S, bc, params, phases, hit, pre, (w1, w2, th_w1))
    notes += [f"Release 1 lock rule: {r1.rule}", *r1.notes]
    return StrokeResult(True, Status.SUCCESS, "converged", params, bc, phases, ledger, impact_info, notes, S)


def _guarded_phase(solve, key: str, q0, qf, T) -> PhaseSolution:
    """One phase of the stroke with SciPy's failures made its message (:func:`.bvp.guarded`)."""
    return guarded(solve, key, q0, qf, T, f"{PHASE_TITLES[key]} (its BVP set by {', '.join(PHASE_PARAMETERS[key])})")


def _ledger(S, bc, params, phases, hit, pre, wheel) -> Ledger:
    w1, w2, th_w1 = wheel
    push, r1, r2 = (phases[k] for k in PHASES)
    tp, t1, t2 = bc.push_time, bc.release1_time, bc.release2_time
    a = S.config.wheel.free_deceleration
    coords3 = S.recovery.coordinates
    entries = []
    v_push_end = push.y_end[3:]
    v_r1_0 = np.array([*r1.v0, bc.wheel_speed])
    entries.append(LedgerEntry("release (push -> release 1)", "muscle", tp,
                               kinetic_energy(S.push, bc.release, v_push_end),
                               kinetic_energy(S.recovery, bc.release, v_r1_0), coords3, v_push_end, v_r1_0))
    for e in r1.events:
        wl = bc.wheel_speed - a * e.time
        thl = bc.release[2] + bc.wheel_speed * e.time - 0.5 * a * e.time ** 2
        entries.append(LedgerEntry("elbow lock (release 1)", "impact", tp + e.time,
                                   _ke_rec(S, e.q, e.v_before, thl, wl), _ke_rec(S, e.q, e.v_after, thl, wl),
                                   coords3, np.array([*e.v_before, wl]), np.array([*e.v_after, wl])))
    v_r1_end = np.array([*r1.y_end[2:], w1])
    v_r2_0 = np.array([*r2.v0, w1])
    entries.append(LedgerEntry("release 1 -> release 2", "muscle", tp + t1,
                               _ke_rec(S, bc.release1_end, r1.y_end[2:], th_w1, w1),
                               _ke_rec(S, bc.release1_end, r2.v0, th_w1, w1), coords3, v_r1_end, v_r2_0))
    t_c = tp + t1 + t2
    entries.append(LedgerEntry("pushrim contact", "impact", t_c, hit.energy_before, hit.energy_after, coords3,
                               pre, hit.omega_plus))
    entries.append(LedgerEntry("braking at contact (-> push)", "muscle", t_c, hit.energy_after,
                               kinetic_energy(S.push, bc.contact, push.v0), coords3, hit.omega_plus, push.v0))
    tau = S.recovery.rolling_torque
    turn_rec = bc.wheel_speed * (t1 + t2) - 0.5 * a * (t1 + t2) ** 2
    turn_push = bc.release[2] - bc.contact[2]
    dissipated = tau * turn_rec + S.push.rolling_torque * turn_push
    distance = (turn_rec + turn_push) * S.config.wheel.radius
    notes = ("dE = dKE at every jump (configurations are continuous)",
             "pushrim contact: recovery-system kinetic energy before, push-system after (docs/modelling-choices.md#impact-systems)",
             "dissipated = rolling torque x wheel turn, recovery and Push")
    return Ledger(tuple(entries), distance, tp + t1 + t2, dissipated, notes)


# ----------------------------------------------------------------------------------------------
# The Release 1 family made visible (docs/modelling-choices.md#lock-rule)


@dataclass(frozen=True)
class LockFamilyMember(Result):
    """One stroke of the Release 1 family: the lock time fixed (s after release), its lock loss,
    muscle energy, impact loss (J) and cost (J/m); nan where the member is inadmissible or did not
    converge (``success`` False, ``status`` and ``message`` say why)."""

    lock_time: float
    success: bool
    status: Status
    lock_loss: float
    muscle_energy: float
    impact_loss: float
    cost_per_metre: float
    message: str

    def as_dict(self) -> dict[str, Any]:
        nan_none = (lambda x: None if not math.isfinite(x) else x)
        return {"lock_time_s": self.lock_time, "success": self.success, "status": int(self.status),
                "lock_loss_J": nan_none(self.lock_loss),
                "muscle_energy_J": nan_none(self.muscle_energy), "impact_loss_J": nan_none(self.impact_loss),
                "cost_J_per_m": nan_none(self.cost_per_metre), "message": self.message}


@dataclass(frozen=True)
class LockFamily(Result):
    """The Release 1 family of a stroke (one member per lock time) and the stroke the lock rule
    chose (``chosen``: the min-cost member, or the fixed lock time of the parameters).  ``success``
    and ``status`` are the chosen stroke's; ``message`` counts the admissible members."""

    members: tuple[LockFamilyMember, ...]
    chosen: StrokeResult
    success: bool
    status: Status
    message: str

    @property
    def admissible(self) -> tuple[LockFamilyMember, ...]:
        return tuple(m for m in self.members if m.success)

    @property
    def chosen_lock_loss(self) -> float | None:
        """Lock loss (J) of the chosen stroke; None if it did not converge."""
        return _lock_loss(self.chosen) if self.chosen.ledger is not None else None

    def lock_time_for_loss(self, loss: float) -> float | None:
        """Lock time (s) at which the lock loss equals ``loss`` (J), interpolated between the two
        admissible members that bracket it; None when no pair does."""
        ok = self.admissible
        for a, b in zip(ok[:-1], ok[1:]):
            if (a.lock_loss - loss) * (b.lock_loss - loss) <= 0.0 and a.lock_loss != b.lock_loss:
                return a.lock_time + (loss - a.lock_loss) * (b.lock_time - a.lock_time) / (b.lock_loss - a.lock_loss)
        return None

    def as_dict(self) -> dict[str, Any]:
        c = self.chosen
        return {"success": self.success, "status": int(self.status), "message": self.message,
                "members": [m.as_dict() for m in self.members],
                "chosen": {"lock_time_s": c.lock_time, "rule": c.phases["release1"].rule,
                           "muscle_energy_J": c.ledger.muscle_energy if c.ledger else None,
                           "lock_loss_J": self.chosen_lock_loss}}

    def table(self) -> str:
        """The family as a plain-text table (lock time, lock loss, muscle energy, cost)."""
        lines = [f"{'lock time (s)':>13} {'lock loss (J)':>14} {'muscle (J)':>11} {'impact (J)':>11} "
                 f"{'cost (J/m)':>11}  note"]
        for m in self.members:
            if m.success:
                lines.append(f"{m.lock_time:13.4f} {m.lock_loss:14.4f} {m.muscle_energy:11.4f} {m.impact_loss:11.4f} "
                             f"{m.cost_per_metre:11.4f}")
            else:
                lines.append(f"{m.lock_time:13.4f} {'-':>14} {'-':>11} {'-':>11} {'-':>11}  {m.message[:70]}")
        c = self.chosen
        if c.ledger is not None:
            lines.append(f"chosen: lock time {c.lock_time:.4f} s, lock loss {self.chosen_lock_loss:.4f} J, muscle "
                         f"{c.ledger.muscle_energy:.4f} J ({c.phases['release1'].rule})")
        return "\n".join(lines)


def _lock_loss(result: StrokeResult) -> float:
    return float(-sum(e.delta for e in result.ledger.entries if e.boundary == "elbow lock (release 1)"))


def lock_family(params: StrokeParameters, lock_times: Sequence[float] | None = None, *,
                system_config: BodyConfig | str | None = None, samples: int = 24,
                systems: StrokeSystems | None = None, progress=None) -> LockFamily:
    """Solve the stroke with the Release 1 lock fixed at each of ``lock_times`` (s after release;
    default ``samples`` times spread over Release 1) and with the parameters' own rule.

    Members are solved in order of lock time, each seeded by the last converged one (continuation
    along the family); lock times before the family's edge, and (admissible rule) members that do
    not come back inside the limit by the margin, are reported as inadmissible with the reason.
    Under the admissible rule the family's edge itself (the choice of ``lock_margin_deg: null``) is
    added as a member when the default times are used, so the table shows why it is refused.
    ``progress(i, n)`` is called after each member."""
    params = params.coerced()
    S = systems if systems is not None else build_systems(params, system_config)
    t1 = params.release1_time_s
    times = (np.linspace(0.02 * t1, 0.98 * t1, samples) if lock_times is None
             else np.asarray(sorted(float(t) for t in lock_times)))
    chosen = solve_stroke(params, systems=S)
    if lock_times is None and params.lock_margin_deg is not None and params.lock_time_s is None:
        edge = solve_stroke(params.with_values(lock_margin_deg=None), systems=S)
        if edge.success and edge.phases["release1"].on_family_edge and edge.lock_time not in times:
            times = np.sort(np.append(times, edge.lock_time))
    members = []
    guess = chosen if chosen.success else None
    for i, t_lock in enumerate(times):
        r = solve_stroke(params.with_values(lock_time_s=float(t_lock)), systems=S, guess=guess)
        if r.success:
            led = r.ledger
            members.append(LockFamilyMember(float(t_lock), True, Status.SUCCESS, _lock_loss(r), led.muscle_energy,
                                            led.impact_loss, led.cost_per_metre, r.message))
            guess = r
        else:
            nan, r1 = math.nan, r.phases["release1"]
            members.append(LockFamilyMember(float(t_lock), False, r.status if r1.success else r1.status,
                                            nan, nan, nan, nan, r1.message))
        if progress is not None:
            progress(i + 1, len(times))
    n_ok = sum(m.success for m in members)
    return LockFamily(tuple(members), chosen, chosen.success, chosen.status,
                      f"{n_ok} of {len(members)} members admissible; chosen stroke: {chosen.message}")
