# One velocity jump of a stroke and its energy (thesis 7.3, 9.2).

uint8 MUSCLE_PROPULSIVE = 0           # a muscle impulse that adds energy
uint8 MUSCLE_BRAKING = 1              # a muscle impulse that removes energy
uint8 IMPACT_JOINT_LOCK = 2           # a joint reaching its range-of-motion limit (projection, 8.18)
uint8 IMPACT_PUSHRIM = 3              # the hand striking the pushrim (projection, 8.18)

float64 time                          # time of the jump from the start of the cycle [s]
string label                          # e.g. "release", "elbow lock", "R1->R2", "pushrim impact", "push start"
uint8 kind                            # one of the constants above
float64 energy_change                 # kinetic energy after minus before [J]
float64[] velocities_before           # horizon-angle velocities before the jump [rad/s]
float64[] velocities_after            # horizon-angle velocities after the jump [rad/s]
