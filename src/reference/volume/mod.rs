//! Models of the volume kinds (`nodes/volume/`).

// Named like nodes/volume/volume.*, as every model is named like its kind's files.
#[allow(clippy::module_inception)]
pub mod volume;
