# One frame of labelled 3D markers from a motion-capture system (thesis 3.1.1).
# The three arrays are parallel: entry i of each describes marker i.

std_msgs/Header header            # stamp: capture time of the frame (not receipt time); frame_id: lab frame
uint64 frame_number               # the capture system's own frame counter; a jump of more than 1 is a dropped frame
string[] names                    # marker labels as the lab's marker set names them (e.g. "LRAD")
geometry_msgs/Point[] positions   # marker positions in the lab frame [m]; meaningless where valid[i] is false
bool[] valid                      # false: occluded or missing in this frame (never published as zeros)
