//! Models of the transform kinds (`nodes/transform/`).

// Named like nodes/transform/transform.*, as every model is named like its kind's files.
#[allow(clippy::module_inception)]
pub mod transform;
