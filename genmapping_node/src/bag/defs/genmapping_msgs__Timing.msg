std_msgs/Header header
float64 decode_ms
float64 ipm_ms
float64 model_ms
float64 vectorize_ms
float64 publish_ms
float64 total_ms
float64 latency_ms
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
