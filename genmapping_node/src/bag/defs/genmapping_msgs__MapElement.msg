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
