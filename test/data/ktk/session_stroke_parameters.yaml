# Derived from the ktk session by this project (Apache-2.0, as the recordings): the stroke parameters
# that test_cast_cli's chain measures (calibrate, then analyze with markers_ktk_cast.yaml), without
# 'system' (give session_athlete.yaml). Used by test_solver_stroke: its Push does not converge.
source: test/data/ktk/kinematics_racing_propulsion.c3d
cycles: 17
note: median over the trial's cycles; wheel speed definition 'eq31' (wheelchair_ros.analysis.clinical);
  pushrim radius = the planar wrist-hub push distance
wheel_speed_definition: eq31
pushrim_radius_m: 0.11943748082336576
parameters:
  hub_distance_m: 0.41517796341768315
  hub_angle_deg: -32.05378870186392
  cycle_time_s: 0.5429144203284875
  recovery_time_s: 0.4286166476277533
  contact_angle_deg: -17.89228739261707
  release_angle_deg: 194.78050231583734
  elbow_limit_deg: 165.81384490524297
  upper_arm_end_deg: 23.03236349272313
  release1_time_s: 0.14287221587591775
  # wheel_speed_deg_s: not measured (no wheel angle in this trial: needs RRIM (RRIM: the marker set's wheel definition is none)); give it with --set wheel_speed_deg_s=VALUE
  # release_angle_deg: the contact angle plus the hand's forward turn about the hub; cycles.csv gives it in (-180, 180] deg (-165.219)
  # no inverse/ trajectories: the inverse solution (wheelchair-ros inverse) needs the wheel angle through the recovery, from a rim marker or a wheel cluster (the marker set's wheel: definition), which this trial lacks
