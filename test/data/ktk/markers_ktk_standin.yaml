# A STAND-IN marker set for the Kinetics Toolkit propulsion trial, for software tests only.
# That session has technical clusters and probed landmarks, not the thesis's taped landmarks (no
# C7, no acromion, no styloids, no hub marker), so cluster markers stand in for the roles here. The
# angles it gives are not anatomical; it exists to stream a real recording (69.99 Hz, Y up, real
# occlusions) through the live chain and compare it with `analyze --causal`.
name: ktk_stand_in
side: L
up_axis: y
horizon_reference: [-1.0, 0.0, 0.0]  # the session's X is forward (WheelchairFront at +X)
# lab direction horizon angle 0 points along: BACKWARDS, opposite to where the athlete faces
# (Eq. 5.2: lab -x, athlete facing +x). Then a forward-rolling wheel turns counterclockwise in the planar
# frame (positive wheel speed); the other way round every angle is mirrored and `analyze` refuses the trial
# (docs/modelling-choices.md#planar-frame).
roles:
  C7:   {labels: [Head1]}
  L5:   {labels: [Sternum]}
  LTUB: {labels: [ScapulaL1]}
  RTUB: {labels: [ScapulaR1]}
  LLEP: {labels: [LateralEpicondyleL]}
  LMEP: {labels: [ArmL1]}
  LRAD: {labels: [ForearmL1]}
  LULN: {labels: [ForearmL2]}
  LHUB: {labels: [WheelchairRearL]}
  LRIM: {labels: [GloveL1], optional: true}
