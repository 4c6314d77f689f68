//! Every bound volgraph puts on a count the user controls, in one place.
//!
//! Each loop over something a graph file, a node folder, a volume file or
//! the command line decides (nodes, samples per ray, transfer-function
//! points, polygon vertices, objects, intervals, time frames, batch jobs)
//! has a limit here; each is enforced where the input is read, with a
//! diagnostic naming the file, line and node (or a typed error naming the
//! file), and tested at the limit and one past it
//! (`tests/integration/limits.rs`). `docs/limits.md` lists them for users.
//! The modules that enforce a limit name it from here (this module uses
//! nothing, so every layer may).

/// A graph (case) file larger than this is refused before it is read (G001).
pub const MAX_GRAPH_FILE_BYTES: u64 = 16 << 20;
/// A node-folder file (manifest, body, preset, colour map) larger than this
/// is refused before it is read (N001).
pub const MAX_NODE_FILE_BYTES: u64 = 4 << 20;
/// Folders a node directory may nest (stage folders and any grouping below them).
pub const MAX_NODE_DIR_DEPTH: usize = 8;
/// Nodes in one graph (E021): compile time and the shader grow with them;
/// the largest committed case has 30.
pub const MAX_NODES: usize = 1024;
/// The smallest `scene.step` in voxels (`step_unit = "voxel"`, E017): 64
/// samples per voxel, far past where finer steps change the image.
pub const MIN_STEP_VOXELS: f32 = 1.0 / 64.0;
/// The smallest `scene.step` in millimetres (`step_unit = "mm"`, E017).
pub const MIN_STEP_MM: f32 = 1e-3;
/// Control points of one 1D transfer function (E004): tables are
/// [`crate::value::tf::LUT_WIDTH`] texels wide, so more points add nothing
/// a viewer could show.
pub const MAX_TF_POINTS: usize = 1024;
/// Boxes of one 2D transfer function (E004).
pub const MAX_TF2D_BOXES: usize = 64;
/// Parallel jobs of `volgraph batch --jobs` (each holds a renderer).
pub const MAX_BATCH_JOBS: usize = 64;
/// Inputs of one combine node: a kind's declared arity may not exceed it (N014).
pub const MAX_COMBINE_INPUTS: u32 = 16;
/// Width and height of a rendered image (`scene.size`, `--size`; E017).
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// Vertices of a screen-space polygon parameter (E004): the uniform's fixed capacity.
pub const MAX_POLYGON_VERTICES: usize = 32;
/// Samples one ray takes at most, whatever its length and step: a guard
/// against hangs (rays of real volumes at [`MIN_STEP_VOXELS`] stay below it).
pub const MAX_SAMPLES_PER_RAY: u32 = 1 << 20;
/// Ray intervals one interval node's result holds (the prelude's
/// `MAX_INTERVALS`); a union with more pieces merges its closest pieces
/// (over-approximating what is kept).
pub const MAX_INTERVALS: usize = 4;
/// Objects of an `objects` parameter, the background (object 0) included (E004).
pub const MAX_OBJECTS: usize = 16;
/// Transfer functions of one `objects` parameter: one per plain object, one
/// per `blend` entry of a blending object (E004).
pub const MAX_COMPONENTS: usize = 32;
/// Volumes one blending object blends (E004).
pub const MAX_BLEND: usize = 4;
/// Data volumes objects can name, `volume0` … `volume3` (E019).
pub const MAX_OBJECT_VOLUMES: u32 = 4;
/// Label values an object table maps (u16 label maps: AAL-style atlases).
pub const LABELS: usize = 65536;
/// Samples of one volume file, every time frame together (the loaders
/// refuse a larger header before allocating).
pub const MAX_VOLUME_SAMPLES: u64 = 1 << 31;
/// Distance between stereo eyes (`scene.eye_separation`, E017): a metre is
/// past any hyperstereo a head-sized scene can use.
pub const MAX_EYE_SEPARATION_MM: f32 = 1000.0;
/// The camera's near distance (`camera.near`, E017): rays start there, so a
/// larger value would hide the scene rather than clip it.
pub const MAX_NEAR_MM: f32 = 1000.0;
/// A lens shift component (`camera.shift`, E017), in half images: 4 moves
/// the window two image widths off the axis.
pub const MAX_LENS_SHIFT: f32 = 4.0;
/// Frames of one camera path (`--camera-path`, E017): ten minutes at 30 fps.
pub const MAX_PATH_FRAMES: u32 = 18_000;
/// Key cameras of one camera path (E017).
pub const MAX_PATH_KEYS: usize = 1024;
