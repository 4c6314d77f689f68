//! Models of the composite kinds (`nodes/composite/`).

pub mod average;
pub mod clipped_skull_peeling;
pub mod first_hit;
pub mod front_to_back;
pub mod minip;
pub mod mip;
pub mod opacity_peeling;
pub mod skull_peeling;
