# One stroke cycle (contact to next contact) of a recorded trial and its clinical parameters.

std_msgs/Header header                # stamp: capture time of the contact that closes the cycle
uint32 cycle_index                    # 0-based
builtin_interfaces/Time contact_stamp       # start of the cycle (pushrim contact)
builtin_interfaces/Time release_stamp       # pushrim release within the cycle
builtin_interfaces/Time next_contact_stamp  # end of the cycle
StrokeParameters parameters           # the ten clinical parameters extracted from the cycle (SI)
string[] notes                        # how each estimated parameter was obtained, warnings
