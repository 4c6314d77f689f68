//! Models of the pass kinds (`nodes/pass/`).

pub mod skull_mask;
