# Technical clusters of the Kinetics Toolkit racing session (README.md here) and the landmarks each
# carries (wheelchair-ros calibrate). Right side: the probing trials are on the right arm.
# The upper-arm cluster: the ArmR plate plus the lateral epicondyle taped on the skin. The olecranon
# is a process of the ulna, so the forearm cluster carries it: it turns with the forearm about the
# elbow's flexion axis (carried by the upper arm it would stay where it was probed).
name: ktk_racing_right_arm
side: R                     # landmark labels: acromion_R, medial_epicondyle_R, ...
clusters:
  ArmR: [ArmR1, ArmR2, ArmR3, LateralEpicondyleR]
  ForearmR: [ForearmR1, ForearmR2, ForearmR3]
landmarks:
  acromion: ArmR
  medial_epicondyle: ArmR
  olecranon: ForearmR
  radial_styloid: ForearmR
  ulnar_styloid: ForearmR
