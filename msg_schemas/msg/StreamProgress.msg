# How far one node of the pipeline is through a replayed (bag or file) stream: flow control and
# the end of the stream, sent on <namespace>/_flow/progress (a hidden topic: plumbing, not data,
# so the recorder leaves it out as `ros2 bag record` leaves out action internals).
#
# The source keeps at most `window` frames ahead of the slowest consumer that reports here, and
# the replay ends when every consumer has taken in what its producers published. Every report
# is cumulative for its session (a restarted node starts a new session at zero), so a lost or
# late report is made good by the next one; nodes send one at least every 0.25 s.
#
# Stamps are the capture stamps in the messages' headers [ns since the epoch]; 0: none yet.

builtin_interfaces/Time stamp        # wall-clock time of this report
string node                          # the reporting node's name (marker_source, filter_projection, kinematics, recorder)
string session                       # new for every process start of the node (pid and start time)
bool end                             # marker_source only: the stream is over (interrupted or complete); its counts are totals

string[] received                    # topics taken in: a stage's input; the recorder: every topic it wrote
uint64[] received_count              # messages per received topic, this session
int64[] received_first_ns            # capture stamp of the first of them
int64[] received_last_ns             # capture stamp of the last of them

string[] published                   # topics published (per-frame streams and events)
uint64[] published_count             # messages per published topic, this session
int64[] published_last_ns            # capture stamp of the last of them
