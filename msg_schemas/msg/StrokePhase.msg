# One ballistic phase of a stroke solution (thesis 7.1).

string name                           # "release_1", "release_2", "push", or "phase_<k>" in an inverse solution
float64 start_time                    # from the start of the cycle [s]
float64 duration                      # [s]
bool converged                        # the phase's boundary value problem was solved
string method                         # how: e.g. "shooting", "multiple_shooting", "relaxation"
float64 residual                      # final-configuration miss [rad]
uint32 iterations                     # Newton or relaxation iterations
string message                        # the solver's message for this phase
