"""Positions and velocities of the point masses and segment ends (thesis Eq. 6.2-6.5, 6.5.2)."""

from __future__ import annotations

import numpy as np

from wheelchair_ros.model.body import System


def point_positions(system: System, theta: np.ndarray) -> np.ndarray:
    """x, y of every point mass (rows of R, Eq. 6.2-6.3), shape (p, 2), m.

    The disk pseudo-point's row (``ones_tilde`` = 0) is no physical position; use
    ``system.real_points`` to select the physical ones.
    """
    theta, _ = system.check_state(theta)
    r = system.relation
    return system.point_origin + np.column_stack((r @ np.cos(theta), r @ np.sin(theta)))


def point_velocities(system: System, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """x-dot, y-dot of every point mass (Eq. 6.4-6.5), shape (p, 2), m/s."""
    theta, omega = system.check_state(theta, omega)
    r = system.relation
    return np.column_stack((-r @ (np.sin(theta) * omega), r @ (np.cos(theta) * omega)))


def segment_ends(system: System, theta: np.ndarray) -> np.ndarray:
    """Far end of every segment (rows of R-tilde; the wheel row is the hub in push), (s, 2), m."""
    theta, _ = system.check_state(theta)
    rt = system.lengths_matrix
    return system.segment_origin + np.column_stack((rt @ np.cos(theta), rt @ np.sin(theta)))
