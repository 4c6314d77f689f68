//! Models of the combine kinds (`nodes/combine/`).

pub mod linear;
pub mod max;
pub mod opacity_color;
pub mod threshold_override;
