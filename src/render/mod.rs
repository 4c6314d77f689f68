//! The wgpu renderer: turns a compiled graph into pixels, headless (PNG) or
//! into a texture the viewer shows. Pipelines are cached by the plan's
//! structure hash; a parameter edit is a uniform/LUT write (or, for a 4D
//! volume's `time`, a rewrite of that volume's texture) and never builds a
//! pipeline ([`Renderer::pipeline_builds`] counts builds so tests can prove it).
//! A `pass.*` node's volume (a view-independent skull mask, [`crate::mask`])
//! is computed by its compute module before the frame, whenever its key
//! changes — never because the scene camera moved.
//! Bind group layouts come from naga's reflection of the compiled module.
//! Never parses graph files.
//!
//! This module owns the [`Renderer`] and its orchestration (preparing a
//! graph, bringing it up to date) and the [`Prepared`] graph; the GPU itself
//! is in `device`, per-slot textures and their upkeep in `resources`, the
//! ray caster's pipelines and drawing in `raycast`, pre-passes in `prepass`
//! and volume passes (masks) in `volume_pass`.

mod against;
pub mod budget;
mod device;
mod prepass;
mod raycast;
mod resources;
mod skip;
mod volume_pass;

pub use against::HandWritten;
pub use device::{FAULT_ENV, Fault, Gpu, device_descriptor};
pub use raycast::PendingImage;
pub use resources::VolumeCache;
pub use skip::SampleCounts;

use crate::compile::{Compiled, Plan};
use crate::diag::{Diagnostic, Diagnostics};
use crate::encoding;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::{Volume, VolumeError, level};
use raycast::CachedPipeline;
use resources::{SlotResources, TextureCache};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use volume_pass::MaskState;

/// Format of the colour target (straight 8-bit RGBA, not sRGB-encoded:
/// the ray caster's values are written as they are).
pub const TARGET_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The apt line that provides a software Vulkan driver.
pub const LAVAPIPE_HINT: &str = "apt-get install -y mesa-vulkan-drivers libvulkan1";

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no GPU adapter found (wgpu: {0}). On a machine without a GPU install Mesa's software Vulkan driver: {LAVAPIPE_HINT}")]
    NoAdapter(String),
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("{0}")]
    Graph(Diagnostics),
    #[error(transparent)]
    Volume(#[from] VolumeError),
    #[error("GPU error: {0}")]
    Gpu(String),
    #[error("{0}")]
    Limits(String),
    #[error("{}: cannot write: {message}", path.display())]
    Write { path: PathBuf, message: String },
    /// The case needs more GPU memory than the renderer's budget (nothing was allocated).
    #[error("{0}")]
    OverBudget(String),
    /// The GPU could not allocate `what`; what was drawn before stays valid.
    #[error(
        "the GPU ran out of memory allocating {what} ({}); close other GPU programs, render fewer or smaller volumes, or set --gpu-memory to what this GPU can hold",
        budget::mb(*bytes)
    )]
    OutOfMemory { what: String, bytes: u64 },
    /// The GPU device was lost (a driver reset, a removed GPU): nothing drawn
    /// on it can be read back; a new [`Renderer`] opens a new device.
    #[error("the GPU device was lost ({0}); nothing more can be drawn on it")]
    DeviceLost(String),
}

/// One diagnostic (a node's parameters, a pass's mask file) is a graph error.
impl From<Diagnostic> for RenderError {
    fn from(d: Diagnostic) -> RenderError {
        RenderError::Graph(Diagnostics(vec![d]))
    }
}

/// Reads a [`TARGET_FORMAT`] texture back (the viewer's shown frame, for tests).
pub fn read_rgba(gpu: &Gpu, texture: &wgpu::Texture) -> Result<image::RgbaImage, RenderError> {
    let size = texture.size();
    let encoder = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("read rgba") });
    let bytes = resources::read_texture(gpu, encoder, texture, 4 * size.width, size.height, "read rgba")?;
    image::RgbaImage::from_raw(size.width, size.height, bytes).ok_or_else(|| RenderError::Gpu("readback size mismatch".into()))
}

/// Encodes `img` as PNG and writes it atomically (temporary file, then rename).
pub fn save_png(img: &image::RgbaImage, path: &std::path::Path) -> Result<(), RenderError> {
    let fail = |message: String| RenderError::Write { path: path.to_path_buf(), message };
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).map_err(|e| fail(format!("cannot encode PNG: {e}")))?;
    crate::graph::file::write_atomic(path, &bytes).map_err(|e| fail(e.to_string()))
}

