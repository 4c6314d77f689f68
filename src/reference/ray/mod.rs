//! Models of the ray kinds (`nodes/ray/`).

pub mod lens;
