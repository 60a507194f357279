# One of mjslam's own records, for which ROS 2 has no message: the JSON of the record (as the
# foxglove-profile MCAP's channel of the same name carries it, with its JSON Schema there).
builtin_interfaces/Time stamp
string json
================================================================================
MSG: builtin_interfaces/msg/Time
int32 sec
uint32 nanosec
