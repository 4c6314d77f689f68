//! The wgpu renderer: turns a compiled graph into pixels, headless (PNG) or
//! into a texture the viewer shows. Pipelines are cached by the plan's
//! structure hash; a parameter edit is a uniform/LUT write and never builds a
//! pipeline ([`Renderer::pipeline_builds`] counts builds so tests can prove it).
//! Bind group layouts come from naga's reflection of the compiled module.
//! Never parses graph files.

mod against;
pub use against::HandWritten;
pub mod data;

use crate::compile::{Compiled, Plan};
use crate::diag::Diagnostics;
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
}

/// The wgpu device and queue.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    /// GPU errors no error scope caught; wgpu's default handler would panic,
    /// ours records them and the next frame returns them as an error.
    uncaptured: Arc<std::sync::Mutex<Vec<String>>>,
}

impl Gpu {
    /// Opens the first adapter wgpu offers (a real GPU, or lavapipe).
    pub fn new() -> Result<Gpu, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if std::env::var_os("WGPU_BACKEND").is_none() {
            desc.backends = wgpu::Backends::PRIMARY;
        }
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            compatible_surface: None,
            force_fallback_adapter: false,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("volgraph"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let uncaptured = Arc::new(std::sync::Mutex::new(Vec::new()));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        Ok(Gpu { device, queue, adapter_info, uncaptured })
    }

    /// Wraps a device and queue someone else opened (the viewer: eframe's),
    /// so the viewer draws with the same [`Renderer`] as `render`. Installs
    /// the same uncaptured-error sink as [`Gpu::new`] (replacing the owner's
    /// handler: a wgpu validation error then shows as a frame error instead
    /// of a panic). Needs only the features and limits [`Gpu::new`] asks for.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, adapter_info: wgpu::AdapterInfo) -> Gpu {
        let uncaptured = Arc::new(std::sync::Mutex::new(Vec::new()));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        Gpu { device, queue, adapter_info, uncaptured }
    }

    /// Errors recorded since the last call (see `uncaptured`).
    pub fn take_errors(&self) -> Result<(), RenderError> {
        let errors = self.uncaptured.lock().map(|mut v| std::mem::take(&mut *v)).unwrap_or_default();
        if errors.is_empty() { Ok(()) } else { Err(RenderError::Gpu(errors.join("; "))) }
    }

    /// "llvmpipe (LLVM 15.0.6, 256 bits) / Vulkan", for reports and benchmarks.
    pub fn describe(&self) -> String {
        format!("{} / {:?}", self.adapter_info.name, self.adapter_info.backend)
    }
}

