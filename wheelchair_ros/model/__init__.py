"""The thesis's mechanics (Schenk 2000, chapters 6 and 8): pure numpy/scipy, never imports rclpy.

Public API (import from ``wheelchair_ros.model``)
-------------------------------------------------

Units are SI and radians throughout; degrees appear only in configuration keys ending in ``_deg``.

Building systems (immutable; build once, reuse)::

    from wheelchair_ros.model import load_config, arm_system, recovery_system, push_system
    cfg = load_config("athlete_piston")        # config/athlete_piston.yaml, or any path
    arm = arm_system(cfg)                      # coordinates ("upper_arm", "forearm")
    rec = recovery_system(cfg)                 # ("upper_arm", "forearm", "wheel"): arm + FREE
                                               #   wheel spinning about the fixed hub, decelerated
                                               #   by a constant torque (Eq. 3.1: 72.19 deg/s^2)
    push = push_system(cfg)                    # same coordinates: wheel ATTACHED at the wrist,
                                               #   R_p = pushrim radius; add FixedHub(push)
    build_system(cfg, wheel="none" | "free" | "attached", rolling_resistance=True)

``config/athlete_trunk.yaml`` is the 3-segment athlete (trunk, upper_arm, forearm [, wheel]).
``System`` fields: ``coordinates``, ``n``, ``relation`` (R), ``lengths_matrix`` (R-tilde),
``point_masses`` (diag M), ``ones_tilde``, ``mass_coupling`` (C = R^T M R), ``gamma``,
``wheel_index``, ``rolling_torque`` (N m), ``hub`` (configured hub position, m), ``config``;
``system.index(name)`` gives a coordinate's position (UnknownSegmentError otherwise).

State: ``theta`` (rad) and ``omega`` (rad/s), numpy arrays of shape (s,) in
``system.coordinates`` order; each angle is the segment's horizon angle, proximal to distal end,
counterclockwise from x, y up. The wheel coordinate is the angle of the wheel segment from the
pushrim contact point (wrist) to the hub, so hub = wrist + R_p (cos th_wheel, sin th_wheel) in
both recovery and push (docs/modelling-choices.md#push-chain). ODE state vector: ``y = [theta, omega]`` (2s,).

Dynamics (reference, readable matrix form, Table 6.1)::

    mass_matrix(system, theta) -> M (s, s);  sine_matrix(system, theta) -> S (s, s)
    applied_forces(system, theta, omega) -> -S w^2 - cos(Theta) Gamma + Q_nc (N m)
    unconstrained_acceleration(system, theta, omega) -> theta_ddot           (Eq. 6.24)
    constrained_acceleration(system, constraints, theta, omega, check=True)
        -> ConstrainedAcceleration(acceleration, multipliers, generalized_constraint_force,
                                   reactions, residual)                      (Eq. 6.30-6.31)
    state_derivative(system, y, constraints=()) -> dy/dt  (for solve_ivp: lambda t, y: ...)
    kinetic_energy(system, theta, omega), potential_energy(system, theta)    (Eq. 6.14-6.15)
    quadratic_energy(M, omega)                       (Eq. 6.15 with M already evaluated)
    QuadraticForm(M)(*omega)                         (the same in Python floats, M fixed)

Constraints (``Constraint`` subclasses bound to a system: residual, jacobian (s x k),
hessian_term, reactions)::

    FixedHub(push)                        # hub at the configured D, theta_hub; 1 mm tolerance
    FixedHub(push, hub_xy) / FixedHub.at_configuration(push, theta)
    JointLimit(sys, "upper_arm", "forearm", math.radians(160), "max")   # 0.1 deg tolerance
        .angle(theta) = pi - (th_prox - th_dist); .holds(lock_torque) False -> release
    JointRange(sys, prox, dist, min, max).limit_reached(theta) -> JointLimit | None
    JointRange.from_config(sys)
Reactions: fixed hub ``{"hub_x", "hub_y"}`` = force of the axle on the hub (N); joint limit
``{"lock_torque"}`` = torque on the distal segment (N m; <= 0 while a max limit holds).

Impacts (projection theorem 8.18 as in 8.5)::

    impact(post_system, constraints, theta, omega_minus, before=pre_system) -> ImpactResult
        (omega_plus, generalized_impulse, multipliers, impulses, energy_before/after/loss, ...)
    pushrim_contact(cfg, theta, omega_minus, hub=None)  # recovery -> push at the pushrim
    project_velocity(M_after, J, omega_minus, M_before=None), tangent_basis(J)

Fast path (numba; ``from wheelchair_ros.model import fast``, imported on demand so the core
loads without numba). Pack once, then call from Python or from inside your own ``@njit`` code::

    p = fast.pack(system, constraints)        # float64 1-D parameter vector (layout in fast)
    out = np.empty(fast.output_size(p))       # s + k: [theta_ddot, Lambda]
    work = np.empty(fast.work_size(p))
    fast.accelerations(p, theta, omega, out)             # Eq. 6.24 / 6.30
    fast.accelerations_work(p, theta, omega, out, work)  # no allocation
    fast.derivative(p, y, dy, work)           # dy = [omega, theta_ddot]; Lambda in work[:k]
    fast.residual(p, theta, g_out); fast.kinetic_energy(p, theta, omega)
Multipliers have the reference's signs (fixed hub: Lambda = -axle force on the hub, N;
joint limit: lock torque, N m). Tested equal to the reference to 1e-12 relative.

Frustum inertia (Appendix A): ``frustum_inertia(mass, length, proximal_radius, distal_radius)``.

Errors (all ``ModelError``, a ``ValueError``): InvalidParameterError, UnknownSegmentError,
ConfigError, ConstraintViolationError, SingularConstraintError, IncompatibleSystemsError,
StateShapeError.
"""

