# The live form of markers_ktk_chair.yaml: a stream never fits its own hub, so the hub is the one the
# offline analysis fitted (`wheelchair-ros analyze ... --markers markers_ktk_chair.yaml
# --push-tolerance 0.025` reports it "for a live session"), fixed in the chair frame.
# Until the landmarks issue brings the probed styloids, the right glove cluster's centre stands in
# for the wrist centre (a few cm off the true wrist: the grip radius reported is the glove's).
name: ktk_racing_chair_live
side: R                 # the instrumented side (the probing trials are on the right)
up_axis: y              # X forward, Y up, Z to the athlete's right
horizon_reference: [-1.0, 0.0, 0.0]   # backwards: the athlete faces +X
plane: {from: chair, offset: 0.25}    # to the right pushrim; only out-of-plane distances depend on it
hub: {from: chair, position: [0.24321, -0.37393, -0.21639]}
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
