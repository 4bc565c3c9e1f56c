"""Inertia of a segment idealized as a uniform solid frustum (thesis 4.5.2 and Appendix A).

The segment's radius varies linearly from ``proximal_radius`` at the proximal end to
``distal_radius`` at the distal end. The thesis writes the result with the small radius R_S, the
big radius R_B, mu = R_S / R_B and sigma = 1 + mu + mu^2, assuming the proximal end is the big one;
here the same integrals are written in the two end radii directly, so either end may be the
bigger. Results are about axes through the centre of mass: ``transverse_inertia`` is I_x = I_y
(axes perpendicular to the long axis), ``axial_inertia`` is I_z (about the long axis).
"""

from __future__ import annotations

from dataclasses import dataclass

from wheelchair_ros.model.errors import InvalidParameterError


@dataclass(frozen=True)
class FrustumInertia:
    """Centre of mass and principal moments of inertia of a uniform frustum (SI units)."""

    mass: float
    length: float
    com_from_proximal: float
    transverse_inertia: float
    axial_inertia: float

    @property
    def com_fraction(self) -> float:
        """Centre-of-mass distance from the proximal end as a fraction of the length."""
        return self.com_from_proximal / self.length


def _require_positive(name: str, value: float) -> float:
    value = float(value)
    if not value > 0.0:
        raise InvalidParameterError(name, value, "must be a positive finite number")
    if value == float("inf"):
        raise InvalidParameterError(name, value, "must be finite")
    return value


def frustum_inertia(mass: float, length: float, proximal_radius: float,
                    distal_radius: float) -> FrustumInertia:
    """Centre of mass and moments of inertia through it of a uniform frustum (Appendix A).

    With a = proximal_radius, b = distal_radius and s2 = a^2 + a b + b^2 (so the volume is
    pi L s2 / 3):

    * centre of mass from the proximal end: z = L (a^2 + 2ab + 3b^2) / (4 s2)
      (the thesis's z_cm = L - L (mu^2 + 2 mu + 3) / (4 sigma) when a is the big radius);
    * axial: I_z = 3 m (a^4 + a^3 b + a^2 b^2 + a b^3 + b^4) / (10 s2);
    * transverse about the proximal end: I_0 = I_z / 2 + m L^2 (a^2 + 3ab + 6b^2) / (10 s2),
      moved to the centre of mass with the parallel-axis theorem, I_x = I_0 - m z^2.
    """
    m = _require_positive("mass", mass)
    length = _require_positive("length", length)
    a = _require_positive("proximal_radius", proximal_radius)
    b = _require_positive("distal_radius", distal_radius)
    s2 = a * a + a * b + b * b
    z = length * (a * a + 2.0 * a * b + 3.0 * b * b) / (4.0 * s2)
    axial = 3.0 * m * (a**4 + a**3 * b + a * a * b * b + a * b**3 + b**4) / (10.0 * s2)
    transverse_end = 0.5 * axial + m * length**2 * (a * a + 3.0 * a * b + 6.0 * b * b) / (10.0 * s2)
    return FrustumInertia(mass=m, length=length, com_from_proximal=z,
                          transverse_inertia=transverse_end - m * z * z, axial_inertia=axial)