from wheelchair_ros.model.body import (System, arm_system, build_system, push_system,
                                       recovery_system)
from wheelchair_ros.model.config import BodyConfig, config_path, load_config
from wheelchair_ros.model.constraints import Constraint, FixedHub, JointLimit, JointRange
from wheelchair_ros.model.dynamics import (ConstrainedAcceleration, QuadraticForm, applied_forces,
                                           constrained_acceleration, kinetic_energy, mass_matrix,
                                           potential_energy, quadratic_energy, sine_matrix,
                                           state_derivative, unconstrained_acceleration)
from wheelchair_ros.model.errors import (ConfigError, ConstraintViolationError,
                                         IncompatibleSystemsError, InvalidParameterError,
                                         ModelError, SingularConstraintError, StateShapeError,
                                         UnknownSegmentError)
from wheelchair_ros.model.frustum import FrustumInertia, frustum_inertia
from wheelchair_ros.model.impact import (ImpactResult, impact, project_velocity, pushrim_contact,
                                         tangent_basis)
from wheelchair_ros.model.kinematics import point_positions, point_velocities, segment_ends

__all__ = [
    "BodyConfig", "ConfigError", "ConstrainedAcceleration", "Constraint",
    "ConstraintViolationError", "FixedHub", "FrustumInertia", "ImpactResult",
    "IncompatibleSystemsError", "InvalidParameterError", "JointLimit", "JointRange", "ModelError", "QuadraticForm",
    "SingularConstraintError", "StateShapeError", "System", "UnknownSegmentError",
    "applied_forces", "arm_system", "build_system", "config_path", "constrained_acceleration",
    "frustum_inertia", "impact", "kinetic_energy", "load_config", "mass_matrix",
    "point_positions", "point_velocities", "potential_energy", "project_velocity",
    "push_system", "pushrim_contact", "quadratic_energy", "recovery_system", "segment_ends", "sine_matrix",
    "state_derivative", "tangent_basis", "unconstrained_acceleration",
]
