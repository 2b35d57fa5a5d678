//! Camera models, rigs and rigid transforms.
