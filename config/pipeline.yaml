# Parameters of the pipeline's nodes (ROS 2 params file). `wheelchair-ros launch pipeline` passes it
# to every node; a node alone takes it with `--ros-args --params-file config/pipeline.yaml`.
# Keys "/**/<node>" match the node in any namespace (default namespace: /wheelchair).
# QoS per stream: qos.<stream>.profile is reliable | best_effort | sensor_data | latched |
# system_default; qos.<stream>.depth 0 = the profile's default depth. Reliable KEEP_LAST still drops
# what a reader lags behind by more than the depth: 10000 = 10 s at 1 kHz (measured: a reader stalled
# 4 s got 2257 of 12000 messages with depth 1000, all with 20000).

/**/marker_source:
  ros__parameters:
    source: ""               # bag:FILE | file:TRIAL | qtm:HOST[:PORT] | mocap4r2:TOPIC (the launcher sets it)
    rate: 1.0                # playback speed factor of bag/file sources
    loop: false
    bag_topic: ""            # MarkerFrame topic of a bag source (empty: its only one)
    frame_id: ""             # empty: "lab" for file/QTM sources, the driver's frame_id for a relay
    marker_names: [""]       # the marker set; [""] or [] accepts any marker name
    capture_rate: 0.0        # mocap4r2: restamp frames from frame numbers at this rate [Hz]; 0 keeps the driver's stamp
    wait_for_subscribers: 0  # bag/file: hold the stream until this many subscribers matched markers/raw
    wait_for_graph: [""]     # bag/file: "TOPIC NODE" subscriptions to wait for (the launcher fills it in)
    match_grace: 1.0         # [s] after wait_for_graph holds, for publishers in other processes to match
    wait_timeout: 10.0       # [s] then stream anyway, naming what is missing (the launcher sets 120)
    flow_consumers: [""]     # bag/file: nodes that report on _flow/progress and are waited for (the launcher fills it in)
    flow_window: 64          # [frames] the most the source leads its slowest consumer
    flow_stall_timeout: 3.0  # [s] a consumer silent this long (killed) is not waited for until it reports again
    flow_end_timeout: 10.0   # [s] hang guard of the end: no progress reported for this long -> gaps named, exit 3
    diagnostics_period: 1.0  # [s]
    qos:
      markers_raw: {profile: reliable, depth: 10000} # live sources in the lab may prefer sensor_data
      mocap4r2: {profile: sensor_data, depth: 0}

/**/recorder:
  ros__parameters:
    output: out/recording    # bag directory (never overwritten; the launcher sets a fresh one)
    topics: [""]             # fnmatch patterns; [""] or [] = everything under the namespace + /diagnostics
    exclude: [""]
    include_hidden: false    # also record hidden topics (an action's _action/status, _action/feedback)
    split_size_mb: 0.0       # start a new file above this size (0: never)
    split_duration: 0.0      # [s] start a new file after this long (0: never)
    flush_interval: 0.5      # [s] a kill -9 loses at most about this much
    discovery_period: 0.5    # [s] how often new topics are looked for
    standby_warn_after: 10.0 # [s] the standby warns of a listed topic it has not subscribed to by then
    queue_depth: 10000       # per topic: 10 s at 1 kHz before a slow disk/CPU loses messages (live sources)

/**/player:
  ros__parameters:
    bag: ""
    rate: 1.0
    loop: false
    topics: [""]             # exact topic names; [""] or [] = all
    start_offset: 0.0        # [s] into the bag
    clock: false             # publish /clock (rosgraph_msgs/Clock) from the recorded time
    clock_period: 0.01       # [s]
    wait_for_subscribers: 0
    wait_timeout: 10.0
    qos_override: ""         # a profile name replaces the recorded QoS of every topic

/**/filter_projection:
  ros__parameters:
    # rate: the sampling rate is the source's (announced on markers/capture_rate, or timed from the
    # first stamps). Set `rate: HZ` only as a check: a rate 0.1 % off the source's stops the node.
    cutoff: 10.0             # [Hz] causal 2nd-order Butterworth (the stream cannot choose it from the future)
    gap_mode: hold           # short gaps on the stream: flag | hold | bridge (rigid segment fit)
    max_gap: 12              # [frames] longest gap held/bridged; longer ones stay invalid
    marker_set: ""           # file in config/ or a path; "" = markers_thesis.yaml
    labels: [""]             # marker labels in order; [""] = those of the first frame
    qos:
      markers_raw: {profile: reliable, depth: 10000}
      markers_filtered: {profile: reliable, depth: 10000}
      sagittal: {profile: reliable, depth: 10000}

/**/kinematics:
  ros__parameters:
    # rate: the source's, as for filter_projection (central differences use 1/rate)
    marker_set: ""
    push_distance: 0.186     # [m] wrist-hub distance on the pushrim (pushrim radius, docs/modelling-choices.md#pushrim-radius)
    tolerance: 0.006         # [m] band above push_distance that counts as on the pushrim
    min_push_frames: 3       # frames a push spans at least, moving in the rolling sense (>= 2; events come min_push_frames-1 frames late)
    rate_estimate: central   # central (thesis Eq. 4.2/5.7, = offline; rates one frame late) or backward (no wait, first order)
    wheel_speed: eq31        # clinical parameter 1 on `cycles`: eq31 (cycle mean + Eq. 3.1 deceleration) or at_release
    athlete: athlete_piston.yaml  # athlete/chair file: energies, and eq31's free_wheel_deceleration_deg_s2 (here the
                             # thesis's roller, 72.19); "" = Tables 4.2-4.3 without a deceleration (eq31 unavailable)
    test_delay_per_frame: 0.0  # [s] tests only: sleep per frame (a slow consumer for the flow-control tests)
    stick_figure_rate: 30.0  # [Hz] MarkerArray rate (0: off)
    wrist_path_frames: 120   # frames of wrist path drawn
    qos:
      sagittal: {profile: reliable, depth: 10000}
      angles: {profile: reliable, depth: 10000}
      energies: {profile: reliable, depth: 10000}
      events: {profile: reliable, depth: 10000}
      cycles: {profile: reliable, depth: 10000}
      stick_figure: {profile: reliable, depth: 100}   # above the flow window's 64 frames / 4

/**/stroke_solver:
  ros__parameters:
    default_config: athlete_piston.yaml   # athlete/chair when a request names none
    trajectory_samples: 100  # samples of the returned trajectory (StrokeResult.trajectory: ~0.2 ms each)
    max_grid_points: 2000    # a larger search is refused (limit named); also `wheelchair-ros search`'s default --max-points
    search_dir: ""           # each search's table goes into a new folder here ("" = <system temp>/wheelchair_ros_searches)
    max_search_seconds: 600.0  # a search estimated or found to take longer is refused / stopped
    warm_up: true            # solve once at start (numba compile) on the worker thread
    solve_each_cycle: false  # solve every completed cycle in the background, publish cycle_solutions (the launcher's
                             # and demo's --solve-each-cycle set it)
    replay: false            # with solve_each_cycle: cycles of a bag/file replay: every one solved, none skipped, and the
                             # source waits for the solutions (the launcher sets it); false: live, a queue of one
    qos:
      cycles: {profile: reliable, depth: 10000}
      cycle_solutions: {profile: reliable, depth: 100}
