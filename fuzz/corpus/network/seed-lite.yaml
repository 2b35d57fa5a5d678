# GenMapping network, `lite`: sized for real time on a 2-core CPU (README "Benchmarks").
# Read by genmapping::model::NetworkConfig; every field is required.
name: lite
# Every camera is resized to this size for the perspective branch (multiples of 8).
camera_width: 176
camera_height: 64
# Principal branch (VM-UNet over the IPM image): channels at stride 4, doubling per stage.
dim: 24
encoder_depths: [1, 1, 1, 1]
decoder_depths: [1, 1, 1, 1]
d_state: 8
expand: 2
# Dense perspective branch (ERFNet): widths at strides 2, 4, 8, blocks at stride 4, dilations at 8.
perspective_widths: [8, 16, 32]
perspective_stage2_blocks: 1
perspective_stage3_dilations: [2, 4]
# ERFNet dropout at strides 4 and 8.
perspective_dropout: [0.03, 0.3]
# Sparse prior branch: channels of the three L_d8 convs and the first two L_d4 convs (the
# last L_d4 conv gives 8 · dim, the width of F_en it is added to).
prior_d8: [8, 16, 32]
prior_d4: [64, 128]
# Branches on (off reproduces the paper's ablation "principal branch alone").
use_prior: true
use_perspective: true
# How camera images reach the BEV: ipm (GenMapping) or mlp (the camera-baked baseline).
view_transform: ipm
