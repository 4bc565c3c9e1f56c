# Thesis marker set (Table 3.1 plus a hub and a rim marker per wheel): 18 markers.
# Each role lists lab labels in order of preference; the first one present in a trial serves it.
name: thesis_table_3_1
side: L                 # body side analysed (Table 4.2 is the left side)
up_axis: z              # lab's vertical axis as recorded (y for Y-up labs); converted to z-up
horizon_reference: [-1.0, 0.0, 0.0]
# lab direction horizon angle 0 points along: BACKWARDS, opposite to where the athlete faces
# (Eq. 5.2: lab -x, athlete facing +x). Then a forward-rolling wheel turns counterclockwise in the planar
# frame (positive wheel speed); the other way round every angle is mirrored and `analyze` refuses the trial
# (docs/modelling-choices.md#planar-frame).
ignore_label_prefix: false  # true: "BodyL:C7" (OptiTrack asset, Vicon subject prefix) serves a role that lists C7
# Which markers serve the plane, the hub and the wheel angle (wheelchair_ros.analysis.definitions):
plane: trunk            # trunk (thesis 5.2) | {from: chair, offset: M} | {from: lab, normal: [x, y, z], offset: M}
hub: marker             # marker (the HUB role) | {from: chair, position: [x, y, z]} | fit (offline only)
wheel: rim              # rim (the RIM role) | {from: cluster, labels: [A, B, ...]} | none
rim_point: wrist        # what rides the pushrim (push detection, hub fit): wrist (3.1.1) | hand (the MET1 role)
# virtual: {GloveR: [GloveR1, GloveR2, GloveR3]}   # new labels, each the mean of others, usable in roles
# Chair roles (for plane: chair or hub: chair; chair frame: origin between the rear markers,
# x forward, y left, z up):  CHAIR_REAR_L, CHAIR_REAR_R, CHAIR_FRONT
# A role the trial does not serve disables only what needs it (report.yaml: not_computed); the
# plane's roles are required.
roles:
  C7:    {labels: [C7]}
  L5:    {labels: [L5, T8]}              # T8 may serve when L5 is not taped
  LTUB:  {labels: [LTUB, LACR]}          # acromion as the alternative shoulder landmark
  RTUB:  {labels: [RTUB, RACR]}
  LLEP:  {labels: [LLEP, LELB]}
  LMEP:  {labels: [LMEP]}
  LRAD:  {labels: [LRAD]}
  LULN:  {labels: [LULN]}
  LMET1: {labels: [LMET1, LMCP1], optional: true}
  RLEP:  {labels: [RLEP, RELB], optional: true}
  RMEP:  {labels: [RMEP], optional: true}
  RRAD:  {labels: [RRAD], optional: true}
  RULN:  {labels: [RULN], optional: true}
  RMET1: {labels: [RMET1, RMCP1], optional: true}
  LHUB:  {labels: [LHUB]}
  LRIM:  {labels: [LRIM, LWHL], optional: true}   # without it wheel energy is reported unavailable
  RHUB:  {labels: [RHUB], optional: true}
  RRIM:  {labels: [RRIM, RWHL], optional: true}
