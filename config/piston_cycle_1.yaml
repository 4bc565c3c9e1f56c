# Piston Cycle 1: the ten clinical stroke parameters of Schenk (2000), section 9.1, and the
# solver's modelling choices.  Read by `wheelchair-ros solve --params config/piston_cycle_1.yaml`
# and by wheelchair_ros.model.stroke.load_stroke_parameters.  Units: SI, degrees where the key
# ends in _deg.
#
# The athlete and chair (segment data, wheel, deceleration) come from `system`; the hub position
# (D, theta_hub) and the pushrim radius given here replace the system file's values.
#
# A parameter file states all ten parameters under `parameters:` (keys: base, system,
# pushrim_radius_m, parameters, solver; anything else is refused). A file for a variant can
# instead name this one as its base and state only what differs, e.g.
#   base: piston_cycle_1.yaml
#   parameters:
#     release1_time_s: 0.17
system: athlete_piston.yaml

# Pushrim radius R_p (m).  NOT the 0.328 m of Table 4.3 (the wheel radius, used for the disk
# inertia and the distance travelled): with 0.328 m the wrist cannot reach the rim.  0.186 m is
# what the fixed-hub constraint and the Table 9.1 post-impact velocities imply
# (docs/modelling-choices.md#pushrim-radius).  With it the release elbow is 162.4 deg, past the 160-deg Release 1 limit
# (docs/modelling-choices.md#release-elbow-past-the-limit); 0.1807 m would put it exactly at 160 deg.
pushrim_radius_m: 0.186

parameters:
  wheel_speed_deg_s: 1244.1    # 1) wheel speed at release (start of Release 1); 1226.7 deg/s mean
  hub_distance_m: 0.490        # 2) shoulder-hub distance D
  hub_angle_deg: -41.971       # 3) shoulder-hub angle theta_hub
  cycle_time_s: 0.483          # 4) 59 frames at 120 Hz
  recovery_time_s: 0.450       # 5) Release 1 + Release 2; Push lasts 0.033 s
  # Release 2 (0.275 s) ends about 2 % faster than Table 9.1's pre-impact arm velocities
  # (-519.5, 699.3 against -509.160, 686.557 deg/s).  The gap is in speed only: the directions
  # agree to 0.06 deg (mass metric) and ours scaled to the table's arm kinetic energy (3.702 J,
  # ours 3.856 J) land within 0.2 %.  The thesis's numbers cannot all hold: Release 2 conserves
  # the arm's energy, the arm loses 1.608 J of potential energy between (-31, -51) and the
  # contact, so after its +2.297 J Release 1 -> Release 2 jump it reaches contact with at least
  # 3.905 J, not 3.702 J.  The phase has one solution below 40 rad/s, and no single input
  # (the contact angles of docs/modelling-choices.md#pushrim-radius, Release 1 = 0.17 s, g, Dempster COM, body-mass masses) closes the
  # gap; a 0.270 s Release 2 would, at the price of a 2.15 J jump.  Nothing is tuned here
  # (test/test_solver_release2_gap.py).
  contact_angle_deg: 37.711    # 6) wheel (segment) horizon angle at pushrim contact
  release_angle_deg: 47.265    # 7) ... at pushrim release
  elbow_limit_deg: 160.0       # 8) maximal elbow angle during Release 1
  upper_arm_end_deg: -31.0     # 9) upper-arm horizon angle at the end of Release 1
  # 10) Release 1 time.  Section 9.1 reads 0.175 s off Figure 9.4; the section 9.2 solution was
  # probably computed with 0.17 s (Table 9.3 labels it "0.17, -31, 160" and Table 9.2's -31 row
  # interpolates to 39.846 J there; docs/modelling-choices.md#release-1-time).  Try it with --set release1_time_s=0.17.
  release1_time_s: 0.175

solver:
  # Release 1 ends on the elbow-lock manifold, so its solutions form a one-parameter family
  # indexed by the lock time (docs/modelling-choices.md#lock-rule).  null: the admissible member of least stroke
  # muscle energy (rule min_cost); a number (s after release) fixes the lock time.
  lock_time_s: null
  # An admissible lock follows a return inside the elbow limit by this margin (deg; about one frame's elbow-angle
  # noise) and is reproduced by forward simulation; null allows the family's edge (the rule before issue 15).
  lock_margin_deg: 0.5
  # A release elbow on or past the limit: arm_from_inside arms the limit when the elbow first
  # comes back inside (docs/modelling-choices.md#limit-policy); strict refuses such a start.
  limit_policy: arm_from_inside
