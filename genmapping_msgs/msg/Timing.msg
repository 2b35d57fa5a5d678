# Per-stage processing time of one frame, in milliseconds.

# Stamp of the synced camera images this frame was computed from.
std_msgs/Header header
# Decoding the camera images (including decompression).
float64 decode_ms
# Inverse Perspective Mapping of the images onto the BEV grid.
float64 ipm_ms
# Network inference.
float64 model_ms
# Turning the semantic grid into map elements.
float64 vectorize_ms
# Building and publishing the output messages.
float64 publish_ms
# Sum of all stages of this frame.
float64 total_ms
# End-to-end latency: publish time minus the image stamp.
float64 latency_ms
