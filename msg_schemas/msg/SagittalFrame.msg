# Markers projected into the athlete's sagittal plane (thesis 5.2, Eq. 5.1).
# The plane passes through plane_origin with unit normal plane_normal; (plane_x_axis, plane_y_axis)
# is the right-handed in-plane basis in which x[i], y[i] are given (y points up the trunk).

std_msgs/Header header            # stamp: capture time of the source frame; frame_id: lab frame
uint64 frame_number               # frame counter of the source MarkerFrame
geometry_msgs/Point plane_origin  # a point of the plane in the lab frame [m] (the mid-point of the two TUB markers)
geometry_msgs/Vector3 plane_normal   # unit normal of the plane in the lab frame [-]
geometry_msgs/Vector3 plane_x_axis   # unit in-plane x axis in the lab frame [-]
geometry_msgs/Vector3 plane_y_axis   # unit in-plane y axis in the lab frame [-]
string[] names                    # marker labels (parallel to the arrays below)
float64[] x                       # in-plane x coordinate [m]
float64[] y                       # in-plane y coordinate [m]
float64[] out_of_plane            # signed distance of the 3D marker from the plane [m] (quality check)
bool[] valid                      # false: the marker was not available in this frame
