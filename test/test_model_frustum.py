"""Frustum inertia (thesis Appendix A) against numerical integration, the thesis's own
mu/sigma closed forms, and Table 4.5 (docs/modelling-choices.md#frustum-inertia)."""

from __future__ import annotations

import math

import pytest
from scipy import integrate

from wheelchair_ros.model.errors import InvalidParameterError
from wheelchair_ros.model.frustum import frustum_inertia

# Table 4.2: mass (kg), length (m), proximal radius (m), distal radius (m)
UPPER_ARM = (2.077, 0.275, 0.054, 0.042)
FOREARM = (1.692, 0.253, 0.038, 0.029)


def _by_quadrature(mass, length, a, b):
    """Stack thin disks along the axis: each disk of radius r has I_axial = dm r^2 / 2 and
    I_transverse = dm (r^2 / 4 + z^2) about the proximal end."""
    def radius(z):
        return a + (b - a) * z / length

    volume = integrate.quad(lambda z: math.pi * radius(z) ** 2, 0, length)[0]
    rho = mass / volume
    z_cm = integrate.quad(lambda z: rho * math.pi * radius(z) ** 2 * z, 0, length)[0] / mass
    axial = integrate.quad(lambda z: rho * math.pi * radius(z) ** 4 / 2, 0, length)[0]
    end = integrate.quad(lambda z: rho * math.pi * radius(z) ** 2 * (radius(z) ** 2 / 4 + z * z),
                         0, length)[0]
    return z_cm, end - mass * z_cm ** 2, axial


def _thesis_closed_form(mass, length, big, small):
    """Appendix A as printed (big radius at the proximal end)."""
    mu = small / big
    sigma = 1 + mu + mu * mu
    ix = 3 * mass / (80 * sigma ** 2) * (4 * sigma * (small ** 2 * sigma + small * big + big ** 2)
                                         + length ** 2 * (mu ** 4 + 4 * mu ** 3 + 10 * mu ** 2
                                                          + 4 * mu + 1))
    iz = 3 * mass / (10 * sigma) * (small ** 2 * sigma + small * big + big ** 2)
    z_cm = length - length / (4 * sigma) * (mu ** 2 + 2 * mu + 3)
    return z_cm, ix, iz


@pytest.mark.parametrize("params", [UPPER_ARM, FOREARM, (3.0, 0.4, 0.02, 0.05),
                                    (1.0, 0.3, 0.04, 0.04)])
def test_matches_quadrature(params):
    f = frustum_inertia(*params)
    z_cm, ix, iz = _by_quadrature(*params)
    assert f.com_from_proximal == pytest.approx(z_cm, rel=1e-10)
    assert f.transverse_inertia == pytest.approx(ix, rel=1e-10)
    assert f.axial_inertia == pytest.approx(iz, rel=1e-10)


@pytest.mark.parametrize("params", [UPPER_ARM, FOREARM])
def test_matches_thesis_closed_form(params):
    f = frustum_inertia(*params)
    z_cm, ix, iz = _thesis_closed_form(*params)
    assert f.com_from_proximal == pytest.approx(z_cm, rel=1e-12)
    assert f.transverse_inertia == pytest.approx(ix, rel=1e-12)
    assert f.axial_inertia == pytest.approx(iz, rel=1e-12)


@pytest.mark.parametrize("params, table", [
    (UPPER_ARM, (0.0139, 0.00247, 45.9)),
    (FOREARM, (0.00931, 0.000994, 45.7)),
])
def test_table_4_5_within_3_percent(params, table):
    f = frustum_inertia(*params)
    ix, iz, com_pct = table
    assert f.transverse_inertia == pytest.approx(ix, rel=0.03)
    assert f.axial_inertia == pytest.approx(iz, rel=0.03)
    assert 100 * f.com_fraction == pytest.approx(com_pct, rel=0.03)


def test_fact_8_values():
    """Regression baselines: the App. A frustum formulas on Table 4.2's segments, evaluated 2026-12-17
    (upper arm 0.014101, 0.0024548 kg m^2, 45.855 %; forearm 0.0093428, 0.00097787 kg m^2, 45.549 %)."""
    up = frustum_inertia(*UPPER_ARM)
    fore = frustum_inertia(*FOREARM)
    assert (up.transverse_inertia, up.axial_inertia, 100 * up.com_fraction) == pytest.approx(
        (0.0141, 0.00245, 45.85), rel=5e-3)
    assert (fore.transverse_inertia, fore.axial_inertia, 100 * fore.com_fraction) == pytest.approx(
        (0.00934, 0.000978, 45.55), rel=5e-3)


def test_cylinder_limit():
    m, length, r = 2.0, 0.3, 0.05
    f = frustum_inertia(m, length, r, r)
    assert f.com_fraction == pytest.approx(0.5, rel=1e-14)
    assert f.axial_inertia == pytest.approx(m * r * r / 2, rel=1e-14)
    assert f.transverse_inertia == pytest.approx(m * (3 * r * r + length ** 2) / 12, rel=1e-14)


@pytest.mark.parametrize("bad, name", [
    ((0.0, 0.3, 0.05, 0.04), "mass"), ((-1.0, 0.3, 0.05, 0.04), "mass"),
    ((1.0, 0.0, 0.05, 0.04), "length"), ((1.0, 0.3, -0.05, 0.04), "proximal_radius"),
    ((1.0, 0.3, 0.05, float("nan")), "distal_radius"),
])
def test_bad_input(bad, name):
    with pytest.raises(InvalidParameterError) as info:
        frustum_inertia(*bad)
    assert info.value.name == name