struct CachedPipeline {
    pipeline: wgpu::RenderPipeline,
    layouts: Vec<wgpu::BindGroupLayout>,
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
    /// Per volume slot: the gradient texture bound (precomputed, or a 1×1×1
    /// stand-in while no node asks for precomputed gradients).
    grad_views: Vec<wgpu::TextureView>,
    grad_on: Vec<bool>,
    bind_groups: Vec<wgpu::BindGroup>,
    /// The size the frame uniform was last written for.
    size: [u32; 2],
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
            matches!(g.node(slot.node).and_then(|n| n.params.get("file")), Some(crate::value::Value::Str(f)) if g.resolve_path(f) == v.source)
        })
    }

    /// Compiles `g` and creates everything needed to draw it.
    pub fn prepare(&mut self, g: &SceneGraph, reg: &Registry) -> Result<Prepared, RenderError> {
        let compiled = crate::compile::compile(g, reg).map_err(RenderError::Graph)?;
        let mut volumes = Vec::new();
        for slot in &compiled.plan.volumes {
            volumes.push(self.volumes.get(&g.resolve_path(&slot.file))?);
        }
        let mut vol_textures = Vec::new();
        for v in &volumes {
            vol_textures.push(self.volume_texture(v, 0)?);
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
            size: (160 + 96 * volumes.len().max(1)) as u64,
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
            size: wgpu::Extent3d { width: data::LUT_WIDTH as u32, height: lut_rows, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let lut_view = lut.create_view(&wgpu::TextureViewDescriptor::default());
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
            grad_views: vec![stand_in; n],
            grad_on: vec![false; n],
            bind_groups: Vec::new(),
            size: [0, 0],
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
        for (group, layout) in cached.layouts.iter().enumerate() {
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
        let size = wgpu::Extent3d { width: dims[0] as u32, height: dims[1] as u32, depth_or_array_layers: dims[2] as u32 };
        let tex = self.gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let texel = format.block_copy_size(None).unwrap_or(4);
        self.gpu.queue.write_texture(
            wgpu::TexelCopyTextureInfo { texture: &tex, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            bytes,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(texel * size.width), rows_per_image: Some(size.height) },
            size,
        );
        tex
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
        let grads = data::central_gradients_with(v, |_| {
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
    fn sync_gradients(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry) -> Result<(), RenderError> {
        let mut want = vec![false; p.volumes.len()];
        for c in &p.compiled.plan.chains {
            if let Some(n) = c.gradient_mode {
                let params = data::node_params(g, reg, n).map_err(|d| RenderError::Graph(Diagnostics(vec![d])))?;
                if params.get("gradient") == Some(&crate::value::Typed::U32(1)) {
                    want[c.volume_slot] = true;
                }
            }
        }
        if want == p.grad_on {
            return Ok(());
        }
        for (k, on) in want.iter().enumerate() {
            p.grad_views[k] = if *on {
                let v = p.volumes[k].clone();
                self.gradient_texture(&v).create_view(&wgpu::TextureViewDescriptor::default())
            } else {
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
        let voxels = v.frame_f32(frame);
        let tex = Arc::new(self.texture_3d("volume", v.dims, wgpu::TextureFormat::R32Float, bytemuck::cast_slice(&voxels)));
        self.textures.insert(key, tex.clone());
        Ok(tex)
    }

    /// Writes parameters and LUT rows, and binds precomputed gradients when a
    /// parameter asks for them (no pipeline, no compile).
    pub fn update(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry) -> Result<(), RenderError> {
        self.sync_gradients(p, g, reg)?;
        let params = data::params_bytes(&p.compiled.plan, g, reg).map_err(RenderError::Graph)?;
        self.gpu.queue.write_buffer(&p.params_buf, 0, &params);
        let rows = data::lut_rows(&p.compiled.plan, g, reg).map_err(RenderError::Graph)?;
        for (r, row) in rows.iter().enumerate().take(p.lut_rows as usize) {
            self.gpu.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &p.lut,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: r as u32, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                bytemuck::cast_slice(row),
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(16 * data::LUT_WIDTH as u32), rows_per_image: Some(1) },
                wgpu::Extent3d { width: data::LUT_WIDTH as u32, height: 1, depth_or_array_layers: 1 },
            );
        }
        p.size = [0, 0]; // camera or scene settings may have changed: rewrite the frame uniform
        Ok(())
    }

    fn write_frame(&self, p: &Prepared, g: &SceneGraph, size: [u32; 2]) {
        let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
        let f = data::frame_data(g, &p.compiled.plan, &vols, size);
        self.gpu.queue.write_buffer(&p.frame_buf, 0, &data::frame_bytes(&f));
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
        pass.draw(0..3, 0..1);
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
        let padded = (4 * size[0]).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded as u64 * size[1] as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        self.draw_with(pipeline, p, g, &mut encoder, &view, size);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo { texture: &target, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            wgpu::TexelCopyBufferInfo {
                buffer: &readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(size[1]) },
            },
            extent,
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
        let mut pixels = Vec::with_capacity((4 * size[0] * size[1]) as usize);
        for row in mapped.chunks(padded as usize) {
            pixels.extend_from_slice(&row[..(4 * size[0]) as usize]);
        }
        drop(mapped);
        readback.unmap();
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
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format: TARGET_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL })],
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
    Ok(CachedPipeline { pipeline, layouts })
}
