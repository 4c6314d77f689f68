//! Models of the classify kinds (`nodes/classify/`).

pub mod lut1d;
pub mod lut2d;
pub mod masked;
pub mod objects;
pub mod smooth_boundaries;
