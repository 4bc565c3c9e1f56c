# The same athlete with a mobile trunk (a lower-level injury, thesis 6.2): trunk, upper arm,
# forearm and one wheel. The thesis gives no trunk length or seating geometry; the values marked
# ASSUMED are plausible choices for a 76.9 kg racer, not thesis data.
# Units: SI; angles in degrees where the key ends in _deg.
name: athlete_trunk
body_mass: 76.9
gravity: 9.81
segments:
  - name: trunk
    parent: null           # root; the hip (its proximal end) is the model origin
    origin_end: proximal
    length: 0.50           # ASSUMED hip-to-shoulder length
    mass_fraction: 0.565   # Table 4.1 (Dempster)
    share: 0.5             # one side of a symmetric stroke carries half the trunk
    com_fraction: 0.604    # Table 4.1, from the proximal (hip) end
    joint_viscosity: 0.0   # at the hip
  - name: upper_arm
    parent: trunk          # the shoulder is the trunk's distal end
    length: 0.275
    mass: 2.077
    com: 0.120
    proximal_radius: 0.054
    distal_radius: 0.042
    joint_viscosity: 0.0
  - name: forearm
    parent: upper_arm
    length: 0.253
    mass: 1.692
    com: 0.109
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
  pushrim_radius: 0.186
  attached_to: forearm
  chair_mass: 3.167
  free_wheel_deceleration_deg_s2: 72.19  # Eq. 3.1: the thesis's CompuTrainer roller, as athlete_piston
  hub:                     # ASSUMED: with the trunk at 45 deg the shoulder-hub geometry of thesis
    distance: 0.718326     # 9.1 (0.490 m at -41.971 deg) is recovered
    angle_deg: 2.0634
