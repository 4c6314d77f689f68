//! volgraph composes multi-volume ray-casting shaders from a scene graph.
//!
//! Data flow (one module per box): [`registry`] (node kinds, presets as data)
//! → [`graph`] (the case file as a `StableGraph`) → [`check`] (every problem at
//! once) → [`compile`] (plan → WGSL + source map → naga validation) → [`render`]
//! (wgpu, headless or in the viewer), with [`volume`] loading the data and
//! [`reference`] the CPU ray caster the GPU images are tested against.
//!
//! # Coordinates
//! - **Voxel index** (i, j, k): integers at voxel centres; a volume's box spans
//!   [-0.5, dims - 0.5] on each axis. i varies fastest in memory.
//! - **Texture coordinates**: (ijk + 0.5) / dims (the shader fetches texels by
//!   index and interpolates by hand, so it works in voxel index space).
//! - **World**: millimetres, RAS+ (+x towards the patient's right, +y
//!   anterior, +z superior; see [`volume`]), reached by each file's affine
//!   (NIfTI sform/qform, NRRD space directions, DICOM patient position) and a
//!   `transform` node's registration matrix: world = registration × affine × ijk.
//! - **Camera**: eye, target and up in world mm; pixel (0, 0) is the top-left
//!   corner; rays go through pixel centres.
// Diagnostics carry file, span, node and notes; they travel only on the
// error path, so their size is not worth boxing.
#![allow(clippy::result_large_err)]

pub mod autotf;
pub mod batch;
pub mod bench;
pub mod check;
// The command line (terminal, files, windows) is native only; everything
// else builds for wasm32-unknown-unknown too (`.ci/run` checks it).
#[cfg(not(target_arch = "wasm32"))]
pub mod cli;
pub mod compile;
pub mod crop;
pub mod diag;
pub mod encoding;
pub mod fuzzing;
pub mod graph;
pub mod limits;
pub mod mask;
pub mod phantom;
pub mod quicklook;
pub mod reference;
pub mod registry;
pub mod render;
pub mod value;
pub mod viewer;
pub mod volume;