/// One volume slot's GPU memory (see [`Prepared::gpu_memory`]).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct SlotMemory {
    /// The volume node of the slot.
    pub node: u32,
    pub file: String,
    pub voxels: u64,
    /// The texture format (`R8Unorm`, `R16Unorm`, `R32Float`).
    pub format: String,
    pub bytes_per_voxel: u32,
    pub texture_bytes: u64,
    /// Precomputed gradients (8 bytes a voxel, half floats), 0 while none are bound.
    pub gradient_bytes: u64,
    /// The level drawn: `[1, 1, 1]` in full, else the per-axis coarsening.
    pub level: level::Factor,
}

/// A graph made ready to draw: its pipeline, buffers, textures, bind groups.
pub struct Prepared {
    pub compiled: Compiled,
    pub volumes: Vec<Arc<Volume>>,
    frame_buf: wgpu::Buffer,
    params_buf: wgpu::Buffer,
    lut: wgpu::Texture,
    lut_rows: u32,
    lut_view: wgpu::TextureView,
    /// Per volume slot: its textures and what they hold.
    slots: Vec<SlotResources>,
    /// How many times a derived volume was recomputed after `prepare`.
    derived_updates: u64,
    /// Volume passes (masks): their state, and how many times a mask was
    /// computed on the GPU or loaded from its file (both counting `prepare`'s).
    masks: Vec<MaskState>,
    mask_computes: u64,
    mask_loads: u64,
    bind_groups: Vec<wgpu::BindGroup>,
    /// The size the frame uniform was last written for.
    size: [u32; 2],
    /// Pre-pass textures (none without pre-passes); drawing needs only `&self`, hence the lock.
    pass_targets: std::sync::Mutex<Option<prepass::PassTargets>>,
    /// Empty-space skipping's grid (plans that skip).
    skip: Option<skip::SkipState>,
    /// The statistics variant's pipeline (`Renderer::sample_counts`), built on first use.
    statistics: std::sync::OnceLock<wgpu::RenderPipeline>,
    /// Per volume slot, the level its file is drawn at (`volume::level`).
    factors: Vec<level::Factor>,
    /// One sentence per file drawn at a coarser level, saying why.
    level_notices: Vec<String>,
}

impl Prepared {
    pub fn plan(&self) -> &Plan {
        &self.compiled.plan
    }
    pub fn structure_hash(&self) -> &str {
        &self.compiled.plan.structure_hash
    }
    /// Per volume slot: whether a precomputed gradient texture is bound.
    pub fn precomputed_gradients(&self) -> Vec<bool> {
        self.slots.iter().map(|s| s.gradients.on).collect()
    }
    /// Per volume slot: the time (a frame index, clamped) its texture holds
    /// for a 4D volume; `None` for a 3D volume (always its only frame).
    pub fn volume_times(&self) -> Vec<Option<f32>> {
        self.slots.iter().map(|s| s.time).collect()
    }
    /// How many times `update` recomputed a derived volume (a curvilinear
    /// crop's depth volume) and rewrote its texture.
    pub fn derived_updates(&self) -> u64 {
        self.derived_updates
    }
    /// How many times a volume pass's mask was computed on the GPU (at
    /// `prepare` and after), and how many times one was loaded from its `file`.
    pub fn mask_computes(&self) -> u64 {
        self.mask_computes
    }
    pub fn mask_loads(&self) -> u64 {
        self.mask_loads
    }
    /// How many chains' skip grids were computed (at prepare, then for each
    /// edit of a chain's table, window or opacity); 0 when the plan does not skip.
    pub fn skip_grid_computes(&self) -> u64 {
        self.skip.as_ref().map_or(0, |s| s.grid_computes)
    }
    /// Computed masks whose CPU copy has not arrived yet (with
    /// [`Renderer::defer_mask_readback`]; their textures are drawn from
    /// already). Their slots' [`Prepared::volumes`] hold the previous mask.
    pub fn masks_pending(&self) -> usize {
        self.masks.iter().filter(|m| m.has_pending()).count()
    }
    /// Per volume slot, the level its file is drawn at: `[1, 1, 1]` for the
    /// full volume, else the per-axis coarsening ([`crate::volume::level`]);
    /// [`Prepared::volumes`] holds the volumes as drawn.
    pub fn levels(&self) -> &[level::Factor] {
        &self.factors
    }
    /// One sentence per volume file drawn at a coarser level, naming its
    /// nodes, the level and why (the texture limit, the budget); empty when
    /// every volume is drawn in full.
    pub fn level_notices(&self) -> &[String] {
        &self.level_notices
    }
    /// What each volume slot holds on the GPU: its texture's bytes per
    /// voxel and size, and its precomputed gradients' (0 while none are bound).
    pub fn gpu_memory(&self) -> Vec<SlotMemory> {
        let bytes = |t: &wgpu::Texture| {
            let s = t.size();
            u64::from(t.format().block_copy_size(None).unwrap_or(4))
                * u64::from(s.width)
                * u64::from(s.height)
                * u64::from(s.depth_or_array_layers)
        };
        self.compiled
            .plan
            .volumes
            .iter()
            .zip(&self.slots)
            .zip(&self.factors)
            .map(|((plan, slot), factor)| {
                let voxels = slot.texture.size();
                let voxels = u64::from(voxels.width) * u64::from(voxels.height) * u64::from(voxels.depth_or_array_layers);
                let gradients =
                    if slot.gradients.on { voxels * u64::from(resources::GRADIENT_FORMAT.block_copy_size(None).unwrap_or(16)) } else { 0 };
                SlotMemory {
                    node: plan.node,
                    file: plan.file.clone(),
                    voxels,
                    format: format!("{:?}", slot.texture.format()),
                    bytes_per_voxel: slot.texture.format().block_copy_size(None).unwrap_or(4),
                    texture_bytes: bytes(&slot.texture),
                    gradient_bytes: gradients,
                    level: *factor,
                }
            })
            .collect()
    }

