# All map elements of one frame.

# Stamp of the synced camera images and the frame of every element's points (base_link).
std_msgs/Header header
# The elements, in no particular order.
MapElement[] elements
