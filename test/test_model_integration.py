"""Conservation over 1 s integrations (scipy solve_ivp, DOP853, rtol = atol = 1e-12).

Energy: |(T + V)(t) - (T + V)(0)| <= 1e-8 * max_t T (the phase's largest kinetic energy; T passes
through zero and V depends on the origin, so the scale is the kinetic energy). Fixed hub: the
constrained accelerations (Eq. 6.30) keep d^2 G/dt^2 = 0 from a consistent start; the method is
tight tolerances only (no Baumgarte term, no projection), and |G| stays below 1e-8 m.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from model_fixtures import config
from wheelchair_ros.model import (FixedHub, build_system, kinetic_energy, potential_energy,
                                  state_derivative)
from wheelchair_ros.model.impact import tangent_basis


def _integrate(system, y0, constraints=()):
    sol = solve_ivp(lambda t, y: state_derivative(system, y, constraints), (0.0, 1.0), y0,
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=False,
                    t_eval=np.linspace(0.0, 1.0, 201))
    assert sol.status == 0, sol.message
    return sol


def _energy_drift(system, sol):
    n = system.n
    t = [kinetic_energy(system, y[:n], y[n:]) for y in sol.y.T]
    e = np.array([ti + potential_energy(system, y[:n]) for ti, y in zip(t, sol.y.T)])
    return np.max(np.abs(e - e[0])) / max(t)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", ["athlete_piston", "athlete_trunk"])
def test_unconstrained_energy_conserved(name):
    system = build_system(config(name), "none")
    y0 = np.concatenate((np.radians([-40.0, -80.0, 20.0][:system.n]), [3.0, -4.0, 2.0][:system.n]))
    assert _energy_drift(system, _integrate(system, y0)) <= 1e-8


@pytest.mark.timeout(120)
def test_fixed_hub_stays_fixed_and_conserves_energy():
    system = build_system(config("athlete_piston"), "attached", rolling_resistance=False)
    theta0 = np.radians([-43.575, -85.825, 37.711])
    hub = FixedHub.at_configuration(system, theta0)
    a = tangent_basis(hub.jacobian(theta0))
    omega0 = a[:, 0] * (16.0 / a[2, 0])            # wheel at about 920 deg/s
    sol = _integrate(system, np.concatenate((theta0, omega0)), [hub])
    g = max(np.max(np.abs(hub.residual(y[:3]))) for y in sol.y.T)
    assert g < 1e-8
    assert _energy_drift(system, sol) <= 1e-8
    assert np.degrees(np.ptp(sol.y[2])) > 30.0   # the four-bar linkage really moved
