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

mod against;
mod device;

pub use against::HandWritten;
pub use device::Gpu;

use crate::compile::{Compiled, Plan};
use crate::diag::{Diagnostic, Diagnostics};
use crate::encoding;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::{Volume, VolumeError};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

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
}

/// One diagnostic (a node's parameters, a pass's mask file) is a graph error.
impl From<Diagnostic> for RenderError {
    fn from(d: Diagnostic) -> RenderError {
        RenderError::Graph(Diagnostics(vec![d]))
    }
}

/// Encodes `img` as PNG and writes it atomically (temporary file, then rename).
pub fn save_png(img: &image::RgbaImage, path: &std::path::Path) -> Result<(), RenderError> {
    let fail = |message: String| RenderError::Write { path: path.to_path_buf(), message };
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).map_err(|e| fail(format!("cannot encode PNG: {e}")))?;
    crate::graph::file::write_atomic(path, &bytes).map_err(|e| fail(e.to_string()))
}

struct CachedPipeline {
    pipeline: wgpu::RenderPipeline,
    layouts: Vec<wgpu::BindGroupLayout>,
    /// Pre-passes (node, pipeline), in plan order: each renders its node's
    /// `pre_pass` into a texture the ray caster reads (group 3).
    prepasses: Vec<(u32, wgpu::RenderPipeline)>,
    /// Volume passes, in `plan.volume_passes` order.
    volume_passes: Vec<PassPipelines>,
}

/// A volume pass's two compute pipelines (layouts derived by wgpu from the module).
struct PassPipelines {
    node: u32,
    depth: wgpu::ComputePipeline,
    voxelize: wgpu::ComputePipeline,
}

/// A prepared graph's state for one volume pass: its capture frame and
/// pass uniforms, and the key of the volume its slot's texture holds.
struct MaskState {
    node: u32,
    slot: usize,
    frame_buf: wgpu::Buffer,
    pass_buf: wgpu::Buffer,
    key: Option<String>,
}

/// Format of the textures pre-passes write (a depth and a length per pixel need floats).
const PASS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

/// A prepared graph's pre-pass textures at one image size, and the group-3
/// bind group that shows them to the ray caster. Made on first draw at a size.
struct PassTargets {
    size: [u32; 2],
    views: Vec<wgpu::TextureView>,
    bind_group: Option<wgpu::BindGroup>,
}

/// Volumes loaded from disk, shared between graphs and frames.
#[derive(Default)]
pub struct VolumeCache {
    volumes: BTreeMap<PathBuf, Arc<Volume>>,
}

impl VolumeCache {
    pub fn get(&mut self, path: &std::path::Path) -> Result<Arc<Volume>, VolumeError> {
        if let Some(v) = self.volumes.get(path) {
            return Ok(v.clone());
        }
        let v = Arc::new(crate::volume::load(path)?);
        self.volumes.insert(path.to_path_buf(), v.clone());
        Ok(v)
    }
    pub fn insert(&mut self, path: PathBuf, v: Arc<Volume>) {
        self.volumes.insert(path, v);
    }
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
    vol_views: Vec<wgpu::TextureView>,
    /// Per volume slot: the texture bound. A 3D volume's is shared through the
    /// renderer's cache; a 4D volume's belongs to this slot, because it is
    /// rewritten in place whenever the volume node's `time` changes.
    vol_textures: Vec<Arc<wgpu::Texture>>,
    /// Per volume slot: the (clamped) time a 4D slot's own texture holds;
    /// `None` for a 3D volume.
    vol_times: Vec<Option<f32>>,
    /// Per volume slot: a 4D volume's own precomputed gradient texture and the
    /// time it holds, while one is bound (gradients follow `time` too).
    grad_textures: Vec<Option<(wgpu::Texture, f32)>>,
    /// Per volume slot: the gradient texture bound (precomputed, or a 1×1×1
    /// stand-in while no node asks for precomputed gradients).
    grad_views: Vec<wgpu::TextureView>,
    grad_on: Vec<bool>,
    /// Per volume slot: what a derived slot's volume was computed from
    /// (`None` for a volume read from its file).
    derived_keys: Vec<Option<crate::crop::Key>>,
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
    pass_targets: std::sync::Mutex<Option<PassTargets>>,
}

