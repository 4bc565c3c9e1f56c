# Derived from the ktk session by this project (Apache-2.0): the athlete file test_cast_cli's analyze writes.
# The subject's athlete and chair, written by `wheelchair-ros analyze` (wheelchair_ros.analysis.athlete).
# Read by `solve` (stroke_parameters.yaml's `system`) and `analyze --athlete`. Units: SI; degrees where
# the key ends in _deg. Where each value came from (measured | option | table | file | trial | assumed):
#   body_mass = 70: option, --body-mass
#   upper_arm.length = 0.256202: measured, median over 700 frames, shoulder centre = RTUB (greater tubercle of the humerus), served by acromion_R; elbow centre = the mean of RLEP (lateral epicondyle) and RMEP (medial epicondyle), served by LateralEpicondyleR and medial_epicondyle_R
#   upper_arm.mass = 1.89: table, 2.7 % of --body-mass 70 kg (thesis table)
#   upper_arm.com = 0.111704: table, 43.6 % of the length (thesis table)
#   upper_arm.proximal_radius = 0.054: assumed, config/athlete_piston.yaml
#   upper_arm.distal_radius = 0.042: assumed, config/athlete_piston.yaml
#   forearm.length = 0.260628: measured, median over 700 frames, elbow centre = the mean of RLEP (lateral epicondyle) and RMEP (medial epicondyle), served by LateralEpicondyleR and medial_epicondyle_R; wrist centre = the mean of RRAD (radius at the wrist) and RULN (ulna at the wrist), served by radial_styloid_R and ulnar_styloid_R
#   forearm.mass = 1.54: table, 2.2 % of --body-mass 70 kg (thesis table)
#   forearm.com = 0.11207: table, 43 % of the length (thesis table)
#   forearm.proximal_radius = 0.038: assumed, config/athlete_piston.yaml
#   forearm.distal_radius = 0.029: assumed, config/athlete_piston.yaml
#   wheel.mass = 1.538: assumed, config/athlete_piston.yaml
#   wheel.radius = 0.328: assumed, config/athlete_piston.yaml
#   wheel.chair_mass = 3.167: assumed, config/athlete_piston.yaml
#   wheel.pushrim_radius = 0.119437: measured, the median wrist-hub distance over the 18 pushes' frames (the hand rides the rim: rim_point hand)
#   wheel.free_wheel_deceleration_deg_s2 = 72.19: assumed, config/athlete_piston.yaml
#   wheel.hub.distance = 0.415178: measured, median over 17 cycles (clinical parameters 2-3, thesis 9.1)
#   wheel.hub.angle_deg = -32.0538: measured, median over 17 cycles (clinical parameters 2-3, thesis 9.1)
# The hand (0.420 kg) is kept apart: the model's forearm ends at the wrist.
# NOTE: forearm length varies 38 mm (5-95 %) over the trial, more than 10 % of its 0.2606 m median: check the landmarks (elbow centre = the mean of RLEP (lateral epicondyle) and RMEP (medial epicondyle), served by LateralEpicondyleR and medial_epicondyle_R; wrist centre = the mean of RRAD (radius at the wrist) and RULN (ulna at the wrist), served by radial_styloid_R and ulnar_styloid_R)
# NOTE: wheel speed (parameter 1) not measured: needs RRIM (RRIM: the marker set's wheel definition is none); give it to solve with --set wheel_speed_deg_s=X
name: subject_kinematics_racing_propulsion
body_mass: 70.0
gravity: 9.81
segments:
- name: upper_arm
  parent: null
  origin_end: proximal
  length: 0.256201609
  mass: 1.89
  com: 0.111703901
  proximal_radius: 0.054
  distal_radius: 0.042
  joint_viscosity: 0.0
- name: forearm
  parent: upper_arm
  length: 0.260628103
  mass: 1.54
  com: 0.112070084
  proximal_radius: 0.038
  distal_radius: 0.029
  joint_viscosity: 0.0
joint_ranges:
- proximal: upper_arm
  distal: forearm
  min_deg: 25.0
  max_deg: 180.0
wheel:
  mass: 1.538
  radius: 0.328
  pushrim_radius: 0.119437481
  attached_to: forearm
  chair_mass: 3.167
  free_wheel_deceleration_deg_s2: 72.19
  hub:
    distance: 0.415177963
    angle_deg: -32.053788702
origins:
  option:
  - body_mass
  measured:
  - upper_arm.length
  - forearm.length
  - wheel.pushrim_radius
  - wheel.hub.distance
  - wheel.hub.angle_deg
  table:
  - upper_arm.mass
  - upper_arm.com
  - forearm.mass
  - forearm.com
  assumed:
  - upper_arm.proximal_radius
  - upper_arm.distal_radius
  - forearm.proximal_radius
  - forearm.distal_radius
  - wheel.mass
  - wheel.radius
  - wheel.chair_mass
  - wheel.free_wheel_deceleration_deg_s2
