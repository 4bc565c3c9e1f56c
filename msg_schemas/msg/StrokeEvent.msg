# A stroke event detected from the wrist-hub distance (thesis 3.1.1).
# Two angles are kept apart by name: the wheel angle (direction from wrist to hub, the clinical
# contact/release parameter of thesis 9.1) and the pushrim contact angle alpha_wh (Eq. 4.1/5.4,
# between the forearm and the wrist-hub line).

uint8 CONTACT = 0                     # the hand reaches the pushrim: start of push, start of a cycle
uint8 RELEASE = 1                     # the hand leaves the pushrim: end of push
uint8 CYCLE = 2                       # a cycle (contact to next contact) completed

std_msgs/Header header                # stamp: capture time of the frame at which the event happened
uint8 kind                            # CONTACT, RELEASE or CYCLE
uint32 cycle_index                    # 0-based index of the cycle this event belongs to
uint64 frame_number                   # frame counter of the event frame
float64 wheel_angle                   # horizon angle of the wrist->hub direction [rad]
float64 pushrim_contact_angle         # alpha_wh, forearm vs wrist-hub line [rad]
float64 wrist_hub_distance            # [m]
float64 duration                      # CYCLE: contact to next contact [s]; RELEASE: push time [s]; CONTACT: 0
