//! Models of the control kinds (`nodes/control/`).

pub mod plane;
pub mod point;
