"""Input normalisation, the chain's first stage: up axis, label mapping and sampling rate.

Everything after this stage works in metres, in a right-handed z-up lab frame, on the chain's
markers in one fixed order, at one known sampling rate. Offline, the readers
(:func:`wheelchair_ros.analysis.io.read_trial`) convert units and call :func:`to_z_up` with the
marker set's ``up_axis``; live, ``MarkerFrame`` is metres by definition and
:class:`FrameNormaliser` applies the same :func:`to_z_up` and the marker set's label alternatives
to each frame.

The sampling rate of a stream is the source's: announced by it (a file's or capture system's
rate), or measured from its first stamps (:func:`rate_from_stamps`). A rate a user configures is
only a check (:func:`check_rate`): it must agree with the source's within :data:`RATE_TOLERANCE`.
"""

from __future__ import annotations

import numpy as np

from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.markerset import MarkerSet, RoleMap, resolve
from wheelchair_ros.analysis.trial import Trial

RATE_TOLERANCE = 1e-3        # relative: a configured rate further than 0.1 % from the source's is refused
RATE_FRAMES = 16             # frames after which a stream without an announced rate is timed by its stamps


class RateMismatchError(AnalysisError):
    """A configured sampling rate that contradicts the source's."""

    def __init__(self, configured: float, source: float, origin: str) -> None:
        self.configured, self.source = configured, source
        super().__init__(f"configured rate {configured:g} Hz differs from the source's {source:.6g} Hz ({origin}) "
                         f"by {abs(configured / source - 1) * 100:.1f} % (at most {RATE_TOLERANCE * 100:g} %): "
                         f"remove 'rate' from the parameters (the source's rate is used) or set it to {source:.6g}")


def to_z_up(positions: np.ndarray, up_axis: str = "z") -> np.ndarray:
    """Rotate lab coordinates so the given up axis becomes +z (a proper rotation, no mirror).

    ``"y"``: (x, y, z) -> (x, -z, y); ``"x"``: (x, y, z) -> (y, z, x); ``"z"``: unchanged.
    """
    if up_axis == "z":
        return positions
    if up_axis == "y":
        return np.stack([positions[..., 0], -positions[..., 2], positions[..., 1]], axis=-1)
    if up_axis == "x":
        return np.stack([positions[..., 1], positions[..., 2], positions[..., 0]], axis=-1)
    raise ValueError(f"up_axis must be 'x', 'y' or 'z', got {up_axis!r}")


def rate_from_stamps(stamps_ns: list[int], frame_numbers: list[int]) -> tuple[float, float]:
    """Sampling rate (Hz) from a stream's first frames, frames spanned over time spanned, and its
    relative uncertainty: stamps that jitter (taken on receipt, not at capture) move the span by up
    to twice the largest departure of one interval from the median interval."""
    frames, span = frame_numbers[-1] - frame_numbers[0], stamps_ns[-1] - stamps_ns[0]
    if frames <= 0 or span <= 0:
        raise AnalysisError(f"cannot time the stream: {len(stamps_ns)} frames span {frames} frame numbers "
                            f"and {span} ns")
    per_frame = np.diff(stamps_ns) / np.diff(frame_numbers)
    jitter = float(np.max(np.abs(per_frame - np.median(per_frame))))
    return frames * 1e9 / span, 2.0 * jitter / span


def check_rate(configured: float, source: float, origin: str, uncertainty: float = 0.0) -> float:
    """The rate to use: the source's; a configured one (> 0) must agree with it within
    :data:`RATE_TOLERANCE`, or within ``uncertainty`` (relative) when the source's is only timed from
    jittering stamps, and is then the better value (RateMismatchError otherwise)."""
    if configured > 0:
        if abs(configured / source - 1) > max(RATE_TOLERANCE, uncertainty):
            raise RateMismatchError(configured, source, origin)
        if uncertainty > RATE_TOLERANCE:
            return configured
    return source


