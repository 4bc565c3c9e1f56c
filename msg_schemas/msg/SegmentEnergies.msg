# Mechanical energies of the body segments and the wheel (thesis 4.5, 5.5, Table 5.1).
# Arrays are parallel: entry i of each describes segment_names[i].

std_msgs/Header header                # stamp: capture time of the frame the energies belong to
uint64 frame_number                   # frame counter of the source MarkerFrame
string[] segment_names                # e.g. "upper_arm", "forearm", "hand", "wheel"
float64[] potential                   # gravitational potential energy [J] (reference height: lab origin)
float64[] kinetic_translational       # translational kinetic energy of the centre of mass [J]
float64[] kinetic_rotational          # rotational kinetic energy about the centre of mass [J]
bool[] valid                          # false: not computable in this frame (e.g. markers missing)
float64 total                         # sum over the valid segments of all three terms [J]