impl Prepared {
    pub fn plan(&self) -> &Plan {
        &self.compiled.plan
    }
    pub fn structure_hash(&self) -> &str {
        &self.compiled.plan.structure_hash
    }
    /// Per volume slot: whether a precomputed gradient texture is bound.
    pub fn precomputed_gradients(&self) -> &[bool] {
        &self.grad_on
    }
    /// Per volume slot: the time (a frame index, clamped) its texture holds
    /// for a 4D volume; `None` for a 3D volume (always its only frame).
    pub fn volume_times(&self) -> &[Option<f32>] {
        &self.vol_times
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
    /// The 3D texture bound for volume slot `k` (a time change rewrites it in
    /// place, so it stays the same texture).
    pub fn volume_texture(&self, k: usize) -> &wgpu::Texture {
        &self.vol_textures[k]
    }
}

pub struct Renderer {
    pub gpu: Gpu,
    pipelines: BTreeMap<String, CachedPipeline>,
    textures: BTreeMap<(PathBuf, usize), Arc<wgpu::Texture>>,
    pub volumes: VolumeCache,
    builds: u64,
}

impl Renderer {
    pub fn new() -> Result<Renderer, RenderError> {
        Ok(Renderer::with_gpu(Gpu::new()?))
    }

    pub fn with_gpu(gpu: Gpu) -> Renderer {
        Renderer { gpu, pipelines: BTreeMap::new(), textures: BTreeMap::new(), volumes: VolumeCache::default(), builds: 0 }
    }

    /// How many render pipelines have been built so far.
    pub fn pipeline_builds(&self) -> u64 {
        self.builds
    }

    /// Brings `prepared` up to date with `g`: a structure change compiles
    /// (and builds a pipeline unless one for that structure is cached); a
    /// parameter-only change writes uniforms and LUT rows and nothing else.
    pub fn sync(&mut self, prepared: &mut Option<Prepared>, g: &SceneGraph, reg: &Registry) -> Result<(), RenderError> {
        crate::check::check(g, reg).map_err(RenderError::Graph)?;
        let plan = crate::compile::plan::plan(g, reg).map_err(RenderError::Graph)?;
        if let Some(p) = prepared.as_mut()
            && p.compiled.plan == plan
            && self.volumes_match(p, g)
        {
            return self.update(p, g, reg);
        }
        *prepared = Some(self.prepare(g, reg)?);
        Ok(())
    }

    fn volumes_match(&self, p: &Prepared, g: &SceneGraph) -> bool {
        p.compiled.plan.volumes.iter().zip(&p.volumes).all(|(slot, v)| {
            matches!(g.node(slot.node).and_then(|n| n.params.get("file")), Some(crate::value::Value::Str(f)) if match slot.derived {
                Some(node) if g.node(node).is_some_and(|n| n.kind.starts_with("pass.")) => {
                    crate::mask::derived_source(&g.resolve_path(f), &g.node(node).map(|n| n.kind.clone()).unwrap_or_default(), node) == v.source
                }
                Some(node) => crate::crop::derived_source(&g.resolve_path(f), node) == v.source,
                None => g.resolve_path(f) == v.source,
            })
        })
    }

