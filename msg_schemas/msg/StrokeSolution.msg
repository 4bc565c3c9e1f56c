# A solved stroke: phases, sampled trajectory and energy ledger (thesis 7.3, 9.2, 9.3).

bool converged                        # every phase converged
string message                        # summary or the reason for failure
StrokePhase[] phases

string[] coordinate_names             # horizon-angle coordinates, e.g. ["upper_arm", "forearm", "wheel"]
float64[] time                        # sample times from the start of the cycle [s], n samples
float64[] angles                      # horizon angles [rad], row-major n x len(coordinate_names)
float64[] velocities                  # horizon-angle velocities [rad/s], row-major n x len(coordinate_names)
float64[] kinetic_energy              # kinetic energy of the active system [J], n samples

LedgerEntry[] ledger                  # every velocity jump, in time order
float64 muscle_energy                 # sum of |energy_change| over the muscle jumps [J]
float64 impact_loss                   # sum of the energy lost in impacts [J] (>= 0)
float64 distance                      # wheel travel over the cycle: wheel angle change times wheel radius [m]
float64 cost_per_metre                # muscle_energy / distance [J/m]
float64 power_per_metre               # muscle_energy / cycle time / distance [W/m]
float64[] pushrim_pre_impact_velocities    # velocities just before pushrim contact [rad/s] (Table 9.1)
float64[] pushrim_post_impact_velocities   # velocities just after pushrim contact [rad/s] (Table 9.1)