    /// Gives each volume of `f` the texel decode of the texture its slot binds.
    pub(crate) fn set_decodes(&self, f: &mut encoding::FrameData) {
        for (geom, slot) in f.volumes.iter_mut().zip(&self.slots) {
            geom.decode = slot.decode;
        }
    }

    /// The 3D texture bound for volume slot `k` (a time change rewrites it in
    /// place, so it stays the same texture).
    pub fn volume_texture(&self, k: usize) -> &wgpu::Texture {
        &self.slots[k].texture
    }
}

/// A ray-casting pipeline built away from a renderer (on a worker thread:
/// wgpu devices are shared across threads), for [`Renderer::adopt`].
pub struct BuiltPipeline {
    hash: String,
    cached: CachedPipeline,
}

impl BuiltPipeline {
    /// Builds the pipeline of `compiled` on `device`, touching no renderer:
    /// the costly part of a structural edit (200–300 ms on lavapipe), which
    /// the viewer runs on a worker so that the UI thread only adopts it.
    pub fn build(device: &wgpu::Device, compiled: &Compiled) -> Result<BuiltPipeline, RenderError> {
        Ok(BuiltPipeline { hash: compiled.plan.structure_hash.clone(), cached: raycast::build_pipeline(device, compiled)? })
    }

    /// The structure hash it draws.
    pub fn structure_hash(&self) -> &str {
        &self.hash
    }
}

pub struct Renderer {
    pub gpu: Gpu,
    pipelines: BTreeMap<String, CachedPipeline>,
    /// Of `builds`, those built elsewhere ([`BuiltPipeline`]) and adopted.
    adopted: u64,
    textures: TextureCache,
    pub volumes: VolumeCache,
    /// Coarser levels of the cached volumes, for cases that do not fit.
    coarse: resources::LevelCache,
    brick_ranges: skip::RangeCache,
    builds: u64,
    /// GPU memory a prepared case may need, in bytes (`--gpu-memory`); `None`:
    /// no limit but the device's own (wgpu cannot tell how much it has).
    pub budget: Option<u64>,
    /// A computed mask's CPU copy is read back without blocking: the pass
    /// writes the slot's texture (drawn from at once), and
    /// [`Renderer::finish_masks`] takes the copy a later frame (the viewer);
    /// off, `update` waits for it (`render`, tests).
    pub defer_mask_readback: bool,
}

impl Renderer {
    pub fn new() -> Result<Renderer, RenderError> {
        Ok(Renderer::with_gpu(Gpu::new()?))
    }

    pub fn with_gpu(gpu: Gpu) -> Renderer {
        Renderer {
            gpu,
            pipelines: BTreeMap::new(),
            textures: TextureCache::default(),
            volumes: VolumeCache::default(),
            coarse: resources::LevelCache::default(),
            brick_ranges: skip::RangeCache::default(),
            builds: 0,
            adopted: 0,
            budget: None,
            defer_mask_readback: false,
        }
    }

    /// Whether a pipeline for `structure_hash` is cached (a prepare of that
    /// structure builds none).
    pub fn has_pipeline(&self, structure_hash: &str) -> bool {
        self.pipelines.contains_key(structure_hash)
    }