    /// Compiles `g` and creates everything needed to draw it.
    pub fn prepare(&mut self, g: &SceneGraph, reg: &Registry) -> Result<Prepared, RenderError> {
        let compiled = crate::compile::compile(g, reg).map_err(RenderError::Graph)?;
        let mut volumes = Vec::new();
        for slot in &compiled.plan.volumes {
            volumes.push(self.volumes.get(&g.resolve_path(&slot.file))?);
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
        let mut vol_textures = Vec::new();
        let mut vol_times = Vec::new();
        for (k, (v, t)) in volumes.iter().zip(&times).enumerate() {
            if mask_slots[k] {
                // A mask: this slot's own texture, written by the pass's compute module.
                self.check_3d_limit(v)?;
                let tex = self.texture_3d_with(
                    "mask volume",
                    v.dims,
                    wgpu::TextureFormat::R32Float,
                    wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
                    bytemuck::cast_slice(&v.frame_f32(0)),
                );
                vol_textures.push(Arc::new(tex));
                vol_times.push(None);
            } else if derived_keys[k].is_some() {
                // A derived volume: this slot's own texture, rewritten when its key changes.
                self.check_3d_limit(v)?;
                vol_textures.push(Arc::new(self.texture_3d(
                    "derived volume",
                    v.dims,
                    wgpu::TextureFormat::R32Float,
                    bytemuck::cast_slice(&v.frame_f32(0)),
                )));
                vol_times.push(None);
            } else if v.frames > 1 {
                // A 4D volume: this slot's own texture, holding the frame at `time`.
                self.check_3d_limit(v)?;
                let t = v.clamp_time(*t);
                let voxels = v.time_f32(t);
                vol_textures.push(Arc::new(self.texture_3d(
                    "volume",
                    v.dims,
                    wgpu::TextureFormat::R32Float,
                    bytemuck::cast_slice(&voxels),
                )));
                vol_times.push(Some(t));
            } else {
                vol_textures.push(self.volume_texture(v, 0)?);
                vol_times.push(None);
            }
        }
        let device = &self.gpu.device;
        let hash = compiled.plan.structure_hash.clone();
        if !self.pipelines.contains_key(&hash) {
            let built = build_pipeline(device, &compiled)?;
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
        let frame_size = encoding::frame_size(volumes.len());
        let masks: Vec<MaskState> = compiled
            .plan
            .volume_passes
            .iter()
            .map(|vp| MaskState {
                node: vp.node,
                slot: vp.slot,
                frame_buf: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("capture frame"),
                    size: frame_size,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                pass_buf: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("volume pass"),
                    size: 80,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                key: None,
            })
            .collect();
        let vol_views: Vec<wgpu::TextureView> =
            vol_textures.iter().map(|t| t.create_view(&wgpu::TextureViewDescriptor::default())).collect();
        let stand_in = self.stand_in_gradient().create_view(&wgpu::TextureViewDescriptor::default());
        let n = volumes.len();
        let mut p = Prepared {
            compiled,
            volumes,
            frame_buf,
            params_buf,
            lut,
            lut_rows,
            lut_view,
            vol_views,
            vol_textures,
            vol_times,
            grad_textures: (0..n).map(|_| None).collect(),
            grad_views: vec![stand_in; n],
            grad_on: vec![false; n],
            derived_keys,
            derived_updates: 0,
            masks,
            mask_computes: 0,
            mask_loads: 0,
            bind_groups: Vec::new(),
            size: [0, 0],
            pass_targets: std::sync::Mutex::new(None),
        };
        p.bind_groups = self.bind_groups(&p)?;
        self.update(&mut p, g, reg)?;
        Ok(p)
    }

    /// Bind groups for the cached pipeline's layouts, from naga's reflection.
    fn bind_groups(&self, p: &Prepared) -> Result<Vec<wgpu::BindGroup>, RenderError> {
        let compiled = &p.compiled;
        let cached = &self.pipelines[p.structure_hash()];
        let mut bind_groups = Vec::new();
        // Group 3 (pre-pass textures) depends on the image size: made at draw time.
        for (group, layout) in cached.layouts.iter().enumerate().take(3) {
            let mut entries = Vec::new();
            for (handle, var) in compiled.module.global_variables.iter() {
                let Some(b) = &var.binding else { continue };
                if b.group as usize != group || !is_used(compiled, handle) {
                    continue;
                }
                let slot = |prefix: &str, name: &str| -> Result<usize, RenderError> {
                    name[prefix.len()..].parse().map_err(|_| RenderError::Gpu(format!("unexpected binding {name}")))
                };
                let resource = match var.name.as_deref() {
                    Some("frame") => p.frame_buf.as_entire_binding(),
                    Some("params") => p.params_buf.as_entire_binding(),
                    Some("lut_atlas") => wgpu::BindingResource::TextureView(&p.lut_view),
                    Some(name) if name.starts_with("vol") => wgpu::BindingResource::TextureView(&p.vol_views[slot("vol", name)?]),
                    Some(name) if name.starts_with("grad") => wgpu::BindingResource::TextureView(&p.grad_views[slot("grad", name)?]),
                    other => return Err(RenderError::Gpu(format!("unexpected binding {other:?}"))),
                };
                entries.push(wgpu::BindGroupEntry { binding: b.binding, resource });
            }
            bind_groups.push(self.gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("volgraph"),
                layout,
                entries: &entries,
            }));
        }
        Ok(bind_groups)
    }

    fn stand_in_gradient(&self) -> wgpu::Texture {
        self.texture_3d("gradient stand-in", [1, 1, 1], wgpu::TextureFormat::Rgba32Float, &[0u8; 16])
    }

    /// A 3D texture of `dims` texels holding `bytes` (tightly packed, x fastest).
    fn texture_3d(&self, label: &str, dims: [usize; 3], format: wgpu::TextureFormat, bytes: &[u8]) -> wgpu::Texture {
        self.texture_3d_with(label, dims, format, wgpu::TextureUsages::empty(), bytes)
    }

