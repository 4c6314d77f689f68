//! Models of the clip kinds (`nodes/clip/`).

pub mod r#box;
pub mod mask;
pub mod plane;
pub mod sphere;