    /// Takes a pipeline built elsewhere into the cache, so that preparing
    /// its structure builds nothing (counted in [`Renderer::pipeline_builds`]
    /// and [`Renderer::adopted_builds`]). One for a cached structure is dropped.
    pub fn adopt(&mut self, built: BuiltPipeline) {
        if let std::collections::btree_map::Entry::Vacant(e) = self.pipelines.entry(built.hash) {
            e.insert(built.cached);
            self.builds += 1;
            self.adopted += 1;
        }
    }

    /// The structure hashes of the cached pipelines.
    pub fn pipeline_hashes(&self) -> Vec<String> {
        self.pipelines.keys().cloned().collect()
    }

    /// How many of [`Renderer::pipeline_builds`] were built elsewhere and adopted.
    pub fn adopted_builds(&self) -> u64 {
        self.adopted
    }

    /// How many image pipelines (the structure-keyed cache) have been built
    /// so far; the statistics variant `sample_counts` builds is not counted.
    pub fn pipeline_builds(&self) -> u64 {
        self.builds
    }

    /// Brings `prepared` up to date with `g`: a structure change compiles
    /// (and builds a pipeline unless one for that structure is cached); a
    /// parameter-only change writes uniforms and LUT rows and nothing else.
    pub fn sync(&mut self, prepared: &mut Option<Prepared>, g: &SceneGraph, reg: &Registry) -> Result<(), RenderError> {
        crate::check::check_with(g, reg, &self.check_options()).map_err(RenderError::Graph)?;
        let plan = crate::compile::plan::plan(g, reg).map_err(RenderError::Graph)?;
        if let Some(p) = prepared.as_mut()
            && p.compiled.plan == plan
            && self.volumes_match(p, g, reg)
        {
            return self.update(p, g, reg);
        }
        *prepared = Some(self.prepare(g, reg)?);
        Ok(())
    }

    /// Volumes held in the cache count as present files.
    fn check_options(&self) -> crate::check::Options {
        crate::check::Options { no_data: false, in_memory: self.volumes.paths() }
    }

    fn volumes_match(&self, p: &Prepared, g: &SceneGraph, reg: &Registry) -> bool {
        p.compiled.plan.volumes.iter().zip(&p.volumes).all(|(slot, v)| {
            matches!(g.node(slot.node).and_then(|n| n.params.get("file")), Some(crate::value::Value::Str(f)) if match slot.derived {
                Some(node) if crate::mask::is_pass(g, reg, node) => {
                    crate::mask::derived_source(&g.resolve_path(f), &g.node(node).map(|n| n.kind.clone()).unwrap_or_default(), node) == v.source
                }
                Some(node) => crate::crop::derived_source(&g.resolve_path(f), node) == v.source,
                None => g.resolve_path(f) == v.source,
            })
        })
    }

