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

The live chain: one set of stages, streaming and offline (:mod:`streaming`)
-------------------------------------------------------------------------
The live chain's stages, each with a streaming form (per frame, explicit state) and an offline
form (whole arrays, vectorised), are the ones the ROS nodes run; the nodes only translate
messages. In order:

* input normalisation (:mod:`normalise`): ``FrameNormaliser(labels, markers).step(names, pos,
  valid)`` maps a frame's labels onto the chain's order (label alternatives of the marker set) and
  applies its ``up_axis`` (:func:`normalise.to_z_up`, the function the readers use offline);
  ``StreamRate`` settles the sampling rate from the source (announced, or timed from the first
  stamps); a configured rate is only checked (:func:`normalise.check_rate`, 0.1 %);
* gaps (:mod:`gaps`): ``StreamingGapFiller`` (flag | hold | bridge, at most ``max_gap`` frames);
  twin :func:`gaps.fill_gaps_causal`;
* filter (:mod:`filters`): ``StreamingButterworth`` (causal order 2, per-marker restarts); twin
  :func:`filters.filter_causal`;
* plane and projection (:mod:`projection`): ``ProjectionStream`` runs the three stages above per
  frame, the plane of :func:`sagittal.sagittal_plane` and Eq. 5.1; twin :func:`projection.project`;
* angles and rates, energies, events and cycles (:mod:`kinematics`): ``KinematicsStream`` on each
  frame's in-plane coordinates: :func:`angles.planar_angles` (seven angles,
  :data:`angles.ANGLE_KEYS`), central (or backward) differences, Table 5.1 and wheel energies,
  ``cycles.OnlineCycleDetector`` and ``cycles.CycleCollector``; twin
  :func:`kinematics.planar_kinematics`, :func:`cycles.detect_pushes` (``PushDetection.events()``);
* clinical parameters (:mod:`clinical`): ``clinical_parameters(cp, wheel_speed=...)`` -- the one
  converter from a cycle, used by ``analyze``, the ``cycles`` topic and ``solve_last_cycle``.

``streaming.StreamingAnalyzer(labels, markers, rate=..., options=StreamOptions(...))`` composes
the streaming forms; ``streaming.analyze_causal(trial, markers, options)`` the offline twins
(``wheelchair-ros analyze --causal``). ``StreamOptions.from_params_file`` reads the nodes' own
parameters file, so the two run with the same settings. Frames whose markers are all measured
take compiled kernels (:mod:`fastframe`), equal to the numpy forms to 1e-12.

Also stateful, and used by the stages: ``derivatives.StreamingCentralDifference(dt).step(x)``
(the derivative of the *previous* frame; None for the first two) and
``StreamingBackwardDifference`` (no wait, first order); ``cycles.cycle_parameters(...)`` on a
buffer holding one cycle; ``cycles.inverse_trajectory`` (the cycle as the inverse solution, 9.3,
reads it).

Frames are 0-based indices everywhere in the API; files written by the CLI use capture frame
numbers (index + ``first_frame``).

Sample data: ``synth.generate(synth.SynthConfig(duration=10.0)) -> (Trial, SynthTruth)`` gives a
10 s, 120 Hz, 18-marker trial with its truth; ``synth.save(trial, truth, out_dir)`` writes C3D, TRC,
CSV and the truth (NPZ + YAML); a trial over ``io.C3D_MAX_FRAMES`` (65535) frames gets no C3D, and
``io.write_c3d`` refuses it rather than cut it.

Athlete parameters: ``energies.BodyParameters()`` holds Tables 4.2-4.3;
``energies.BodyParameters.from_config("athlete_piston")`` reads them from a model configuration.

Offline (zero-lag) vs live
--------------------------
:mod:`streaming` names each difference by design (gaps, filter, offline-only estimates, unwrapping,
the wheel's axle). The offline chain filters forward and backward (zero phase, effective order 4, cutoff corrected
so the -3 dB point is the requested cutoff); the stream can only filter forward (order 2, -3 dB at
the cutoff) and therefore lags by about sqrt(2)/(2 pi f_c) (~22 ms = 2.7 frames at 10 Hz;
:func:`filters.causal_group_delay`). Streaming output equals the *causal* offline filter exactly,
not the zero-lag one: compare a stream against ``filter_causal`` (or allow for the lag). The
stream also cannot estimate the push distance or the cutoff from the future: pass them in
(e.g. from a previous offline analysis or the pushrim radius).
"""

