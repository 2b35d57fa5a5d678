std_msgs/Header header
genmapping_msgs/MapElement[] elements
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: genmapping_msgs/MapElement
uint8 DIVIDER=1
uint8 PED_CROSSING=2
uint8 BOUNDARY=3
uint8 class_id
uint32 id
float32 confidence
bool closed
geometry_msgs/Point[] points
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
