"""Mechanical energies of the wheel and the arm segments (thesis 4.5, 5.5, Table 5.1, App. A).

All energies are joules per frame, for one side (the thesis assumes symmetry). Rates use the
central difference of Eq. 4.2/4.6/4.12/5.7 (:func:`central_difference`). Heights are lab z
above ``floor`` (the lab origin by default). Segment inertias for the distributed-mass model come
from :func:`wheelchair_ros.model.frustum.frustum_inertia` (Appendix A).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wheelchair_ros.analysis import angles3d
from wheelchair_ros.analysis.angles import unwrap
from wheelchair_ros.analysis.deceleration import FreeWheelDeceleration
from wheelchair_ros.analysis.derivatives import central_difference
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.model.config import FREE_DECELERATION_KEY, BodyConfig, load_config
from wheelchair_ros.model.frustum import frustum_inertia

G = 9.81


@dataclass(frozen=True)
class SegmentParameters:
    """Structural parameters of one arm segment (Table 4.2)."""

    mass: float
    length: float
    com_from_proximal: float
    proximal_radius: float
    distal_radius: float

    @property
    def com_fraction(self) -> float:
        return self.com_from_proximal / self.length


@dataclass(frozen=True)
class BodyParameters:
    """Athlete and chair parameters: Tables 4.2 and 4.3 (left side) and 76.9 kg body mass; the
    free-wheel deceleration (Eq. 3.1) only when an athlete/chair file states it (:mod:`deceleration`)."""

    upper_arm: SegmentParameters = SegmentParameters(2.077, 0.275, 0.120, 0.054, 0.042)
    forearm: SegmentParameters = SegmentParameters(1.692, 0.253, 0.109, 0.038, 0.029)
    wheel_mass: float = 1.538
    wheel_radius: float = 0.328
    body_mass: float = 76.9
    chair_mass: float = 3.167
    g: float = G
    free_wheel_deceleration: FreeWheelDeceleration | None = None   # Eq. 3.1: only when stated (deceleration.py)

    @classmethod
    def from_config(cls, config: BodyConfig | str) -> BodyParameters:
        """The same parameters from a model configuration (``config/athlete_*.yaml`` name or path).

        Needs segments ``upper_arm`` and ``forearm`` with frustum radii and a wheel. The chair mass
        is recovered from the configuration's hub mass m_wh + m_rest/2 and all its modelled
        segments (thesis 6.3), so with the arm-only energies here any other modelled segment (a
        trunk) counts in ``rest_mass``.
        """
        cfg = config if isinstance(config, BodyConfig) else load_config(config)
        if cfg.wheel is None:
            raise AnalysisError(f"athlete configuration {cfg.name!r} has no wheel")
        arm = []
        for name in ("upper_arm", "forearm"):
            seg = cfg.segment(name)
            if seg.proximal_radius is None or seg.distal_radius is None:
                raise AnalysisError(f"athlete configuration {cfg.name!r}: segment {name!r} needs proximal_radius "
                                    f"and distal_radius (frustum, Appendix A)")
            arm.append(SegmentParameters(seg.mass, seg.length, seg.com, seg.proximal_radius, seg.distal_radius))
        w = cfg.wheel
        rest = 2.0 * (w.hub_mass - w.mass)
        chair = rest - cfg.body_mass + 2.0 * (sum(seg.mass for seg in cfg.segments) + w.mass)
        decel = (FreeWheelDeceleration(w.free_deceleration, f"{cfg.source or cfg.name} (wheel.{FREE_DECELERATION_KEY})",
                                       "athlete") if w.free_deceleration_stated else None)
        return cls(upper_arm=arm[0], forearm=arm[1], wheel_mass=w.mass, wheel_radius=w.radius,
                   body_mass=cfg.body_mass, chair_mass=chair, g=cfg.gravity, free_wheel_deceleration=decel)

    @property
    def rest_mass(self) -> float:
        """m_rest (4.5.1): body plus chair minus the modelled segments of both sides (arms, wheels)."""
        return (self.body_mass + self.chair_mass
                - 2.0 * (self.upper_arm.mass + self.forearm.mass + self.wheel_mass))


@dataclass
class SegmentEnergy:
    """Potential, translational (centre of mass) and rotational (about it) energies, J."""

    potential: np.ndarray
    kinetic: np.ndarray
    rotational: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.potential + self.kinetic + self.rotational


@dataclass
class Energies:
    """Energies per segment; ``unavailable`` names segments that could not be computed and why."""

    segments: dict[str, SegmentEnergy]
    unavailable: dict[str, str] = field(default_factory=dict)

    @property
    def total(self) -> np.ndarray:
        return sum(s.total for s in self.segments.values())


# --------------------------------------------------------------------------- wheel

def wheel_speed_3d(hub: np.ndarray, rim: np.ndarray, dt: float) -> np.ndarray:
    """omega_wh = |v_marker| / r_marker (Eq. 4.2-4.4), with the marker's velocity taken relative
    to the hub (identical to Eq. 4.2 when the hub is still, as on the roller) and r_marker the
    median hub-marker distance. Unsigned, rad/s."""
    rel = rim - hub
    r = np.nanmedian(np.linalg.norm(rel, axis=-1))
    return np.linalg.norm(central_difference(rel, dt), axis=-1) / r


def wheel_energy(hub_height: np.ndarray, omega: np.ndarray, params: BodyParameters) -> SegmentEnergy:
    """Wheel: V = g (m_wh + m_rest/2) hub height (4.5.1/5.5.1), T = 1/2 (m r^2 / 2) omega^2 (Eq. 4.5/5.6)."""
    v = params.g * (params.wheel_mass + 0.5 * params.rest_mass) * hub_height
    t = 0.25 * params.wheel_mass * params.wheel_radius ** 2 * omega ** 2
    return SegmentEnergy(potential=v, kinetic=np.zeros_like(t), rotational=t)


# --------------------------------------------------------------------------- 2D (Table 5.1)

Number = float | np.ndarray


def table51(theta_up: Number, theta_fore: Number, omega_up: Number, omega_fore: Number,
            params: BodyParameters, shoulder_height: Number = 0.0) -> tuple[Number, Number, Number, Number]:
    """Table 5.1 for point-mass upper arm and forearm from horizon angles and their rates.

    Returns (V_up, T_up, V_fore, T_fore); scalars or arrays alike (the streaming form calls it
    with one frame's floats). The shoulder is the chain's fixed origin at ``shoulder_height``.
    """
    up, fo = params.upper_arm, params.forearm
    z_up, z_fo, l_up = up.com_from_proximal, fo.com_from_proximal, up.length
    v_up = up.mass * params.g * (shoulder_height + z_up * np.sin(theta_up))
    v_fo = fo.mass * params.g * (shoulder_height + l_up * np.sin(theta_up) + z_fo * np.sin(theta_fore))
    t_up = 0.5 * up.mass * z_up ** 2 * omega_up ** 2
    t_fo = 0.5 * fo.mass * (z_fo ** 2 * omega_fore ** 2 + l_up ** 2 * omega_up ** 2
                            + 2 * l_up * z_fo * np.cos(theta_up - theta_fore) * omega_up * omega_fore)
    return v_up, t_up, v_fo, t_fo


def arm_energies_2d(theta_up: np.ndarray, theta_fore: np.ndarray, dt: float, params: BodyParameters,
                    shoulder_height: np.ndarray | float = 0.0) -> dict[str, SegmentEnergy]:
    """Point-mass upper arm and forearm energies of Table 5.1 over a trial (rates by Eq. 5.7)."""
    w_up, w_fo = central_difference(theta_up, dt), central_difference(theta_fore, dt)
    v_up, t_up, v_fo, t_fo = table51(theta_up, theta_fore, w_up, w_fo, params, shoulder_height)
    zero = np.zeros_like(t_up)
    return {"upper_arm": SegmentEnergy(v_up, t_up, zero), "forearm": SegmentEnergy(v_fo, t_fo, zero.copy())}


# --------------------------------------------------------------------------- 3D

def point_mass_energy_3d(prox: np.ndarray, dist: np.ndarray, seg: SegmentParameters, dt: float,
                         g: float = G, com_fraction: float | None = None, floor: float = 0.0) -> SegmentEnergy:
    """Point-mass segment: centre of mass on the prox -> dist line, V = m g z, T = 1/2 m |v|^2 (4.6-4.8)."""
    f = seg.com_fraction if com_fraction is None else com_fraction
    com = prox + f * (dist - prox)
    v = central_difference(com, dt)
    return SegmentEnergy(potential=seg.mass * g * (com[..., 2] - floor),
                         kinetic=0.5 * seg.mass * np.sum(v * v, axis=-1),
                         rotational=np.zeros(com.shape[:-1]))


def rotational_energy(axes: np.ndarray, dt: float, transverse: float, axial: float) -> np.ndarray:
    """1/2 sum I omega^2 about the segment axes (Eq. 4.13-4.15) from an orientation per frame.

    Euler xyz angles of the orientation (Eq. 4.9), unwrapped and differenced (Eq. 4.12), give the
    body angular velocity (the form consistent with Eq. 4.9, see :mod:`angles3d`).
    """
    theta = unwrap(angles3d.euler_xyz(axes))
    omega = angles3d.body_angular_velocity(theta, central_difference(theta, dt))
    return 0.5 * (transverse * (omega[..., 0] ** 2 + omega[..., 1] ** 2) + axial * omega[..., 2] ** 2)


def frustum_energy_3d(prox: np.ndarray, dist: np.ndarray, axes: np.ndarray, seg: SegmentParameters,
                      dt: float, g: float = G, floor: float = 0.0) -> SegmentEnergy:
    """Distributed-mass (frustum) segment: point-mass energy at the frustum's centre of mass plus
    the rotation about it (4.5.2, App. A)."""
    fr = frustum_inertia(seg.mass, seg.length, seg.proximal_radius, seg.distal_radius)
    pm = point_mass_energy_3d(prox, dist, seg, dt, g, com_fraction=fr.com_fraction, floor=floor)
    pm.rotational = rotational_energy(axes, dt, fr.transverse_inertia, fr.axial_inertia)
    return pm
