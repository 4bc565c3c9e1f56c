# The model's cost of one recorded stroke cycle: the cycle's ten clinical parameters solved as a
# model stroke (thesis 9.1-9.3) in the background once the cycle completes (stroke_solver, solve_each_cycle).

std_msgs/Header header                # the cycle's header (stamp: capture time of the contact that closes it)
uint32 cycle_index                    # the cycle's index on `cycles` (0-based)
StrokeParameters parameters           # the ten clinical parameters solved (SI), as the cycle carried them
string configuration                  # the athlete/chair configuration file the stroke was solved with
bool converged                        # every phase of the model stroke converged
string message                        # the solver's summary, or why there is no solution
float64 muscle_energy                 # ledger: sum of |energy_change| over the muscle jumps [J] (NaN without a solution)
float64 propulsive_energy             # ledger: sum of the energy the propulsive muscle jumps add [J]
float64 braking_energy                # ledger: sum of the energy the braking muscle jumps remove [J] (>= 0)
float64 impact_loss                   # ledger: energy lost in impacts, joint locks and pushrim [J] (>= 0)
float64 dissipated                    # energy the wheel's rolling resistance dissipates over the cycle [J]
float64 distance                      # wheel travel over the cycle [m]
float64 cost_per_metre                # muscle_energy / distance [J/m]
float64 power_per_metre               # muscle_energy / cycle time / distance [W/m]
float64 solve_time                    # wall time of the solve [s]
uint32 skipped_before                 # live: cycles skipped since the previous solution (the solver fell behind)