    /// Compiles `g` and creates everything needed to draw it.
    pub fn prepare(&mut self, g: &SceneGraph, reg: &Registry) -> Result<Prepared, RenderError> {
        let compiled = crate::compile::compile_with(g, reg, &self.check_options()).map_err(RenderError::Graph)?;
        let mut volumes = Vec::new();
        for slot in &compiled.plan.volumes {
            volumes.push(self.volumes.get(&g.resolve_path(&slot.file))?);
        }
        // The level each file is drawn at: the full one unless an axis is
        // over the device's 3D texture limit or the case over the budget;
        // refused (before anything is allocated) when even the coarsest
        // levels cannot fit.
        let max_dim = self.gpu.device.limits().max_texture_dimension_3d as usize;
        let levels = budget::choose_levels(&compiled.plan, g, reg, &volumes, self.gpu.has_r16_unorm(), self.budget, max_dim)?;
        let factors: Vec<level::Factor> = volumes.iter().map(|v| levels[&v.source].factor).collect();
        let level_notices: Vec<String> = levels.values().filter_map(|l| l.notice.clone()).collect();
        for (v, factor) in volumes.iter_mut().zip(&factors) {
            *v = self.coarse.get(v, *factor);
        }
        let times = encoding::volume_times(&compiled.plan, g, reg).map_err(RenderError::Graph)?;
        // Derived slots (a curvilinear crop's depth volume): computed here, on
        // the CPU, from the slot's source volume.
        let mut derived_keys = vec![None; volumes.len()];
        let mut mask_slots = vec![false; volumes.len()];
        for (k, slot) in compiled.plan.volumes.iter().enumerate() {
            if let Some(node) = slot.derived.filter(|n| crate::mask::is_pass(g, reg, *n)) {
                // A pass's mask: zeros on its grid until `update` computes (or loads) it.
                let kind = g.node(node).map(|n| n.kind.clone()).unwrap_or_default();
                volumes[k] = Arc::new(crate::mask::mask_volume(&volumes[k], &kind, node, vec![0.0; volumes[k].voxel_count()]));
                mask_slots[k] = true;
            } else if let Some(node) = slot.derived {
                let vols: Vec<&Volume> = volumes.iter().map(|v| v.as_ref()).collect();
                let key = crate::crop::key_for(&compiled.plan, g, reg, &vols, node, times[k])?;
                volumes[k] = Arc::new(crate::crop::depth_volume(&volumes[k], node, &key));
                derived_keys[k] = Some(key);
            }
        }
        let mut slot_textures = Vec::new();
        for (k, (v, t)) in volumes.iter().zip(&times).enumerate() {
            slot_textures.push(self.slot_texture(v, *t, mask_slots[k], derived_keys[k].is_some())?);
        }
        let device = &self.gpu.device;
        let hash = compiled.plan.structure_hash.clone();
        if !self.pipelines.contains_key(&hash) {
            let built = raycast::build_pipeline(device, &compiled)?;
            self.builds += 1;
            self.pipelines.insert(hash.clone(), built);
        }
        let frame_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame"),
            size: encoding::frame_size(volumes.len()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let params_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("params"),
            size: compiled.plan.uniform.size,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let lut_rows = compiled.plan.lut_atlas_rows();
        let lut = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("lut atlas"),
            size: wgpu::Extent3d { width: encoding::LUT_WIDTH as u32, height: lut_rows, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let lut_view = lut.create_view(&wgpu::TextureViewDescriptor::default());
        let masks = volume_pass::mask_states(device, &compiled.plan, encoding::frame_size(volumes.len()));
        let skip = compiled.plan.skip.then(|| skip::SkipState::new(device, &compiled.plan, &volumes));
        let stand_in = resources::stand_in_gradient(&self.gpu)?.create_view(&wgpu::TextureViewDescriptor::default());
        let slots = slot_textures
            .into_iter()
            .zip(derived_keys)
            .map(|(texture, derived_key)| SlotResources::new(texture, derived_key, &stand_in))
            .collect();
        let mut p = Prepared {
            compiled,
            volumes,
            frame_buf,
            params_buf,
            lut,
            lut_rows,
            lut_view,
            slots,
            derived_updates: 0,
            masks,
            mask_computes: 0,
            mask_loads: 0,
            bind_groups: Vec::new(),
            size: [0, 0],
            pass_targets: std::sync::Mutex::new(None),
            skip,
            statistics: std::sync::OnceLock::new(),
            factors,
            level_notices,
        };
        p.bind_groups = self.bind_groups(&p)?;
        self.update(&mut p, g, reg)?;
        Ok(p)
    }

    /// Writes parameters and LUT rows, binds precomputed gradients when a
    /// parameter asks for them, and rewrites a 4D volume's texture in place
    /// when its `time` changed (no pipeline, no compile, no new texture).
    pub fn update(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry) -> Result<(), RenderError> {
        let times = encoding::volume_times(&p.compiled.plan, g, reg).map_err(RenderError::Graph)?;
        self.sync_derived(p, g, reg, &times)?;
        self.sync_times(p, &times);
        self.sync_gradients(p, g, reg, &times)?;
        let params = encoding::params_bytes(&p.compiled.plan, g, reg).map_err(RenderError::Graph)?;
        self.gpu.queue.write_buffer(&p.params_buf, 0, &params);
        let rows = encoding::lut_rows(&p.compiled.plan, g, reg).map_err(RenderError::Graph)?;
        for (r, row) in rows.iter().enumerate().take(p.lut_rows as usize) {
            self.gpu.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &p.lut,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: r as u32, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                bytemuck::cast_slice(row),
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(16 * encoding::LUT_WIDTH as u32), rows_per_image: Some(1) },
                wgpu::Extent3d { width: encoding::LUT_WIDTH as u32, height: 1, depth_or_array_layers: 1 },
            );
        }
        self.sync_skip(p, g, reg, &times, &rows)?;
        p.size = [0, 0]; // camera or scene settings may have changed: rewrite the frame uniform
        // Masks last: their compute modules read the parameters just written.
        self.sync_masks(p, g, reg, &times)?;
        Ok(())
    }
}