class StreamRate:
    """The sampling rate of a stream, settled at its first frames (state of :func:`check_rate`).

    ``announce(hz)`` takes the source's announced rate; ``frame(stamp_ns, number)`` a frame. Once
    known, :attr:`rate` is set and :attr:`origin` says where it came from. Until then frames wait:
    for an announcement, or for :data:`RATE_FRAMES` frames to time by their stamps.
    """

    def __init__(self, *, configured: float = 0.0) -> None:
        self.configured = configured
        self.rate: float | None = None
        self.origin = ""
        self._stamps: list[int] = []
        self._numbers: list[int] = []

    def announce(self, hz: float) -> float | None:
        if self.rate is None and hz > 0:
            self.rate, self.origin = check_rate(self.configured, hz, "announced by the source"), \
                "announced by the source"
        return self.rate

    def frame(self, stamp_ns: int, number: int) -> float | None:
        if self.rate is None:
            self._stamps.append(stamp_ns)
            self._numbers.append(number)
            if len(self._stamps) >= RATE_FRAMES:
                hz, uncertainty = rate_from_stamps(self._stamps, self._numbers)
                timed = f"timed from the stamps of its first {len(self._stamps)} frames"
                if uncertainty > RATE_TOLERANCE:
                    timed += f" ({hz:.6g} Hz, to {uncertainty * 100:.2g} %: the stamps jitter)"
                self.rate = check_rate(self.configured, hz, timed, uncertainty)
                self.origin = timed if self.rate == hz else f"configured, which the source's stamps agree with ({timed})"
        return self.rate


class LabelMap:
    """A frame's labels onto the chain's order (a plan cached per distinct label tuple)."""

    def __init__(self, labels: tuple[str, ...]) -> None:
        self.labels = tuple(labels)
        self._index = {name: i for i, name in enumerate(self.labels)}
        self._plans: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray, tuple[str, ...]]] = {}

    def plan(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """(rows in the frame, rows in the chain, names the chain does not know)."""
        if names not in self._plans:
            pairs = [(i, self._index[n]) for i, n in enumerate(names) if n in self._index]
            self._plans[names] = (np.array([p[0] for p in pairs], int), np.array([p[1] for p in pairs], int),
                                  tuple(n for n in names if n not in self._index))
        return self._plans[names]

    def take(self, names: tuple[str, ...], valid: np.ndarray, *arrays: np.ndarray):
        """``(valid, *arrays, unknown)`` in chain order; chain labels absent from the frame are
        invalid (NaN)."""
        if names == self.labels:
            return (valid, *arrays, ())
        src, dst, unknown = self.plan(names)
        ok = np.zeros(len(self.labels), bool)
        ok[dst] = valid[src]
        out = []
        for a in arrays:
            b = np.full((len(self.labels),) + a.shape[1:], np.nan)
            b[dst] = a[src]
            out.append(b)
        return (ok, *out, unknown)


def check_live_definitions(markers: MarkerSet) -> None:
    """Refuse a definition a stream cannot serve: a hub fitted to the current stream (offline only)."""
    if markers.hub.kind == "fit":
        raise AnalysisError(f"marker set {markers.source or markers.name}: hub: fit is offline only (a stream cannot "
                            f"look ahead at its pushes); run `wheelchair-ros analyze` on a recording and copy the "
                            f"fitted hub it reports as hub: {{from: chair, position: [x, y, z]}}")


class FrameNormaliser:
    """Streaming form of the stage: one frame's labels onto the chain's order, then z-up.

    ``labels`` fix the chain's marker order (the first frame's, or configured); the marker set's
    roles are resolved on them (label alternatives, optional roles) as :func:`resolve` does
    offline; ``calibration`` (a CAST calibration, :mod:`cast`) adds its landmark columns. :meth:`step` takes a frame with any label order (labels absent from it are invalid,
    unknown ones are returned for the caller to report).
    """

    def __init__(self, labels: tuple[str, ...], markers: MarkerSet, *, calibration=None) -> None:
        from wheelchair_ros.analysis.virtual import VirtualMarkers

        check_live_definitions(markers)
        self.markers = markers
        self.map = LabelMap(tuple(labels))
        self.virtual = VirtualMarkers(markers, tuple(labels), calibration=calibration)
        self.labels = self.virtual.labels          # the source's labels, then the virtual markers
        probe = Trial(labels=self.labels, rate=1.0, positions=np.zeros((1, len(self.labels), 3)),
                      valid=np.ones((1, len(self.labels)), bool))
        self.roles: RoleMap = resolve(markers, probe)

    def step(self, names: tuple[str, ...], positions: np.ndarray, valid: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """(positions (n, 3) z-up in chain order, valid (n,), unknown names) of one frame; the
        virtual markers (:mod:`virtual`) are appended."""
        valid, positions, unknown = self.map.take(names, valid, positions)
        positions, valid = self.virtual.compute(to_z_up(positions, self.markers.up_axis), valid)
        return positions, valid, unknown
