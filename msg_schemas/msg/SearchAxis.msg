# One axis of a motion-space search (thesis 9.4).

string name                           # a StrokeParameters field, e.g. "release1_time" or "upper_arm_end_angle"
float64[] values                      # explicit values (SI); when non-empty, start/stop/count are ignored
float64 start                         # first value of an evenly spaced range (SI)
float64 stop                          # last value of the range, inclusive (SI)
uint32 count                          # number of values in the range (>= 1)
