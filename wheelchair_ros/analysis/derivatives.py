"""Central differences (thesis Eq. 4.2, 4.6, 4.12, 5.5, 5.7), offline and streaming; a causal
backward difference for live displays that cannot wait one frame."""

from __future__ import annotations

import numpy as np


def central_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """d x/dt along axis 0: (x[t+1] - x[t-1]) / (2 dt) inside; second-order one-sided at the ends."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] < 3:
        return np.full_like(x, np.nan)
    return np.gradient(x, dt, axis=0, edge_order=2)


class StreamingCentralDifference:
    """Central difference on a stream: ``step(x)`` returns the derivative at the *previous* frame.

    The centred formula needs frame t+1, so its output is one frame late (None until three
    frames have been seen). Inside the trial it equals :func:`central_difference` exactly.
    """

    lag = 1      # frames between the frame a derivative belongs to and the frame that produced it

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self._prev2: np.ndarray | None = None
        self._prev: np.ndarray | None = None

    def step(self, x: np.ndarray) -> np.ndarray | None:
        x = np.asarray(x, dtype=np.float64)
        out = None if self._prev2 is None else (x - self._prev2) / (2.0 * self.dt)
        self._prev2, self._prev = self._prev, x
        return out


class StreamingBackwardDifference:
    """Backward difference on a stream: ``step(x)`` returns (x[t] - x[t-1]) / dt for the *current*
    frame (None for the first), with no wait.

    It is first order: for a smooth signal it equals the derivative at t - dt/2, so it differs
    from the central difference at t by about (dt/2) |x''| (the test bounds it). Not the thesis's
    formula; a choice for live displays where the central difference's one-frame wait (8.3 ms at
    120 Hz) matters more than that error.
    """

    lag = 0

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self._prev: np.ndarray | None = None

    def step(self, x: np.ndarray) -> np.ndarray | None:
        x = np.asarray(x, dtype=np.float64)
        out = None if self._prev is None else (x - self._prev) / self.dt
        self._prev = x
        return out


def backward_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """(x[t] - x[t-1]) / dt along axis 0, NaN at the first frame: the offline twin of
    :class:`StreamingBackwardDifference`."""
    x = np.asarray(x, dtype=np.float64)
    out = np.full_like(x, np.nan)
    out[1:] = (x[1:] - x[:-1]) / dt
    return out


STREAMING_DIFFERENCES = {"central": StreamingCentralDifference, "backward": StreamingBackwardDifference}
OFFLINE_TWINS = {"central": central_difference, "backward": backward_difference}
