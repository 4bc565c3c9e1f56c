# Marker set for the Kinetics Toolkit racing session (README.md here): technical clusters, three chair
# markers, no trunk, hub, rim or styloid marker. The chair's markers give the sagittal plane, the hub
# is fitted to the hand's circle during the pushes (offline), and there is no wheel measurement.
# Until the landmarks issue brings the probed styloids, the right glove cluster's centre stands in
# for the wrist centre (a few cm off the true wrist: the grip radius reported is the glove's).
name: ktk_racing_chair
side: R                 # the instrumented side (the probing trials are on the right)
up_axis: y              # X forward, Y up, Z to the athlete's right
horizon_reference: [-1.0, 0.0, 0.0]   # backwards: the athlete faces +X
plane: {from: chair, offset: 0.25}    # to the right pushrim; only out-of-plane distances depend on it
hub: fit
wheel: none
virtual:
  GloveR: [GloveR1, GloveR2, GloveR3]
roles:
  # In this session WheelchairRearR is on the athlete's LEFT (0.19 m left of WheelchairRearL; the
  # gloves confirm the lab's Z points right): the chair's own labels read from the other side.
  CHAIR_REAR_L: {labels: [WheelchairRearR]}
  CHAIR_REAR_R: {labels: [WheelchairRearL]}
  CHAIR_FRONT:  {labels: [WheelchairFront]}
  RLEP: {labels: [LateralEpicondyleR]}
  RRAD: {labels: [GloveR]}
  RULN: {labels: [GloveR]}
