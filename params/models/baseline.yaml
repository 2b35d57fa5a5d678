# The camera-baked baseline: `lite` with HDMapNet's learned view transform in place
# of IPM. The ERFNet features of each camera go through one shared MLP to a BEV patch in front
# of that camera, placed into the grid with the extrinsics only; the principal branch sees these
# placed features instead of the IPM image, and nothing in the network uses the intrinsics.
# Read by genmapping::model::NetworkConfig; every field is required.
name: baseline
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
# The feature-IPM merge of Tri-EM: off, the baseline has no IPM (its perspective features feed
# the MLP view transform instead).
use_perspective: false
# How camera images reach the BEV: ipm (GenMapping) or mlp (this baseline).
view_transform: mlp
# Patch of 50 × 50 cells of 0.6 m (4 grid cells): 30 m ahead of the camera, 15 m to each side.
mlp_view:
  patch_rows: 50
  patch_cols: 50
  hidden: 128
