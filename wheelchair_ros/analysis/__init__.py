"""Motion-capture processing (thesis chapters 3-5): pure numpy/scipy, never imports rclpy.

Data model
----------
:class:`~wheelchair_ros.analysis.trial.Trial`: ``labels``, ``rate`` (Hz), ``first_frame``,
``units`` (always ``"m"`` after reading), ``positions`` (n_frames, n_markers, 3) float64 metres in
a right-handed z-up lab frame, ``valid`` (n_frames, n_markers) bool (invalid samples hold NaN).
Read with :func:`io.read_trial` (C3D via ezc3d with header validation / optional child-process
isolation, TRC, CSV); roles come from a marker set (:func:`markerset.load_marker_set`,
``config/markers_*.yaml``) and :func:`markerset.resolve`.

Offline (whole trial)
---------------------
``pipeline.analyze(trial, markers, AnalysisOptions(...)) -> AnalysisResult``: gap fill
(:func:`gaps.fill_gaps`, report of every fill), cutoff (:func:`filters.residual_cutoff` /
:func:`filters.spectrum_cutoff` with evidence), zero-lag filter (:func:`filters.filter_zero_lag`),
sagittal plane and planar coordinates (:mod:`sagittal`), 2D angles (:mod:`angles`), 3D frames and
Grood-Suntay angles (:mod:`angles3d`), energies (:mod:`energies`), pushes, cycles and the ten
clinical parameters (:mod:`cycles`, :mod:`clinical`). Synthetic trials with truth: :func:`synth.generate`.

Streaming (frame by frame; explicit state objects)
--------------------------------------------------
Every geometric function (``sagittal_plane``, ``planar``, ``project``, ``horizon_angle``,
``elbow_angle``, ``shoulder_angle``, ``pushrim_contact_angle``, ``wheel_contact_angle``,
``wheel_rotation_angle``, ``trunk_frame``/``upper_arm_frame``/``forearm_frame``,
``grood_suntay``) broadcasts over leading axes, so a single frame's (3,) points go through the
same code as a trial's (n, 3). For speed the stream uses :func:`frame.frame_geometry`, the same
plane/projection/planar-angle formulas in plain Python floats for one frame (tested equal to the
vectorised functions to 1e-12; ~5x cheaper than numpy on 18 markers). Stateful steps:

* ``gaps.StreamingGapFiller(n_markers, max_gap=12, mode="hold"|"flag"|"bridge", segments=[[idx..]])``
  ``.step(frame (n,3), valid (n,)) -> (positions, valid, status)``; status per marker is
  ``MEASURED``/``HELD``/``BRIDGED``/``MISSING``. A gap is bridged for at most ``max_gap`` frames.
* ``filters.StreamingButterworth(n_markers, fs, cutoff)``
  ``.step(frame (n,3), valid (n,) | None) -> filtered (n,3)``: the causal order-2 Butterworth with
  per-marker state (steady-state start at a marker's first valid sample; NaN and restart after an
  invalid one). Equals :func:`filters.filter_causal` on the whole trial to ~1e-12 (tested to 1e-9).
* ``derivatives.StreamingCentralDifference(dt).step(x) -> dx/dt`` of the *previous* frame
  (central differences need t+1: one frame of latency), None for the first two frames.
* ``cycles.OnlineCycleDetector(push_distance, tolerance=0.006, hysteresis=0.002)``
  ``.step(t, wrist, hub) -> [("contact", t, frame) | ("release", t, frame) | ("cycle", t, frame)]``;
  wrist and hub planar (2,) (recommended) or lab (3,). Same state machine as
  :func:`cycles.detect_pushes`, so offline and online events are the same frames on the same data.
* ``cycles.cycle_parameters(contact, release, next_contact, rate, shoulder, wrist, hub, theta_up,
  elbow_angle, wheel_omega) -> CycleParameters`` (``.as_dict()`` gives ``_deg`` fields): call it
  on a buffer holding one cycle when the next contact arrives. ``cycles.inverse_trajectory``
  gives the cycle as the inverse solution (9.3) reads it.
* ``clinical.clinical_parameters(cp, wheel_speed="eq31"|"at_release") -> ClinicalParameters``: the
  ten clinical parameters (9.1) in SI under the names of ``wheelchair_msgs/StrokeParameters``, the
  one converter used offline and live; ``.to_stroke_parameters(**solver_options)`` gives the stroke
  solver's degree form, ``.as_dict()`` adds ``_deg``/``_deg_s`` copies.
* ``pipeline.StreamingAnalyzer(labels, rate, markers, cutoff, push_distance, gap_mode="hold",
  wheel_axis=None)`` ``.step(frame, valid) -> StreamFrame`` chains all of the above (filtered
  markers, planar points, angles; rates and Table 5.1 energies of the previous frame; events; a
  finished ``CycleParameters`` when a cycle closes). ``wheel_axis`` (lab axle direction, e.g.
  ``angles.wheel_axis(hub, rim)`` from an offline run) removes the camber ripple of the wheel speed.

Frames are 0-based indices everywhere in the API; files written by the CLI use capture frame
numbers (index + ``first_frame``).

Sample data: ``synth.generate(synth.SynthConfig(duration=10.0)) -> (Trial, SynthTruth)`` gives a
10 s, 120 Hz, 18-marker trial with its truth; ``synth.save(trial, truth, out_dir)`` writes C3D, TRC,
CSV and the truth (NPZ + YAML); a trial over ``io.C3D_MAX_FRAMES`` (65535) frames gets no C3D, and
``io.write_c3d`` refuses it rather than cut it.

Athlete parameters: ``energies.BodyParameters()`` holds Tables 4.2-4.3;
``energies.BodyParameters.from_config("athlete_piston")`` reads them from a model configuration.

Offline vs streaming
--------------------
The offline chain filters forward and backward (zero phase, effective order 4, cutoff corrected
so the -3 dB point is the requested cutoff); the stream can only filter forward (order 2, -3 dB at
the cutoff) and therefore lags by about sqrt(2)/(2 pi f_c) (~22 ms = 2.7 frames at 10 Hz;
:func:`filters.causal_group_delay`). Streaming output equals the *causal* offline filter exactly,
not the zero-lag one: compare a stream against ``filter_causal`` (or allow for the lag). The
stream also cannot estimate the push distance or the cutoff from the future: pass them in
(e.g. from a previous offline analysis or the pushrim radius).
"""

from pathlib import Path


def config_path(name: str) -> Path:
    """Path of a file in the repository's ``config/`` directory (e.g. ``"markers_thesis.yaml"``)."""
    return Path(__file__).resolve().parents[2] / "config" / name
