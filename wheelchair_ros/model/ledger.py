"""The energy ledger of a stroke (thesis 7.3, 9.2): every velocity jump, muscle or impact.

Within a ballistic phase the arm's energy is conserved and the wheel loses energy only to its
rolling resistance; all other energy changes happen as velocity jumps at phase boundaries and at
events inside phases.  Configurations are continuous across a jump, so its energy change is the
change in kinetic energy (the pushrim impact compares the recovery system's kinetic energy before
with the push system's after, docs/modelling-choices.md#impact-systems).

Each :class:`LedgerEntry` is classified as ``muscle`` (propulsive if dE > 0, braking if dE < 0) or
``impact`` (joint lock, pushrim contact).  :class:`Ledger` totals them as the thesis does (9.2):
muscle energy = sum of |dE| over muscle jumps, impact loss = -sum of dE over impacts, cost per metre
= muscle energy / distance, mean muscle power per metre = cost per metre / cycle time.  Because the
cycle is periodic, the jumps must sum to what the wheel's resistance dissipated (docs/modelling-choices.md#cycle-balance):
:attr:`Ledger.balance_residual`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wheelchair_ros.model.errors import ModelError


BALANCE_TOLERANCE = 1.0e-6
"""J.  A periodic cycle's jumps sum to the rolling resistance's dissipation
(:attr:`Ledger.balance_residual`, docs/modelling-choices.md#cycle-balance).  Solved strokes balance
to about 1e-9 J (the phases' tolerances; Piston Cycle 1: 9e-10 J), so a thousand times that separates
rounding from a spurious solution (one reached by continuation was off by 8.4 J)."""

@dataclass(frozen=True)
class LedgerEntry:
    """One velocity jump: where (``boundary``), when (cycle time, s), kind and energies (J).

    ``velocities_before``/``after`` are the generalized velocities (rad/s) of the coordinates named
    in ``coordinates``."""

    boundary: str
    kind: str
    time: float
    energy_before: float
    energy_after: float
    coordinates: tuple[str, ...]
    velocities_before: np.ndarray
    velocities_after: np.ndarray

    @property
    def delta(self) -> float:
        """Energy change dE (J)."""
        return self.energy_after - self.energy_before

    @property
    def label(self) -> str:
        if self.kind == "muscle":
            return "muscle (propulsive)" if self.delta >= 0 else "muscle (braking)"
        return "impact"

    def as_dict(self) -> dict:
        return {"boundary": self.boundary, "kind": self.kind, "label": self.label, "time_s": self.time,
                "energy_before_J": self.energy_before, "energy_after_J": self.energy_after,
                "delta_J": self.delta, "coordinates": list(self.coordinates),
                "velocities_before_deg_s": np.degrees(self.velocities_before).tolist(),
                "velocities_after_deg_s": np.degrees(self.velocities_after).tolist()}


@dataclass(frozen=True)
class Ledger:
    """All jumps of one cycle plus the cycle's distance, time and resistive dissipation."""

    entries: tuple[LedgerEntry, ...]
    distance: float
    cycle_time: float
    dissipated: float
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.distance > 0:      # cost per metre and mean power would be negative or infinite
            raise ModelError(f"ledger: distance {self.distance!r} m: a cycle must move the chair forward (a positive "
                             f"wheel turn; docs/modelling-choices.md#planar-frame), so no cost per metre is given")

    @property
    def muscle_energy(self) -> float:
        """Sum of |dE| over muscle jumps (J), the thesis's metabolic proxy (9.2)."""
        return float(sum(abs(e.delta) for e in self.entries if e.kind == "muscle"))

    @property
    def impact_loss(self) -> float:
        """Energy lost in impacts (J, positive)."""
        return float(-sum(e.delta for e in self.entries if e.kind == "impact"))

    @property
    def cost_per_metre(self) -> float:
        return self.muscle_energy / self.distance

    @property
    def power_per_metre(self) -> float:
        """Mean muscle power per metre (W/m)."""
        return self.cost_per_metre / self.cycle_time

    @property
    def jump_sum(self) -> float:
        return float(sum(e.delta for e in self.entries))

    @property
    def balance_residual(self) -> float:
        """Sum of all jumps minus the dissipated energy (J); zero for a periodic cycle (docs/modelling-choices.md#cycle-balance)."""
        return self.jump_sum - self.dissipated

    def entry(self, boundary: str) -> LedgerEntry:
        for e in self.entries:
            if e.boundary == boundary:
                return e
        raise KeyError(f"no ledger entry {boundary!r}; entries: {[e.boundary for e in self.entries]}")

    def as_dict(self) -> dict:
        return {"entries": [e.as_dict() for e in self.entries], "muscle_energy_J": self.muscle_energy,
                "impact_loss_J": self.impact_loss, "distance_m": self.distance,
                "cost_J_per_m": self.cost_per_metre, "power_W_per_m": self.power_per_metre,
                "dissipated_J": self.dissipated, "balance_residual_J": self.balance_residual,
                "notes": list(self.notes)}

    def table(self) -> str:
        """The ledger as a plain-text table."""
        lines = [f"{'boundary':<28} {'kind':<22} {'t (s)':>8} {'dE (J)':>10}"]
        for e in self.entries:
            lines.append(f"{e.boundary:<28} {e.label:<22} {e.time:8.4f} {e.delta:10.4f}")
        lines += [
            f"{'muscle energy':<60}{self.muscle_energy:10.4f} J",
            f"{'impact loss':<60}{self.impact_loss:10.4f} J",
            f"{'distance':<60}{self.distance:10.4f} m",
            f"{'cost':<60}{self.cost_per_metre:10.4f} J/m",
            f"{'mean muscle power':<60}{self.power_per_metre:10.4f} W/m",
            f"{'dissipated by rolling resistance':<60}{self.dissipated:10.4f} J",
            f"{'energy balance residual (jumps - dissipated)':<60}{self.balance_residual:10.2e} J",
        ]
        return "\n".join(lines)