    /// [`Self::texture_3d`] with `extra` usages besides sampling and uploads.
    fn texture_3d_with(
        &self,
        label: &str,
        dims: [usize; 3],
        format: wgpu::TextureFormat,
        extra: wgpu::TextureUsages,
        bytes: &[u8],
    ) -> wgpu::Texture {
        let size = wgpu::Extent3d { width: dims[0] as u32, height: dims[1] as u32, depth_or_array_layers: dims[2] as u32 };
        let tex = self.gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST | extra,
            view_formats: &[],
        });
        self.write_3d(&tex, bytes);
        tex
    }

    /// Overwrites all of the 3D texture `tex` with `bytes` (tightly packed, x fastest).
    fn write_3d(&self, tex: &wgpu::Texture, bytes: &[u8]) {
        let size = tex.size();
        let texel = tex.format().block_copy_size(None).unwrap_or(4);
        self.gpu.queue.write_texture(
            wgpu::TexelCopyTextureInfo { texture: tex, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            bytes,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(texel * size.width), rows_per_image: Some(size.height) },
            size,
        );
    }

    /// The precomputed gradient texture of a volume's first frame (cached).
    fn gradient_texture(&mut self, v: &Volume) -> Arc<wgpu::Texture> {
        let key = (v.source.clone(), usize::MAX);
        if let Some(t) = self.textures.get(&key) {
            return t.clone();
        }
        // Large volumes take a while: show progress on a terminal, stay quiet otherwise.
        let bar = (v.voxel_count() > 4_000_000 && std::io::IsTerminal::is_terminal(&std::io::stderr())).then(|| {
            let pb = indicatif::ProgressBar::new(v.dims[2] as u64);
            pb.set_style(
                indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} slices")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            pb.set_message(format!("gradients of {}", v.source.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()));
            pb
        });
        let grads = encoding::central_gradients_with(v, |_| {
            if let Some(pb) = &bar {
                pb.inc(1);
            }
        });
        if let Some(pb) = bar {
            pb.finish_and_clear();
        }
        let tex = Arc::new(self.texture_3d("gradients", v.dims, wgpu::TextureFormat::Rgba32Float, bytemuck::cast_slice(&grads)));
        self.textures.insert(key, tex.clone());
        tex
    }

    /// Binds precomputed gradients where a chain's `gradient` parameter asks
    /// for them (a texture upload and new bind groups, never a pipeline).
    /// A 4D volume's precomputed gradients are this slot's own texture,
    /// computed from the frame at `time` and rewritten when it changes.
    fn sync_gradients(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry, times: &[f32]) -> Result<(), RenderError> {
        for (k, own) in p.grad_textures.iter_mut().enumerate() {
            if let Some((tex, held)) = own {
                let t = p.volumes[k].clamp_time(times[k]);
                if t != *held {
                    self.write_3d(tex, bytemuck::cast_slice(&encoding::central_gradients_at(&p.volumes[k], t, |_| {})));
                    *held = t;
                }
            }
        }
        let mut want = vec![false; p.volumes.len()];
        for c in &p.compiled.plan.chains {
            if let Some(n) = c.gradient_mode {
                let params = encoding::node_params(g, reg, n)?;
                if params.get("gradient") == Some(&crate::value::Typed::U32(1)) {
                    want[c.volume_slot] = true;
                }
            }
        }
        if want == p.grad_on {
            return Ok(());
        }
        for (k, on) in want.iter().enumerate() {
            let v = p.volumes[k].clone();
            p.grad_views[k] = if *on && v.frames > 1 {
                if p.grad_textures[k].is_none() {
                    let t = v.clamp_time(times[k]);
                    let grads = encoding::central_gradients_at(&v, t, |_| {});
                    p.grad_textures[k] =
                        Some((self.texture_3d("gradients", v.dims, wgpu::TextureFormat::Rgba32Float, bytemuck::cast_slice(&grads)), t));
                }
                p.grad_textures[k].as_ref().map(|(tex, _)| tex.create_view(&wgpu::TextureViewDescriptor::default())).expect("just made")
            } else if *on {
                self.gradient_texture(&v).create_view(&wgpu::TextureViewDescriptor::default())
            } else {
                p.grad_textures[k] = None;
                self.stand_in_gradient().create_view(&wgpu::TextureViewDescriptor::default())
            };
        }
        p.grad_on = want;
        p.bind_groups = self.bind_groups(p)?;
        Ok(())
    }

    fn volume_texture(&mut self, v: &Volume, frame: usize) -> Result<Arc<wgpu::Texture>, RenderError> {
        let key = (v.source.clone(), frame);
        if let Some(t) = self.textures.get(&key) {
            return Ok(t.clone());
        }
        self.check_3d_limit(v)?;
        let voxels = v.frame_f32(frame);
        let tex = Arc::new(self.texture_3d("volume", v.dims, wgpu::TextureFormat::R32Float, bytemuck::cast_slice(&voxels)));
        self.textures.insert(key, tex.clone());
        Ok(tex)
    }

    fn check_3d_limit(&self, v: &Volume) -> Result<(), RenderError> {
        let max = self.gpu.device.limits().max_texture_dimension_3d as usize;
        if v.dims.iter().any(|d| *d > max) {
            return Err(RenderError::Limits(format!(
                "{}: {}×{}×{} voxels exceed this GPU's 3D texture limit of {max} per axis",
                v.source.display(),
                v.dims[0],
                v.dims[1],
                v.dims[2]
            )));
        }
        Ok(())
    }

    /// Writes parameters and LUT rows, binds precomputed gradients when a
    /// parameter asks for them, and rewrites a 4D volume's texture in place
    /// when its `time` changed (no pipeline, no compile, no new texture).
    pub fn update(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry) -> Result<(), RenderError> {
        let times = encoding::volume_times(&p.compiled.plan, g, reg).map_err(RenderError::Graph)?;
        let slots = p.compiled.plan.volumes.clone();
        for (k, slot) in slots.iter().enumerate() {
            let Some(node) = slot.derived else { continue };
            let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
            let key = crate::crop::key_for(&p.compiled.plan, g, reg, &vols, node, times[k])?;
            if p.derived_keys[k].as_ref() != Some(&key) {
                let source = self.volumes.get(&g.resolve_path(&slot.file))?;
                let v = Arc::new(crate::crop::depth_volume(&source, node, &key));
                self.write_3d(&p.vol_textures[k], bytemuck::cast_slice(&v.frame_f32(0)));
                p.volumes[k] = v;
                p.derived_keys[k] = Some(key);
                p.derived_updates += 1;
            }
        }
        for (k, held) in p.vol_times.iter_mut().enumerate() {
            if let Some(held) = held {
                let t = p.volumes[k].clamp_time(times[k]);
                if t != *held {
                    self.write_3d(&p.vol_textures[k], bytemuck::cast_slice(&p.volumes[k].time_f32(t)));
                    *held = t;
                }
            }
        }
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
        p.size = [0, 0]; // camera or scene settings may have changed: rewrite the frame uniform
        // Masks last: their compute modules read the parameters just written.
        self.sync_masks(p, g, reg, &times)?;
        Ok(())
    }

    /// Brings every volume pass's mask whose key changed up to date (loaded
    /// from its `file` or computed, as [`crate::mask::resolve`] decides); its
    /// slot's texture is rewritten in place.
    fn sync_masks(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry, times: &[f32]) -> Result<(), RenderError> {
        for i in 0..p.masks.len() {
            let (node, slot) = (p.masks[i].node, p.masks[i].slot);
            let vp = p.compiled.plan.volume_passes[i].clone();
            let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
            let key = crate::mask::key(&p.compiled.plan, g, reg, &vp, &vols, times)?;
            if p.masks[i].key.as_deref() == Some(key.as_str()) {
                continue;
            }
            // The grid volume as loaded: the mask's `source` derives from its path.
            let grid = self.volumes.get(&g.resolve_path(&p.compiled.plan.volumes[slot].file))?;
            let mut computed = false;
            let resolved: Result<_, RenderError> = crate::mask::resolve(g, node, &grid, &key, || {
                let values = self.compute_mask(p, i, g, reg)?;
                computed = true;
                Ok(values)
            });
            // Counted even when saving it then failed: the GPU did compute it.
            p.mask_computes += u64::from(computed);
            let (mask, origin) = resolved?;
            if origin == crate::mask::Origin::Loaded {
                // A computed mask is in the texture already (the pass writes it there); a loaded one is not.
                self.write_3d(&p.vol_textures[slot], bytemuck::cast_slice(&mask.frame_f32(0)));
                p.mask_loads += 1;
            }
            p.volumes[slot] = Arc::new(mask);
            p.masks[i].key = Some(key);
        }
        Ok(())
    }

    /// Runs volume pass `i` of `p` on the GPU: the depth image from its
    /// capture view, then the voxelization into its slot's texture; returns
    /// the mask read back (x fastest).
    fn compute_mask(&self, p: &Prepared, i: usize, g: &SceneGraph, reg: &Registry) -> Result<Vec<f32>, RenderError> {
        let device = &self.gpu.device;
        let m = &p.masks[i];
        let params = encoding::node_params(g, reg, m.node)?;
        let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
        let frame = crate::mask::capture_frame(g, &params, &vols);
        self.gpu.queue.write_buffer(&m.frame_buf, 0, &encoding::frame_bytes(&frame));
        let mut pass = crate::mask::clip_from_world(&params).to_cols_array().to_vec();
        pass.extend([crate::mask::bias(&params), 0.0, 0.0, 0.0]);
        self.gpu.queue.write_buffer(&m.pass_buf, 0, bytemuck::cast_slice(&pass));
        let [w, h] = frame.size;
        let depth = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("capture depth"),
            size: 4 * w as u64 * h as u64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let tex = &p.vol_textures[m.slot];
        let mask_view = tex.create_view(&wgpu::TextureViewDescriptor::default());
        let cached = &self.pipelines[p.structure_hash()];
        let pipes =
            cached.volume_passes.iter().find(|pp| pp.node == m.node).ok_or_else(|| RenderError::Gpu("volume pass not built".into()))?;
        let compiled =
            p.compiled.passes.iter().find(|c| c.node == m.node).ok_or_else(|| RenderError::Gpu("volume pass not compiled".into()))?;
        let resource = |name: &str| -> Option<wgpu::BindingResource<'_>> {
            Some(match name {
                "frame" => m.frame_buf.as_entire_binding(),
                "params" => p.params_buf.as_entire_binding(),
                "lut_atlas" => wgpu::BindingResource::TextureView(&p.lut_view),
                "vg_depth" => depth.as_entire_binding(),
                "vg_mask" => wgpu::BindingResource::TextureView(&mask_view),
                "vg_pass" => m.pass_buf.as_entire_binding(),
                other => wgpu::BindingResource::TextureView(&p.vol_views[other.strip_prefix("vol")?.parse::<usize>().ok()?]),
            })
        };
        let groups_for = |pipeline: &wgpu::ComputePipeline, entry: &str| -> Result<Vec<wgpu::BindGroup>, RenderError> {
            let ep =
                compiled.module.entry_points.iter().position(|e| e.name == entry).ok_or_else(|| RenderError::Gpu(format!("no {entry}")))?;
            let info = compiled.info.get_entry_point(ep);
            let mut by_group: BTreeMap<u32, Vec<wgpu::BindGroupEntry>> = BTreeMap::new();
            for (handle, var) in compiled.module.global_variables.iter() {
                let Some(b) = &var.binding else { continue };
                if info[handle].is_empty() {
                    continue;
                }
                let name = var.name.clone().unwrap_or_default();
                let r = resource(&name).ok_or_else(|| RenderError::Gpu(format!("unexpected binding {name}")))?;
                by_group.entry(b.group).or_default().push(wgpu::BindGroupEntry { binding: b.binding, resource: r });
            }
            let max = by_group.keys().next_back().copied().unwrap_or(0);
            Ok((0..=max)
                .map(|gi| {
                    device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("volume pass"),
                        layout: &pipeline.get_bind_group_layout(gi),
                        entries: by_group.get(&gi).map_or(&[][..], |v| v.as_slice()),
                    })
                })
                .collect())
        };
        let depth_groups = groups_for(&pipes.depth, "cs_depth")?;
        let voxel_groups = groups_for(&pipes.voxelize, "cs_voxelize")?;
        let size = tex.size();
        let (nx, ny, nz) = (size.width, size.height, size.depth_or_array_layers);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("volume pass") });
        {
            let [dx, dy] = crate::compile::emit::DEPTH_WORKGROUP;
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("capture depth"), timestamp_writes: None });
            cp.set_pipeline(&pipes.depth);
            for (gi, bg) in depth_groups.iter().enumerate() {
                cp.set_bind_group(gi as u32, bg, &[]);
            }
            cp.dispatch_workgroups(w.div_ceil(dx), h.div_ceil(dy), 1);
        }
        {
            let [vx, vy, vz] = crate::compile::emit::VOXEL_WORKGROUP;
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("voxelize"), timestamp_writes: None });
            cp.set_pipeline(&pipes.voxelize);
            for (gi, bg) in voxel_groups.iter().enumerate() {
                cp.set_bind_group(gi as u32, bg, &[]);
            }
            cp.dispatch_workgroups(nx.div_ceil(vx), ny.div_ceil(vy), nz.div_ceil(vz));
        }
        // One row per (y, z) of 4-byte texels: the mask's f32 values, x fastest.
        let bytes = self.read_texture(encoder, tex, 4 * nx, ny * nz, "mask readback")?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Copies all of `tex` (a 2D image, or a 3D one read as `rows` rows of
    /// `row_bytes` bytes: height × depth) into a mappable buffer at the end of
    /// `encoder`, submits it, waits, and returns the rows without their
    /// copy-alignment padding.
    fn read_texture(
        &self,
        mut encoder: wgpu::CommandEncoder,
        tex: &wgpu::Texture,
        row_bytes: u32,
        rows: u32,
        label: &str,
    ) -> Result<Vec<u8>, RenderError> {
        let device = &self.gpu.device;
        let size = tex.size();
        let padded = row_bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: padded as u64 * rows as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo { texture: tex, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            wgpu::TexelCopyBufferInfo {
                buffer: &readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(size.height) },
            },
            size,
        );
        self.gpu.queue.submit([encoder.finish()]);
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device.poll(wgpu::PollType::Wait { submission_index: None, timeout: None }).map_err(|e| RenderError::Gpu(e.to_string()))?;
        rx.recv().map_err(|e| RenderError::Gpu(e.to_string()))?.map_err(|e| RenderError::Gpu(e.to_string()))?;
        self.gpu.take_errors()?;
        let mapped = slice.get_mapped_range().map_err(|e| RenderError::Gpu(e.to_string()))?;
        let mut out = Vec::with_capacity((row_bytes * rows) as usize);
        for row in mapped.chunks(padded as usize) {
            out.extend_from_slice(&row[..row_bytes as usize]);
        }
        drop(mapped);
        readback.unmap();
        Ok(out)
    }

    fn write_frame(&self, p: &Prepared, g: &SceneGraph, size: [u32; 2]) {
        let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
        let f = encoding::frame_data(g, &p.compiled.plan, &vols, size);
        self.gpu.queue.write_buffer(&p.frame_buf, 0, &encoding::frame_bytes(&f));
    }

    /// Records the ray-casting pass into `view` (a TARGET_FORMAT texture of `size`).
    pub fn draw(&self, p: &Prepared, g: &SceneGraph, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView, size: [u32; 2]) {
        self.draw_with(&self.pipelines[p.structure_hash()].pipeline, p, g, encoder, view, size);
    }

    /// The ray-casting pass with any pipeline compatible with `p`'s bind groups.
    fn draw_with(
        &self,
        pipeline: &wgpu::RenderPipeline,
        p: &Prepared,
        g: &SceneGraph,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        size: [u32; 2],
    ) {
        self.write_frame(p, g, size);
        let cached = &self.pipelines[p.structure_hash()];
        let mut targets = p.pass_targets.lock().unwrap_or_else(|e| e.into_inner());
        if !cached.prepasses.is_empty() {
            if targets.as_ref().is_none_or(|t| t.size != size) {
                *targets = Some(self.pass_targets(cached, size));
            }
            let t = targets.as_ref().expect("just made");
            for ((_, prepass), target) in cached.prepasses.iter().zip(&t.views) {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("pre-pass"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: target,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(prepass);
                for (i, bg) in p.bind_groups.iter().enumerate() {
                    pass.set_bind_group(i as u32, bg, &[]);
                }
                pass.draw(0..3, 0..1);
            }
        }
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("raycast"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(pipeline);
        for (i, bg) in p.bind_groups.iter().enumerate() {
            pass.set_bind_group(i as u32, bg, &[]);
        }
        if let Some(bg) = targets.as_ref().and_then(|t| t.bind_group.as_ref()) {
            pass.set_bind_group(3, bg, &[]);
        }
        pass.draw(0..3, 0..1);
    }

    /// Pre-pass textures of `size` pixels and the bind group showing them.
    fn pass_targets(&self, cached: &CachedPipeline, size: [u32; 2]) -> PassTargets {
        let device = &self.gpu.device;
        let views: Vec<wgpu::TextureView> = cached
            .prepasses
            .iter()
            .map(|_| {
                device
                    .create_texture(&wgpu::TextureDescriptor {
                        label: Some("pre-pass target"),
                        size: wgpu::Extent3d { width: size[0].max(1), height: size[1].max(1), depth_or_array_layers: 1 },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format: PASS_FORMAT,
                        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                        view_formats: &[],
                    })
                    .create_view(&wgpu::TextureViewDescriptor::default())
            })
            .collect();
        let bind_group = cached.layouts.get(3).map(|layout| {
            let entries: Vec<wgpu::BindGroupEntry> = views
                .iter()
                .enumerate()
                .map(|(j, v)| wgpu::BindGroupEntry { binding: j as u32, resource: wgpu::BindingResource::TextureView(v) })
                .collect();
            device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("pre-pass textures"), layout, entries: &entries })
        });
        PassTargets { size, views, bind_group }
    }

    /// Renders one frame of `size` pixels and reads it back.
    pub fn render_image(&self, p: &Prepared, g: &SceneGraph, size: [u32; 2]) -> Result<image::RgbaImage, RenderError> {
        self.render_image_with(&self.pipelines[p.structure_hash()].pipeline, p, g, size)
    }

    /// Renders and reads back one frame drawn by `pipeline`.
    fn render_image_with(
        &self,
        pipeline: &wgpu::RenderPipeline,
        p: &Prepared,
        g: &SceneGraph,
        size: [u32; 2],
    ) -> Result<image::RgbaImage, RenderError> {
        let device = &self.gpu.device;
        let max = device.limits().max_texture_dimension_2d;
        if size[0] > max || size[1] > max || size[0] == 0 || size[1] == 0 {
            return Err(RenderError::Limits(format!(
                "an image of {}×{} pixels exceeds this GPU's limit of {max} per side",
                size[0], size[1]
            )));
        }
        let extent = wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 };
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("target"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: TARGET_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = target.create_view(&wgpu::TextureViewDescriptor::default());
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        self.draw_with(pipeline, p, g, &mut encoder, &view, size);
        let pixels = self.read_texture(encoder, &target, 4 * size[0], size[1], "readback")?;
        image::RgbaImage::from_raw(size[0], size[1], pixels).ok_or_else(|| RenderError::Gpu("readback size mismatch".into()))
    }
}

