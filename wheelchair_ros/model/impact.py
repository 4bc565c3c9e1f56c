"""Impacts: the projection theorem (thesis Eq. 8.17-8.18) computed as in section 8.5.

When a constraint engages (pushrim contact, a joint reaching its limit) the velocities jump to
the M-projection of the pre-impact velocities onto the tangent space T of the constraint. The
computation follows 8.5: factor M = W^T W (Cholesky), take an orthonormal basis A of the
nullspace of (dG/dTheta)^T, QR-factor W A = Q R and solve the triangular systems; no inverse is
formed.  numpy.linalg does each step (its LAPACK Cholesky, SVD and QR: no SciPy on the solve
path, whose import costs a warm ``solve`` ~0.3 s): the nullspace is the SVD's right singular
vectors past the numerical rank, with scipy.linalg.null_space's rank rule (singular values above
eps * max(m, n) * the largest one), and the triangular systems are solved by substitution.

The pre- and post-impact systems may differ (docs/modelling-choices.md#impact-systems): at pushrim contact the
pre-impact state belongs to the recovery system (arm + free wheel) and the post-impact state to the
push system (wheel attached, hub fixed). The tangent-space momentum is conserved,
A^T M_post v+ = A^T M_pre v-, which is Eq. 8.17 when both matrices are the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from wheelchair_ros.model.body import System, push_system, recovery_system
from wheelchair_ros.model.config import BodyConfig
from wheelchair_ros.model.constraints import (Constraint, FixedHub, check_independent,
                                              check_satisfied)
from wheelchair_ros.model.dynamics import mass_matrix
from wheelchair_ros.model.errors import IncompatibleSystemsError, InvalidParameterError
from wheelchair_ros.results import Result, Status


def tangent_basis(jacobian: np.ndarray) -> np.ndarray:
    """Orthonormal basis A (s x (s-k)) of the nullspace of J^T, J = dG/dTheta (s x k): the right
    singular vectors of J^T past its numerical rank (scipy.linalg.null_space's rule, see module)."""
    if jacobian.shape[1] == 0:
        return np.eye(jacobian.shape[0])
    _, sv, vh = np.linalg.svd(jacobian.T, full_matrices=True)
    tol = np.amax(sv, initial=0.0) * np.finfo(sv.dtype).eps * max(jacobian.shape)
    return vh[int(np.sum(sv > tol)):].T


def _solve_upper(r: np.ndarray, b: np.ndarray, transposed: bool = False) -> np.ndarray:
    """x with R x = b (``transposed``: R^T x = b) for upper-triangular R, by back (forward) substitution."""
    n = r.shape[0]
    x = np.empty(n)
    for i in (range(n) if transposed else reversed(range(n))):
        done = r[:i, i] @ x[:i] if transposed else r[i, i + 1:] @ x[i + 1:]
        x[i] = (b[i] - done) / r[i, i]
    return x


def project_velocity(mass_after: np.ndarray, jacobian: np.ndarray | None, omega_minus: np.ndarray,
                     mass_before: np.ndarray | None = None, *, basis: np.ndarray | None = None) -> np.ndarray:
    """Post-impact velocity v+ = A y with (A^T M_after A) y = A^T M_before v- (8.18, 8.19-8.20).

    Steps of 8.5: M_after = W^T W; A spans the tangent space; W A = Q R; then R^T z = A^T M_before
    v- and R y = z (with one matrix, z = Q^T W v-, exactly the thesis's R y = Q^T b-tilde).
    ``basis`` is A when the caller has it (a constraint whose Jacobian does not depend on the
    configuration, e.g. a joint lock); else it is :func:`tangent_basis` of ``jacobian``.
    """
    mass_before = mass_after if mass_before is None else mass_before
    w = np.linalg.cholesky(mass_after, upper=True)
    a = tangent_basis(jacobian) if basis is None else basis
    if a.shape[1] == 0:
        return np.zeros_like(omega_minus)
    _, r = np.linalg.qr(w @ a, mode="reduced")
    z = _solve_upper(r, a.T @ (mass_before @ omega_minus), transposed=True)
    return a @ _solve_upper(r, z)


@dataclass(frozen=True)
class ImpactResult(Result):
    """Outcome of :func:`impact`.

    Attributes:
        omega_minus, omega_plus: velocities before and after, rad/s.
        generalized_impulse: M_after v+ - M_before v-, N m s per coordinate (= dG/dTheta Lambda).
        multipliers: impulse multipliers Lambda (stacked in constraint order).
        impulses: Lambda as physical impulses, one dict per constraint (N s or N m s), e.g.
            ``{"hub_x": ..., "hub_y": ...}``, the axle's impulse on the hub.
        energy_before, energy_after, energy_loss: kinetic energies and their difference, J.
        success, status, message: the result shape of :mod:`wheelchair_ros.results` (an impact
            that cannot be computed raises instead, so a returned result is a success).
    """

    omega_minus: np.ndarray
    omega_plus: np.ndarray
    generalized_impulse: np.ndarray
    multipliers: np.ndarray
    impulses: tuple[dict[str, float], ...]
    energy_before: float
    energy_after: float
    energy_loss: float
    success: bool
    status: Status
    message: str


def impact(system: System, constraints: Sequence[Constraint], theta: np.ndarray,
           omega_minus: np.ndarray, *, before: System | None = None) -> ImpactResult:
    """Project ``omega_minus`` into the tangent space of ``constraints`` at ``theta``.

    ``system`` is the post-impact system the constraints belong to; ``before`` is the
    pre-impact system (default: the same). Both must have the same coordinates. ``theta`` must
    satisfy the constraints within their tolerances and the constraints must be independent.
    """
    before = system if before is None else before
    if before.coordinates != system.coordinates:
        raise IncompatibleSystemsError(before.coordinates, system.coordinates)
    theta, omega_minus = system.check_state(theta, omega_minus)
    for name, value in (("theta", theta), ("omega_minus", omega_minus)):
        if not np.all(np.isfinite(value)):
            raise InvalidParameterError(name, value.tolist(), "must be finite (no NaN or inf)")
    m_after = mass_matrix(system, theta)
    m_before = mass_matrix(before, theta)
    if constraints:
        check_satisfied(constraints, theta)
        jac = np.column_stack([c.jacobian(theta) for c in constraints])
        check_independent(constraints, jac)
    else:
        jac = np.zeros((system.n, 0))
    omega_plus = project_velocity(m_after, jac, omega_minus, m_before)
    impulse = m_after @ omega_plus - m_before @ omega_minus
    lam = np.linalg.lstsq(jac, impulse, rcond=None)[0] if jac.shape[1] else np.zeros(0)
    impulses, start = [], 0
    for c in constraints:
        impulses.append(c.reactions(theta, lam[start:start + c.size]))
        start += c.size
    e0 = 0.5 * float(omega_minus @ m_before @ omega_minus)
    e1 = 0.5 * float(omega_plus @ m_after @ omega_plus)
    names = ", ".join(c.name for c in constraints) or "no constraint"
    return ImpactResult(omega_minus, omega_plus, impulse, lam, tuple(impulses), e0, e1, e0 - e1,
                        True, Status.SUCCESS, f"projected onto {names}: kinetic energy {e0:.6g} J -> {e1:.6g} J")


def pushrim_contact(config: BodyConfig | str, theta: np.ndarray, omega_minus: np.ndarray, *,
                    hub: Sequence[float] | None = None) -> ImpactResult:
    """Pushrim impact: recovery state (arm + free wheel) onto the fixed-hub push system.

    ``theta`` = (body angles..., wheel segment angle) in the push chain's convention (hub = wrist
    + R_p u(theta_wheel)); ``hub`` defaults to the configured D, theta_hub.
    """
    push = push_system(config)
    return impact(push, [FixedHub(push, hub)], theta, omega_minus,
                  before=recovery_system(push.config))
