# The thesis marker set as exported by a Y-up lab (e.g. OpenSim TRC files); right side analysed.
name: thesis_table_3_1_yup_right
side: R
up_axis: y
horizon_reference: [-1.0, 0.0, 0.0]  # lab -x (x is kept when the Y-up lab is made z-up)
# lab direction horizon angle 0 points along: BACKWARDS, opposite to where the athlete faces
# (Eq. 5.2: lab -x, athlete facing +x). Then a forward-rolling wheel turns counterclockwise in the planar
# frame (positive wheel speed); the other way round every angle is mirrored and `analyze` refuses the trial
# (docs/modelling-choices.md#planar-frame).
roles:
  C7:    {labels: [C7]}
  L5:    {labels: [L5, T8]}
  LTUB:  {labels: [LTUB, LACR]}
  RTUB:  {labels: [RTUB, RACR]}
  LLEP:  {labels: [LLEP], optional: true}
  LMEP:  {labels: [LMEP], optional: true}
  LRAD:  {labels: [LRAD], optional: true}
  LULN:  {labels: [LULN], optional: true}
  LMET1: {labels: [LMET1], optional: true}
  RLEP:  {labels: [RLEP]}
  RMEP:  {labels: [RMEP]}
  RRAD:  {labels: [RRAD]}
  RULN:  {labels: [RULN]}
  RMET1: {labels: [RMET1], optional: true}
  LHUB:  {labels: [LHUB], optional: true}
  LRIM:  {labels: [LRIM], optional: true}
  RHUB:  {labels: [RHUB]}
  RRIM:  {labels: [RRIM], optional: true}
