//! The frame encoding: the plain data a frame needs, computed on the CPU
//! from the graph, its plan and the loaded volumes — camera matrices and
//! rays ([`camera`]), the `Frame` uniform ([`frame`]), every node's checked
//! parameters packed by the plan's layout ([`params`]), the
//! transfer-function atlas ([`tables`]) and precomputed gradients
//! ([`gradients`]), the empty-space skipping grids ([`skip`]) and stereo eyes ([`stereo`]). The GPU renderer uploads it and the CPU reference reads
//! it, so both see exactly the same numbers — which is why these functions
//! have ground-truth tests of their own. Sits below `render` and
//! `reference`; never touches wgpu.

pub mod camera;
pub mod frame;
pub mod gradients;
pub mod params;
pub mod skip;
pub mod stereo;
pub mod tables;
pub mod texels;

pub use crate::value::tf::{LUT_WIDTH, LUT2D_ROWS};
pub use camera::{CameraMatrices, camera_matrices, camera_ray, pixel_jitter, sample_offset};
pub use frame::{FrameData, FrameHeader, MAX_SAMPLES_CAP, VolumeGeom, VolumeInfo, frame_bytes, frame_data, frame_data_with, frame_size};
pub use gradients::{central_gradients, central_gradients_at, central_gradients_with};
pub use params::{node_params, object_table_bytes, params_bytes, volume_times};
pub use tables::{lut_rows, object_atlas_rows, rasterize_2d};
