# One vectorized map element (a polyline or polygon) of the online HD map.

# Class ids, the same everywhere in GenMapping (0 is background and never published).
uint8 DIVIDER=1
uint8 PED_CROSSING=2
uint8 BOUNDARY=3

# Element class: DIVIDER, PED_CROSSING or BOUNDARY.
uint8 class_id
# Instance id, stable while the element persists from frame to frame.
uint32 id
# Detection confidence in [0, 1].
float32 confidence
# True if the points form a closed polygon (last point connects back to the first).
bool closed
# Vertices in metres, in the frame of the enclosing MapElementArray's header.
geometry_msgs/Point[] points
