# The athlete and racing chair of Schenk (2000), left side, Piston Cycle 1: two body segments
# (upper arm, forearm; a high-level injury, thesis 6.2) and one wheel.
# Units: SI; angles in degrees where the key ends in _deg.
name: athlete_piston
body_mass: 76.9            # kg (docs/modelling-choices.md#body-mass: 2.077 kg is 2.7 %, 1.692 kg is 2.2 %)
gravity: 9.81              # m/s^2 (thesis 4.5.2)
segments:
  - name: upper_arm        # Table 4.2
    parent: null           # root segment; the shoulder (its proximal end) is the model origin
    origin_end: proximal
    length: 0.275
    mass: 2.077
    com: 0.120             # m from the proximal end
    proximal_radius: 0.054 # frustum radii (Appendix A), for distributed-mass options
    distal_radius: 0.042
    joint_viscosity: 0.0   # N m s/rad at the shoulder (thesis 6.6: zero in the thesis's runs)
  - name: forearm          # Table 4.2
    parent: upper_arm
    length: 0.253
    mass: 1.692
    com: 0.109
    proximal_radius: 0.038
    distal_radius: 0.029
    joint_viscosity: 0.0   # at the elbow
joint_ranges:
  - proximal: upper_arm    # elbow: angle = 180 - (th_upper_arm - th_forearm) (docs/modelling-choices.md#joint-angle-form)
    distal: forearm
    min_deg: 25.0          # thesis Figure 6.5's example range
    max_deg: 180.0
wheel:
  mass: 1.538              # Table 4.3
  radius: 0.328            # wheel radius: disk inertia and distance travelled (Table 4.3)
  pushrim_radius: 0.186    # NOT Table 4.3's 0.328: solved from Table 9.1 (docs/modelling-choices.md#pushrim-radius)
  attached_to: forearm     # the wrist holds the rim during push (thesis 6.5.2)
  chair_mass: 3.167        # Table 4.3; sets m_rest (hub potential energy only, docs/modelling-choices.md#body-mass)
  free_wheel_deceleration_deg_s2: 72.19  # the coasting wheel's constant deceleration (Eq. 3.1): the thesis's
                           # CompuTrainer roller (3.1.2). Another roller or overground has its own value; the
                           # model's recovery wheel and the analysis's parameter 1 (eq31) both read this key
  hub:                     # fixed hub relative to the shoulder (thesis 9.1, items 2-3)
    distance: 0.490
    angle_deg: -41.971
