//! Models of the section kinds (`nodes/section/`).

pub mod plane;
