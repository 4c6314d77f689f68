//! Models of the modulate kinds (`nodes/modulate/`).

pub mod focus;
pub mod probe;
