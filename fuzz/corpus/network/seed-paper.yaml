# GenMapping network, `paper`: the paper's widths (VM-UNet, C = 96, depths 2-2-9-2; full ERFNet).
# Read by genmapping::model::NetworkConfig; every field is required.
name: paper
camera_width: 352
camera_height: 128
dim: 96
encoder_depths: [2, 2, 9, 2]
decoder_depths: [2, 9, 2, 2]
d_state: 16
expand: 2
perspective_widths: [16, 64, 128]
perspective_stage2_blocks: 5
perspective_stage3_dilations: [2, 4, 8, 16, 2, 4, 8, 16]
perspective_dropout: [0.03, 0.3]
prior_d8: [16, 32, 64]
prior_d4: [128, 256]
use_prior: true
use_perspective: true
# How camera images reach the BEV: ipm (GenMapping) or mlp (the camera-baked baseline).
view_transform: ipm
