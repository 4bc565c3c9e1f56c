# One axis of a motion-space search (thesis 9.4).

string name                           # a clinical parameter (a StrokeParameters field, e.g. "release1_time") or a model
                                      # option: "lock_time" [s], "pushrim_radius" [m], "free_wheel_deceleration" [rad/s^2]
float64[] values                      # explicit values (SI); when non-empty, start/stop/count are ignored
float64 start                         # first value of an evenly spaced range (SI)
float64 stop                          # last value of the range, inclusive (SI)
uint32 count                          # number of values in the range (>= 1)
