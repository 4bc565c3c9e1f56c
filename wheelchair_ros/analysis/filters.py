"""Low-pass filtering of marker trajectories and the choice of its cutoff (thesis 3.2.1).

Filter. A Butterworth low-pass whose *designed* order is 2 (the thesis's "second-order"
filter). Two forms share one design function:

* **zero-lag offline** (:func:`filter_zero_lag`): the order-2 filter run forward and backward
  (``scipy.signal.sosfiltfilt``). The passes multiply, so the *effective* magnitude response is
  order 4 (the square of the order-2 one) with zero phase. Two passes would put the -3 dB point
  below the requested cutoff, so the cutoff is corrected (Winter's multi-pass correction) on the
  pre-warped analogue frequency: with Omega_c = tan(pi f_c / f_s) and
  C = (2^(1/passes) - 1)^(1/(2 order)), the single pass is designed at
  Omega_d = Omega_c / C, i.e. f_d = (f_s/pi) atan(tan(pi f_c/f_s) / C), which makes the
  two-pass response exactly -3 dB at f_c (checked in the tests).
* **causal** (:func:`filter_causal`, :class:`StreamingButterworth`): one forward pass of the same
  order-2 design at f_c itself (no correction; -3 dB at f_c, effective order 2), started in
  steady state at the first sample. It lags: its group delay at low frequency is
  sqrt(2) / (2 pi f_c) (about 22 ms = 2.7 frames at 10 Hz), and it attenuates less above f_c.
  So the streaming result equals :func:`filter_causal` (to round-off) but *not* the zero-lag
  offline result: expect a time shift of about that delay on fast movements.

Cutoff. Two automatic criteria, both returning their evidence:

* :func:`spectrum_cutoff`: the thesis's visual reading of the FFT spectrum per axis, made
  reproducible as the lowest frequency below which ``CUMULATIVE_POWER_FRACTION`` of the
  (detrended) signal power lies.
* :func:`residual_cutoff`: Winter's residual analysis per marker and axis: the RMS residual
  between raw and filtered data as a function of cutoff, a straight line fitted to its
  noise-dominated high-frequency tail, and the cutoff at which the residual falls to that
  line's intercept (the noise level).

Both use what is there (:func:`analysis_runs`): each marker's valid runs (contiguous valid
samples, after gap filling) of at least :func:`min_run_frames` frames, each weighted by its
length: the residual's mean square is summed over the runs' frames, the spectrum is the
length-weighted mean of the runs' spectra. A gap-free marker is one run, the whole trial, so
its cutoff is what it always was. "Too little" is a marker without such a run: it gets a NaN
cutoff (the caller says what it uses instead), and so does a marker without any valid sample.
The run length ``M`` = max(ceil(f_s / CUTOFF_RESOLUTION), padding + 1) frames: 1 s, so a run's
spectrum resolves 1 Hz (the step of the residual's trial cutoffs) and the zero-lag filter's
odd-extension padding (9 frames at order 2) stays a small part of the run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import signal

from wheelchair_ros.analysis.errors import FilterDesignError, ShapeError

DEFAULT_ORDER = 2
CUMULATIVE_POWER_FRACTION = 0.99
CUTOFF_RESOLUTION = 1.0   # Hz: the residual's trial-cutoff step, and what a run must resolve (fs / length)


@dataclass(frozen=True)
class FilterDesign:
    """A Butterworth low-pass design: ``sos`` is the single-pass filter actually applied."""

    sos: np.ndarray
    fs: float
    cutoff: float          # requested -3 dB frequency of the whole (all passes) filter, Hz
    design_cutoff: float   # cutoff of each pass after the multi-pass correction, Hz
    order: int             # designed order of one pass
    passes: int            # 1 = causal, 2 = forward-backward zero-lag

    @property
    def effective_order(self) -> int:
        """Order of the overall magnitude response (designed order times passes)."""
        return self.order * self.passes


def design_lowpass(fs: float, cutoff: float, order: int = DEFAULT_ORDER, passes: int = 1) -> FilterDesign:
    """Butterworth low-pass of designed ``order``; for ``passes > 1`` the cutoff is corrected.

    The correction divides the pre-warped analogue cutoff tan(pi f_c/f_s) by
    C = (2^(1/passes) - 1)^(1/(2 order)) so that ``passes`` applications are -3 dB at ``cutoff``.
    """
    if not (fs > 0 and np.isfinite(fs)):
        raise FilterDesignError("sampling rate must be positive", fs=fs)
    if not (0 < cutoff < fs / 2):
        raise FilterDesignError("cutoff must lie between 0 and the Nyquist frequency", cutoff=cutoff,
                                nyquist=fs / 2)
    if passes < 1 or order < 1:
        raise FilterDesignError("order and passes must be at least 1", order=order, passes=passes)
    correction = (2.0 ** (1.0 / passes) - 1.0) ** (1.0 / (2.0 * order))
    warped = np.tan(np.pi * cutoff / fs) / correction
    design_cutoff = fs / np.pi * np.arctan(warped)
    if not design_cutoff < fs / 2 * 0.999:
        raise FilterDesignError("corrected cutoff reaches Nyquist", cutoff=cutoff, corrected=design_cutoff)
    sos = signal.butter(order, design_cutoff, btype="low", fs=fs, output="sos")
    return FilterDesign(sos=sos, fs=float(fs), cutoff=float(cutoff), design_cutoff=float(design_cutoff),
                        order=order, passes=passes)


def causal_group_delay(design: FilterDesign, frequency: float = 0.0) -> float:
    """Group delay (s) of one causal pass at ``frequency`` (Hz); the lag of the streaming form."""
    b, a = signal.sos2tf(design.sos)
    w = 2 * np.pi * max(frequency, 1e-6 * design.fs) / design.fs
    _, gd = signal.group_delay((b, a), w=[w])
    return float(gd[0] / design.fs)


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open [start, stop) index ranges where a 1-D boolean mask is True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2], edges[1::2]))


def _padding(design: FilterDesign) -> int:
    """Samples ``sosfiltfilt`` pads each end with: a run must be longer to be filtered."""
    return 3 * (2 * len(design.sos) + 1)


def min_run_frames(fs: float, order: int = DEFAULT_ORDER) -> int:
    """Shortest valid run the cutoff analyses use (see the module docstring): 1/CUTOFF_RESOLUTION
    seconds, and more than the zero-lag filter's padding."""
    padding = 3 * (2 * ((order + 1) // 2) + 1)
    return max(int(np.ceil(fs / CUTOFF_RESOLUTION - 1e-9)), padding + 1)


def analysis_runs(valid: np.ndarray, min_run: int) -> tuple[tuple[tuple[int, int], ...], ...]:
    """Per marker of an (n_frames, n_markers) mask, its valid runs of at least ``min_run`` frames."""
    return tuple(tuple((int(a), int(b)) for a, b in true_runs(valid[:, k]) if b - a >= min_run)
                 for k in range(valid.shape[1]))


def _run_columns(runs: tuple[tuple[tuple[int, int], ...], ...]) -> dict[tuple[int, int], list[int]]:
    """(start, stop) -> the flat (marker * 3 + axis) columns with that run, for :func:`_zero_lag`."""
    out: dict[tuple[int, int], list[int]] = {}
    for k, marker_runs in enumerate(runs):
        for run in marker_runs:
            out.setdefault(run, []).extend((3 * k, 3 * k + 1, 3 * k + 2))
    return out


def _require_frames(n: int, design: FilterDesign) -> None:
    if n <= _padding(design):
        raise FilterDesignError("trial too short for zero-lag filtering", frames=n, needed=_padding(design) + 1)


@njit(cache=True)
def _zero_lag_block(sos: np.ndarray, zi: np.ndarray, x: np.ndarray, cols: np.ndarray, start: int, stop: int,
                    pad: int, out: np.ndarray) -> None:
    """The zero-lag filter (thesis 3.2.1): ``scipy.signal.sosfiltfilt`` of x[start:stop, cols] into
    out[start:stop, cols], with the same arithmetic: odd extension by ``pad`` samples, then a
    forward and a backward pass, each started at ``zi`` times its first sample. The channels are
    stepped together, sample by sample."""
    n, nc, n_sec = stop - start, cols.shape[0], sos.shape[0]
    ext = np.empty((n + 2 * pad, nc))
    z = np.empty((n_sec, 2, nc))
    for c in range(nc):
        k = cols[c]
        x0, x1 = x[start, k], x[stop - 1, k]
        for j in range(pad):
            ext[j, c] = 2.0 * x0 - x[start + pad - j, k]
            ext[pad + n + j, c] = 2.0 * x1 - x[stop - 2 - j, k]
    for j in range(n):
        for c in range(nc):
            ext[pad + j, c] = x[start + j, cols[c]]
    m = ext.shape[0]
    for direction in range(2):
        j0 = 0 if direction == 0 else m - 1
        for s in range(n_sec):
            for c in range(nc):
                z[s, 0, c] = zi[s, 0] * ext[j0, c]
                z[s, 1, c] = zi[s, 1] * ext[j0, c]
        for i in range(m):
            j = i if direction == 0 else m - 1 - i
            for s in range(n_sec):
                b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
                for c in range(nc):
                    cur = ext[j, c]
                    new = b0 * cur + z[s, 0, c]
                    z[s, 0, c] = b1 * cur - a1 * new + z[s, 1, c]
                    z[s, 1, c] = b2 * cur - a2 * new
                    ext[j, c] = new
    for j in range(n):
        for c in range(nc):
            out[start + j, cols[c]] = ext[pad + j, c]


def _zero_lag(x: np.ndarray, runs: dict[tuple[int, int], list[int]], design: FilterDesign, out: np.ndarray) -> None:
    """Forward-backward filter, for every (start, stop) of ``runs``, those rows of its channels of
    (n, k) ``x`` into ``out``."""
    zi = signal.sosfilt_zi(design.sos)
    for (a, b), cols in runs.items():
        _zero_lag_block(design.sos, zi, x, np.array(cols, dtype=np.int64), a, b, _padding(design), out)


def _apply(x: np.ndarray, valid: np.ndarray, cols: np.ndarray, design: FilterDesign, out: np.ndarray) -> None:
    """Filter channels ``cols`` of (n, k) ``x`` along axis 0 into ``out`` (NaN elsewhere is left);
    channels with gaps are filtered per valid run."""
    whole = valid[:, cols].all(axis=0)
    pad = _padding(design)
    if design.passes == 2:
        runs = {(0, len(x)): cols[whole].tolist()} if whole.any() else {}
        for k in cols[~whole]:
            for a, b in true_runs(valid[:, k]):
                if b - a > pad:
                    runs.setdefault((int(a), int(b)), []).append(int(k))
        _zero_lag(x, runs, design, out)
        return
    zi = signal.sosfilt_zi(design.sos)[:, :, None]
    run = lambda seg: signal.sosfilt(design.sos, seg, axis=0, zi=zi * seg[0][None, None, :])[0]
    if whole.any():
        out[:, cols[whole]] = run(x[:, cols[whole]])
    for k in cols[~whole]:
        for a, b in true_runs(valid[:, k]):
            out[a:b, k] = run(x[a:b, k][:, None])[:, 0]


def _check(positions: np.ndarray, valid: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise ShapeError("positions", positions.shape, "(n_frames, n_markers, 3)")
    if valid is None:
        valid = np.isfinite(positions).all(axis=2)
    return positions, np.asarray(valid, dtype=bool)


def filter_markers(positions: np.ndarray, valid: np.ndarray | None, fs: float,
                   cutoff: float | np.ndarray, passes: int = 2, order: int = DEFAULT_ORDER) -> np.ndarray:
    """Low-pass (n_frames, n_markers, 3) positions; ``cutoff`` is a scalar or (n_markers, 3).

    Invalid samples stay NaN; a marker with gaps is filtered run by run (runs too short for the
    forward-backward padding are left NaN rather than filtered badly). A marker with no valid
    sample may have a NaN cutoff (none was chosen for it): it is skipped; a NaN cutoff for a
    marker with data is an error.
    """
    positions, valid = _check(positions, valid)
    n, m, _ = positions.shape
    cut = np.broadcast_to(np.asarray(cutoff, dtype=float), (m, 3))
    unset = np.isnan(cut).any(axis=1)
    if (unset & valid.any(axis=0)).any():
        raise FilterDesignError("a NaN cutoff for a marker with valid samples",
                                marker_index=int(np.argmax(unset & valid.any(axis=0))))
    x = positions.reshape(n, m * 3)
    vmask = np.repeat(valid, 3, axis=1)
    out = np.full_like(x, np.nan)
    flat_cut = cut.reshape(-1)
    for c in np.unique(flat_cut[np.isfinite(flat_cut)]):
        cols = np.flatnonzero(flat_cut == c)
        design = design_lowpass(fs, float(c), order, passes)
        if passes > 1:
            _require_frames(n, design)
        _apply(x, vmask, cols, design, out)
    return out.reshape(n, m, 3)


def filter_zero_lag(positions: np.ndarray, fs: float, cutoff: float | np.ndarray,
                    valid: np.ndarray | None = None) -> np.ndarray:
    """Zero-lag offline filter (order 2 designed, forward-backward, cutoff corrected)."""
    return filter_markers(positions, valid, fs, cutoff, passes=2)


def filter_causal(positions: np.ndarray, fs: float, cutoff: float | np.ndarray,
                  valid: np.ndarray | None = None) -> np.ndarray:
    """Causal offline filter: exactly what :class:`StreamingButterworth` produces frame by frame."""
    return filter_markers(positions, valid, fs, cutoff, passes=1)


class StreamingButterworth:
    """Causal order-2 Butterworth with explicit per-marker state, one frame per :meth:`step`.

    ``step(frame, valid)`` takes (n_markers, 3) positions and returns the filtered (n_markers, 3).
    Each marker's state starts in steady state at its first valid sample (as
    :func:`filter_causal` does); an invalid sample returns NaN for that marker, leaves its state
    untouched, and the next valid sample restarts it in steady state.
    """

    def __init__(self, n_markers: int, fs: float, cutoff: float | np.ndarray) -> None:
        cut = np.broadcast_to(np.asarray(cutoff, dtype=float), (n_markers, 3))
        if not np.all(cut == cut.flat[0]):
            raise FilterDesignError("StreamingButterworth takes one cutoff for all channels; "
                                    "use one instance per cutoff")
        self.design = design_lowpass(fs, float(cut.flat[0]), DEFAULT_ORDER, passes=1)
        sos = self.design.sos
        self._b = sos[:, :3].tolist()       # Python floats: cheaper per frame than numpy scalars
        self._a = sos[:, 4:].tolist()
        self._zi = signal.sosfilt_zi(sos)
        self.n_markers = n_markers
        self.state = np.zeros((len(sos), 2, n_markers, 3))
        self.started = np.zeros(n_markers, dtype=bool)

    def reset(self) -> None:
        self.state[:] = 0.0
        self.started[:] = False

    def step(self, frame: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        x = np.asarray(frame, dtype=np.float64)
        if valid is None:
            valid = np.isfinite(x).all(axis=1)
        if valid.all() and self.started.all():   # common case: plain DF2T update of every channel
            z = self.state
            y = x
            for s in range(len(self._b)):
                b0, b1, b2 = self._b[s]
                a1, a2 = self._a[s]
                xs = y
                y = b0 * xs + z[s, 0]
                z[s, 0] = b1 * xs - a1 * y + z[s, 1]
                z[s, 1] = b2 * xs - a2 * y
            return y
        new = valid & ~self.started
        if new.any():
            self.state[:, :, new, :] = self._zi[:, :, None, None] * x[None, None, new, :]
            self.started |= new
        y = np.where(valid[:, None], x, 0.0)
        z = self.state
        for s in range(len(self._b)):
            b0, b1, b2 = self._b[s]
            a1, a2 = self._a[s]
            xs = y
            y = b0 * xs + z[s, 0]
            z0 = b1 * xs - a1 * y + z[s, 1]
            z1 = b2 * xs - a2 * y
            z[s, 0] = np.where(valid[:, None], z0, z[s, 0])
            z[s, 1] = np.where(valid[:, None], z1, z[s, 1])
        invalid = ~valid
        self.started &= valid
        if invalid.any():
            y = y.copy()
            y[invalid] = np.nan
        return y


# --------------------------------------------------------------------------- cutoff selection

@dataclass(frozen=True)
class SpectrumCutoff:
    """Spectrum-based cutoff per marker and axis with its evidence."""

    frequencies: np.ndarray     # (n_freq,) the whole trial's periodogram frequencies
    power: np.ndarray           # (n_freq, n_markers, 3) length-weighted mean periodogram of the runs
    cumulative: np.ndarray      # (n_freq, n_markers, 3) cumulative power fraction
    cutoff: np.ndarray          # (n_markers, 3) Hz; NaN for a marker without a run of min_run frames
    fraction: float
    runs: tuple[tuple[tuple[int, int], ...], ...] = ()   # per marker: the [start, stop) runs used
    min_run: int = 0


def spectrum_cutoff(positions: np.ndarray, fs: float, fraction: float = CUMULATIVE_POWER_FRACTION,
                    valid: np.ndarray | None = None) -> SpectrumCutoff:
    """FFT spectrum per axis (thesis 3.2.1) and the frequency holding ``fraction`` of the power.

    Per marker, over its valid runs of at least :func:`min_run_frames` frames (module docstring):
    each run's periodogram (linear detrend, Hann window; a density, so runs of different lengths
    compare) is interpolated onto the whole trial's frequencies and averaged with the runs'
    lengths as weights. A marker without such a run gets a NaN cutoff.
    """
    positions, valid = _check(positions, valid)
    n, m, _ = positions.shape
    min_run = min_run_frames(fs)
    runs = analysis_runs(valid, min_run)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    p = np.zeros((len(f), m, 3))
    whole = [k for k in range(m) if runs[k] == ((0, n),)]
    if whole:                        # gap-free markers: one periodogram of the whole trial, as always
        p[:, whole] = signal.periodogram(positions[:, whole], fs=fs, detrend="linear", axis=0, window="hann")[1]
    for k in range(m):
        if k in whole or not runs[k]:
            continue
        total = sum(b - a for a, b in runs[k])
        for a, b in runs[k]:
            fr, pr = signal.periodogram(positions[a:b, k], fs=fs, detrend="linear", axis=0, window="hann")
            p[:, k] += (b - a) / total * np.stack([np.interp(f, fr, pr[:, j]) for j in range(3)], axis=1)
    total = p.sum(axis=0)
    cum = np.cumsum(p, axis=0) / np.where(total > 0, total, 1.0)
    idx = np.argmax(cum >= fraction, axis=0)
    cut = f[idx].astype(float)
    cut[[not r for r in runs]] = np.nan
    return SpectrumCutoff(frequencies=f, power=p, cumulative=cum, cutoff=cut, fraction=fraction, runs=runs,
                          min_run=min_run)


@dataclass(frozen=True)
class ResidualCutoff:
    """Winter's residual analysis per marker and axis with its evidence."""

    cutoffs: np.ndarray      # (n_fc,) trial cutoffs, Hz
    residual: np.ndarray     # (n_fc, n_markers, 3) RMS residual raw - filtered over the runs used, m
    intercept: np.ndarray    # (n_markers, 3) noise-line intercept at 0 Hz, m
    slope: np.ndarray        # (n_markers, 3) noise-line slope, m/Hz
    cutoff: np.ndarray       # (n_markers, 3) chosen cutoff, Hz; NaN for a marker without a run of min_run frames
    tail: tuple[float, float]
    runs: tuple[tuple[tuple[int, int], ...], ...] = ()   # per marker: the [start, stop) runs used
    min_run: int = 0


def residual_cutoff(positions: np.ndarray, fs: float, cutoffs: np.ndarray | None = None,
                    tail: tuple[float, float] | None = None, valid: np.ndarray | None = None) -> ResidualCutoff:
    """Winter's residual method with the zero-lag filter of :func:`filter_zero_lag`.

    ``cutoffs`` defaults to 1 Hz steps up to 0.4 f_s; ``tail`` (the frequency band assumed
    noise-only, where the line is fitted) defaults to (0.25 f_s, 0.4 f_s). The chosen cutoff is
    the first trial cutoff at which the residual has fallen to the intercept, refined by linear
    interpolation between trial cutoffs. Per marker the residual is taken over its valid runs of at
    least :func:`min_run_frames` frames, each filtered on its own: RMS over all their frames, so
    each run weighs by its length. A marker without such a run gets NaN.
    """
    positions, valid = _check(positions, valid)
    n, m, _ = positions.shape
    fc = np.arange(1.0, 0.4 * fs + 1e-9, 1.0) if cutoffs is None else np.asarray(cutoffs, float)
    lo, hi = tail if tail is not None else (0.25 * fs, 0.4 * fs)
    min_run = min_run_frames(fs)
    runs = analysis_runs(valid, min_run)
    blocks = _run_columns(runs)
    used = np.repeat([bool(r) for r in runs], 3)
    frames = np.repeat([sum(b - a for a, b in r) for r in runs], 3)
    whole = np.repeat([r == ((0, n),) for r in runs], 3)
    parts = {run: [c for c in cols if not whole[c]] for run, cols in blocks.items()}
    x = positions.reshape(n, m * 3)
    res = np.zeros((len(fc), m * 3))         # a column without runs stays 0 in the line fit, then NaN
    y = np.zeros_like(x)
    for i, c in enumerate(fc):
        design = design_lowpass(fs, float(c), DEFAULT_ORDER, 2)
        _require_frames(n, design)
        _zero_lag(x, blocks, design, y)
        with np.errstate(invalid="ignore"):  # invalid samples are NaN; their columns are summed per run below
            res[i, whole] = np.sqrt(np.mean((x - y) ** 2, axis=0))[whole]   # gap-free: the whole trial, as always
        for (a, b), cols in parts.items():
            res[i, cols] += np.sum((x[a:b, cols] - y[a:b, cols]) ** 2, axis=0)
        partial = used & ~whole
        res[i, partial] = np.sqrt(res[i, partial] / frames[partial])
    sel = (fc >= lo) & (fc <= hi)
    if sel.sum() < 2:
        raise FilterDesignError("residual tail band holds fewer than two trial cutoffs", low=lo, high=hi)
    slope, intercept = np.polyfit(fc[sel], res[sel], 1)
    below = res <= intercept[None, :]
    first = np.argmax(below, axis=0)
    chosen = fc[first].astype(float)
    j = first > 0
    r0, r1 = res[first[j] - 1, np.flatnonzero(j)], res[first[j], np.flatnonzero(j)]
    t = (r0 - intercept[j]) / np.where(r0 - r1 != 0, r0 - r1, 1.0)
    chosen[j] = fc[first[j] - 1] + t * (fc[first[j]] - fc[first[j] - 1])
    chosen[~below.any(axis=0)] = np.nan
    chosen[~used] = np.nan
    res[:, ~used] = np.nan
    shape = (m, 3)
    return ResidualCutoff(cutoffs=fc, residual=res.reshape(len(fc), m, 3), intercept=intercept.reshape(shape),
                          slope=slope.reshape(shape), cutoff=chosen.reshape(shape), tail=(lo, hi), runs=runs,
                          min_run=min_run)
