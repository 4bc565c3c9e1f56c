# The ten clinical parameters that define a three-phase stroke (thesis 9.1), in SI units,
# plus the model options and the athlete/chair configuration the solver uses.

float64 wheel_speed                   # 1) wheel angular velocity at the start of Release 1 [rad/s]
float64 hub_distance                  # 2) shoulder-to-hub distance D [m]
float64 hub_angle                     # 3) horizon angle of the shoulder->hub line [rad]
float64 cycle_time                    # 4) t1 + t2 + t_push [s]
float64 recovery_time                 # 5) t1 + t2 [s]
float64 wheel_contact_angle           # 6) wheel segment horizon angle at pushrim contact [rad]
float64 wheel_release_angle           # 7) wheel segment horizon angle at pushrim release [rad]
float64 elbow_limit                   # 8) maximal elbow angle during Release 1 [rad] (pi = straight arm)
float64 upper_arm_end_angle           # 9) upper-arm horizon angle at the end of Release 1 [rad]
float64 release1_time                 # 10) t1 [s]

string lock_rule                      # Release 1 lock rule: "" or "min_cost" (default), "lock_time"
float64 lock_time                     # [s] after the start of Release 1; used when lock_rule == "lock_time"
string limit_policy                   # start state past a joint limit: "" or "arm_from_inside" (default), "strict"
float64 lock_margin_deg 0.5          # [deg] admissible lock rule: the elbow returns inside its Release 1 limit by this
                                      # much before a lock (0.5 = the model default); NaN = no margin, the rule before
                                      # issue 15 (the family's edge allowed); as lock_margin_deg in a parameter file

string config_name                    # athlete/chair configuration by name (a file in config/), "" = default
string config_yaml                    # inline athlete/chair configuration (YAML text); overrides config_name when set