/// A ray-casting render pipeline (entry points `vs_main`, `fs_main`) over
/// `layouts`; shader and pipeline validation errors come back as errors.
fn raycast_pipeline(
    device: &wgpu::Device,
    layouts: &[wgpu::BindGroupLayout],
    wgsl: &str,
    label: &str,
) -> Result<wgpu::RenderPipeline, RenderError> {
    fullscreen_pipeline(device, layouts, wgsl, label, "fs_main", TARGET_FORMAT)
}

/// A pipeline drawing one full-screen triangle with fragment entry `entry`.
fn fullscreen_pipeline(
    device: &wgpu::Device,
    layouts: &[wgpu::BindGroupLayout],
    wgsl: &str,
    label: &str,
    entry: &str,
    format: wgpu::TextureFormat,
) -> Result<wgpu::RenderPipeline, RenderError> {
    let layout_refs: Vec<Option<&wgpu::BindGroupLayout>> = layouts.iter().map(Some).collect();
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &layout_refs,
        immediate_size: 0,
    });
    let module =
        device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(wgsl.into()) });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_main"), compilation_options: Default::default(), buffers: &[] },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
        }),
        multiview_mask: None,
        cache: None,
    });
    match pollster::block_on(scope.pop()) {
        Some(err) => Err(RenderError::Gpu(format!("{label}: {err}"))),
        None => Ok(pipeline),
    }
}

