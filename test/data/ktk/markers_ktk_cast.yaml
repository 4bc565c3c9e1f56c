# The Kinetics Toolkit racing session with its CAST calibration (`wheelchair-ros calibrate`, from
# clusters_ktk.yaml and the probing trials): the probed landmarks serve the thesis's arm roles, the
# chair's markers the sagittal plane, and the hub is fitted to the wrist's circle (offline). There
# is no wheel measurement. Use with `analyze --calibration calibration.yaml`.
name: ktk_racing_cast
side: R                 # the instrumented side (the probing trials are on the right)
up_axis: y              # X forward, Y up, Z to the athlete's right
horizon_reference: [-1.0, 0.0, 0.0]   # backwards: the athlete faces +X
plane: {from: chair, offset: 0.25}    # to the right pushrim; only out-of-plane distances depend on it
hub: fit
wheel: none
rim_point: hand         # the glove rolls on the rim (the wrist swings about it): pushes and the hub fit follow it
virtual:
  GloveR: [GloveR1, GloveR2, GloveR3]
roles:
  # In this session WheelchairRearR is on the athlete's LEFT (see markers_ktk_chair.yaml).
  CHAIR_REAR_L: {labels: [WheelchairRearR]}
  CHAIR_REAR_R: {labels: [WheelchairRearL]}
  CHAIR_FRONT:  {labels: [WheelchairFront]}
  RTUB: {labels: [acromion_R]}            # the acromion stands for the shoulder centre (Table 3.1's LTUB/LACR)
  RLEP: {labels: [LateralEpicondyleR]}
  RMEP: {labels: [medial_epicondyle_R]}
  RRAD: {labels: [radial_styloid_R]}
  RULN: {labels: [ulnar_styloid_R]}
  RMET1: {labels: [GloveR]}              # the hand: the glove cluster's centre