/// Whether the fragment entry point uses a global (naga drops unused
/// bindings from the pipeline layout wgpu derives, so we do the same).
fn is_used(c: &Compiled, handle: naga::Handle<naga::GlobalVariable>) -> bool {
    c.module.entry_points.iter().enumerate().any(|(i, _)| !c.info.get_entry_point(i)[handle].is_empty())
}

/// Builds the pipeline and its bind group layouts from naga's reflection.
fn build_pipeline(device: &wgpu::Device, c: &Compiled) -> Result<CachedPipeline, RenderError> {
    let mut groups: BTreeMap<u32, Vec<wgpu::BindGroupLayoutEntry>> = BTreeMap::new();
    for (handle, var) in c.module.global_variables.iter() {
        let Some(b) = &var.binding else { continue };
        groups.entry(b.group).or_default();
        if !is_used(c, handle) {
            continue;
        }
        let ty = match &c.module.types[var.ty].inner {
            naga::TypeInner::Struct { span, .. } if var.space == naga::AddressSpace::Uniform => wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: std::num::NonZeroU64::new(*span as u64),
            },
            naga::TypeInner::Image { dim, class: naga::ImageClass::Sampled { .. }, .. } => wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension: match dim {
                    naga::ImageDimension::D3 => wgpu::TextureViewDimension::D3,
                    _ => wgpu::TextureViewDimension::D2,
                },
                multisampled: false,
            },
            other => return Err(RenderError::Gpu(format!("unsupported binding type {other:?}"))),
        };
        groups.entry(b.group).or_default().push(wgpu::BindGroupLayoutEntry {
            binding: b.binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty,
            count: None,
        });
    }
    let max_group = groups.keys().next_back().copied().unwrap_or(0);
    let layouts: Vec<wgpu::BindGroupLayout> = (0..=max_group)
        .map(|gi| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("volgraph"),
                entries: groups.get(&gi).map_or(&[][..], |v| v.as_slice()),
            })
        })
        .collect();
    let pipeline = raycast_pipeline(device, &layouts, &c.wgsl, "volgraph raycast")?;
    // A pre-pass reads groups 0–2 only: it must not see the texture it writes.
    let mut prepasses = Vec::new();
    for node in c.plan.passes.iter().filter(|p| p.writes == "texture").filter_map(|p| p.node) {
        let label = format!("volgraph pre-pass {node}");
        prepasses.push((
            node,
            fullscreen_pipeline(device, &layouts[..layouts.len().min(3)], &c.wgsl, &label, &format!("fs_pass{node}"), PASS_FORMAT)?,
        ));
    }
    let mut volume_passes = Vec::new();
    for pass in &c.passes {
        let label = format!("volgraph volume pass {}", pass.node);
        volume_passes.push(PassPipelines {
            node: pass.node,
            depth: compute_pipeline(device, &pass.wgsl, &label, "cs_depth")?,
            voxelize: compute_pipeline(device, &pass.wgsl, &label, "cs_voxelize")?,
        });
    }
    Ok(CachedPipeline { pipeline, layouts, prepasses, volume_passes })
}

/// A compute pipeline for entry `entry` of `wgsl`, its layout derived by
/// wgpu from the bindings the entry point uses.
fn compute_pipeline(device: &wgpu::Device, wgsl: &str, label: &str, entry: &str) -> Result<wgpu::ComputePipeline, RenderError> {
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module =
        device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(wgsl.into()) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: None,
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    match pollster::block_on(scope.pop()) {
        Some(err) => Err(RenderError::Gpu(format!("{label} ({entry}): {err}"))),
        None => Ok(pipeline),
    }
}
