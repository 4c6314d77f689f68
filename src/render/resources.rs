//! What a prepared graph's volume slots hold on the GPU, and how it gets
//! there: volumes loaded from disk ([`VolumeCache`]), the 3D textures shared
//! between graphs ([`TextureCache`]), one [`SlotResources`] per volume slot,
//! the 3D texture upload and readback helpers, and keeping a slot's textures
//! in step with its derived volume's key, its 4D volume's `time` and the
//! chains' `gradient` parameters — always by rewriting or rebinding
//! textures, never by building a pipeline.

use super::{Fault, Gpu, Prepared, RenderError, Renderer};
use crate::encoding;
use crate::encoding::texels::{REAL_VALUES, TexelFormat};
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::{Volume, VolumeError, level};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Volumes loaded from disk, shared between graphs and frames.
#[derive(Default)]
pub struct VolumeCache {
    volumes: BTreeMap<PathBuf, Arc<Volume>>,
}

impl VolumeCache {
    pub fn get(&mut self, path: &Path) -> Result<Arc<Volume>, VolumeError> {
        if let Some(v) = self.volumes.get(path) {
            return Ok(v.clone());
        }
        let v = Arc::new(crate::volume::load(path)?);
        self.volumes.insert(path.to_path_buf(), v.clone());
        Ok(v)
    }
    /// Holds `v` as the volume at `path`: a graph naming `path` draws it
    /// without reading a file (arrays handed over from Python, the viewer's
    /// loads), and `check` counts the path as present.
    pub fn insert(&mut self, path: PathBuf, v: Arc<Volume>) {
        self.volumes.insert(path, v);
    }
    /// The paths held, as `check::Options::in_memory` takes them.
    pub fn paths(&self) -> std::collections::BTreeSet<PathBuf> {
        self.volumes.keys().cloned().collect()
    }
}

/// A cached texture's volume source, grid and frame.
type TextureKey = (PathBuf, [usize; 3], usize);

/// Coarser levels of cached volumes ([`crate::volume::level`]), each kept
/// while its full volume is the one the [`VolumeCache`] holds.
#[derive(Default)]
pub(super) struct LevelCache {
    levels: BTreeMap<(PathBuf, level::Factor), (Arc<Volume>, Arc<Volume>)>,
}

impl LevelCache {
    /// `full` at `factor` (`full` itself at the full level).
    pub(super) fn get(&mut self, full: &Arc<Volume>, factor: level::Factor) -> Arc<Volume> {
        if factor == level::FULL {
            return full.clone();
        }
        let key = (full.source.clone(), factor);
        if let Some((held, coarse)) = self.levels.get(&key)
            && Arc::ptr_eq(held, full)
        {
            return coarse.clone();
        }
        // A volume replaced in the cache (a reload) drops its old levels.
        self.levels.retain(|(p, _), (held, _)| p != &full.source || Arc::ptr_eq(held, full));
        let coarse = Arc::new(full.at_level(factor));
        self.levels.insert(key, (full.clone(), coarse.clone()));
        coarse
    }
}

/// 3D textures shared by every graph that draws the same volume file, keyed
/// by the volume's source, its grid (a coarser level has a smaller one) and
/// a frame ([`GRADIENTS`]: its first frame's precomputed gradients).
#[derive(Default)]
pub(super) struct TextureCache {
    /// Each texture with its texel decode (see `encoding::texels`).
    textures: BTreeMap<TextureKey, (Arc<wgpu::Texture>, [f32; 2])>,
}

/// Per volume slot, whether a chain's `gradient` parameter asks for precomputed gradients.
pub(super) fn precomputed_wanted(plan: &crate::compile::Plan, g: &SceneGraph, reg: &Registry) -> Result<Vec<bool>, RenderError> {
    let mut want = vec![false; plan.volumes.len()];
    for c in &plan.chains {
        if let Some(n) = c.gradient_mode {
            let params = encoding::node_params(g, reg, n)?;
            if params.get("gradient") == Some(&crate::value::Typed::U32(1)) {
                want[c.volume_slot] = true;
            }
        }
    }
    Ok(want)
}

/// Precomputed gradients: half floats, 8 bytes a voxel instead of 16. A
/// half keeps 11 significant bits, so a gradient's direction is within
/// about 1e-3 rad of the f32 one, far below what shading can show.
pub(super) const GRADIENT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

/// Gradients as `GRADIENT_FORMAT` bytes.
pub(super) fn gradient_texels(grads: &[[f32; 4]]) -> Vec<u8> {
    grads.iter().flatten().flat_map(|x| half::f16::from_f32(*x).to_le_bytes()).collect()
}

/// The wgpu format of a texel format.
pub(super) fn wgpu_format(f: TexelFormat) -> wgpu::TextureFormat {
    match f {
        TexelFormat::R8Unorm => wgpu::TextureFormat::R8Unorm,
        TexelFormat::R16Unorm => wgpu::TextureFormat::R16Unorm,
        TexelFormat::R32Float => wgpu::TextureFormat::R32Float,
    }
}

/// The frame part of a [`TextureCache`] key that stands for the gradients.
const GRADIENTS: usize = usize::MAX;

impl TextureCache {
    /// Frame `frame` of `v` in its narrowest exact texel format, and the
    /// texel decode the shader applies.
    fn volume(&mut self, gpu: &Gpu, v: &Volume, frame: usize) -> Result<(Arc<wgpu::Texture>, [f32; 2]), RenderError> {
        let key = (v.source.clone(), v.dims, frame);
        if let Some(t) = self.textures.get(&key) {
            return Ok(t.clone());
        }
        check_3d_limit(gpu, v)?;
        let texels = encoding::texels::encode(v, frame, gpu.has_r16_unorm());
        let tex = Arc::new(texture_3d(gpu, &format!("volume {}", v.source.display()), v.dims, wgpu_format(texels.format), &texels.bytes)?);
        self.textures.insert(key, (tex.clone(), texels.decode));
        Ok((tex, texels.decode))
    }

    /// The precomputed gradient texture of `v`'s first frame.
    fn gradients(&mut self, gpu: &Gpu, v: &Volume) -> Result<Arc<wgpu::Texture>, RenderError> {
        let key = (v.source.clone(), v.dims, GRADIENTS);
        if let Some((t, _)) = self.textures.get(&key) {
            return Ok(t.clone());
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
        let tex =
            Arc::new(texture_3d(gpu, &format!("gradients of {}", v.source.display()), v.dims, GRADIENT_FORMAT, &gradient_texels(&grads))?);
        self.textures.insert(key, (tex.clone(), REAL_VALUES));
        Ok(tex)
    }
}

/// One volume slot of a [`Prepared`] graph on the GPU.
pub(super) struct SlotResources {
    /// The texture bound. A 3D volume's is shared through the renderer's
    /// [`TextureCache`]; a 4D, derived or mask volume's belongs to this slot,
    /// because it is rewritten in place whenever what it holds changes.
    pub(super) texture: Arc<wgpu::Texture>,
    pub(super) view: wgpu::TextureView,
    /// How its texels map to real values (`encoding::texels`).
    pub(super) decode: [f32; 2],
    /// The (clamped) time a 4D slot's own texture holds; `None` for a 3D volume.
    pub(super) time: Option<f32>,
    pub(super) gradients: Gradients,
    /// What a derived slot's volume was computed from (`None` for a volume
    /// read from its file).
    pub(super) derived_key: Option<crate::crop::Key>,
}

/// A volume slot's gradient binding.
pub(super) struct Gradients {
    /// Whether a precomputed gradient texture is bound.
    pub(super) on: bool,
    /// The gradient texture bound (precomputed, or a 1×1×1 stand-in while no
    /// node asks for precomputed gradients).
    pub(super) view: wgpu::TextureView,
    /// A 4D volume's own precomputed gradient texture and the time it holds,
    /// while one is bound (gradients follow `time` too).
    pub(super) own: Option<(wgpu::Texture, f32)>,
}

impl SlotResources {
    /// A slot bound to `texture` (holding `time`, for a 4D volume) and to the
    /// gradient `stand_in`.
    pub(super) fn new(texture: SlotTexture, derived_key: Option<crate::crop::Key>, stand_in: &wgpu::TextureView) -> SlotResources {
        let SlotTexture { texture, time, decode } = texture;
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        SlotResources { texture, view, decode, time, gradients: Gradients { on: false, view: stand_in.clone(), own: None }, derived_key }
    }
}

/// The texture a slot binds, the time it holds (4D volumes) and its texel decode.
pub(super) struct SlotTexture {
    pub(super) texture: Arc<wgpu::Texture>,
    pub(super) time: Option<f32>,
    pub(super) decode: [f32; 2],
}

impl Renderer {
    /// The volume file at `path` at the level `factor` (`volume::level`):
    /// what a slot of that file draws, and what its derived volume or mask
    /// is made from.
    pub(super) fn volume_at(&mut self, path: &Path, factor: level::Factor) -> Result<Arc<Volume>, VolumeError> {
        let full = self.volumes.get(path)?;
        Ok(self.coarse.get(&full, factor))
    }

    /// The texture for a slot holding `v` at `time`, and the clamped time it
    /// holds for a 4D volume.
    pub(super) fn slot_texture(&mut self, v: &Volume, time: f32, is_mask: bool, is_derived: bool) -> Result<SlotTexture, RenderError> {
        let gpu = &self.gpu;
        if is_mask {
            // A mask: this slot's own texture, written by the pass's compute module.
            check_3d_limit(gpu, v)?;
            let tex = texture_3d_with(
                gpu,
                &format!("mask volume of {}", v.source.display()),
                v.dims,
                wgpu::TextureFormat::R32Float,
                wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
                bytemuck::cast_slice(&v.frame_f32(0)),
            )?;
            Ok(SlotTexture { texture: Arc::new(tex), time: None, decode: REAL_VALUES })
        } else if is_derived {
            // A derived volume: this slot's own texture, rewritten when its key changes.
            check_3d_limit(gpu, v)?;
            let tex = texture_3d(
                gpu,
                &format!("derived volume of {}", v.source.display()),
                v.dims,
                wgpu::TextureFormat::R32Float,
                bytemuck::cast_slice(&v.frame_f32(0)),
            )?;
            Ok(SlotTexture { texture: Arc::new(tex), time: None, decode: REAL_VALUES })
        } else if v.frames > 1 {
            // A 4D volume: this slot's own texture, holding the frame at
            // `time` — real values, since between frames they are blends.
            check_3d_limit(gpu, v)?;
            let t = v.clamp_time(time);
            let voxels = v.time_f32(t);
            let texture = Arc::new(texture_3d(
                gpu,
                &format!("volume {}", v.source.display()),
                v.dims,
                wgpu::TextureFormat::R32Float,
                bytemuck::cast_slice(&voxels),
            )?);
            Ok(SlotTexture { texture, time: Some(t), decode: REAL_VALUES })
        } else {
            // A 3D volume: shared with every graph that draws its file, in its native width.
            let (texture, decode) = self.textures.volume(gpu, v, 0)?;
            Ok(SlotTexture { texture, time: None, decode })
        }
    }

    /// Recomputes every derived volume whose key changed (a curvilinear
    /// crop's depth volume, on the CPU) and rewrites its slot's texture in place.
    pub(super) fn sync_derived(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry, times: &[f32]) -> Result<(), RenderError> {
        let slots = p.compiled.plan.volumes.clone();
        for (k, slot) in slots.iter().enumerate() {
            // A pass's mask is derived on the GPU (`sync_masks`), not here.
            let Some(node) = slot.derived.filter(|n| !crate::mask::is_pass(g, reg, *n)) else { continue };
            let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
            let key = crate::crop::key_for(&p.compiled.plan, g, reg, &vols, node, times[k])?;
            if p.slots[k].derived_key.as_ref() != Some(&key) {
                let source = self.volume_at(&g.resolve_path(&slot.file), p.factors[k])?;
                let v = Arc::new(crate::crop::depth_volume(&source, node, &key));
                write_3d(&self.gpu, &p.slots[k].texture, bytemuck::cast_slice(&v.frame_f32(0)));
                p.volumes[k] = v;
                p.slots[k].derived_key = Some(key);
                p.derived_updates += 1;
            }
        }
        Ok(())
    }

    /// Rewrites a 4D volume's own texture in place when its (clamped) time changed.
    pub(super) fn sync_times(&self, p: &mut Prepared, times: &[f32]) {
        for (k, slot) in p.slots.iter_mut().enumerate() {
            if let Some(held) = &mut slot.time {
                let t = p.volumes[k].clamp_time(times[k]);
                if t != *held {
                    write_3d(&self.gpu, &slot.texture, bytemuck::cast_slice(&p.volumes[k].time_f32(t)));
                    *held = t;
                }
            }
        }
    }

    /// Binds precomputed gradients where a chain's `gradient` parameter asks
    /// for them (a texture upload and new bind groups, never a pipeline).
    /// A 4D volume's precomputed gradients are this slot's own texture,
    /// computed from the frame at `time` and rewritten when it changes.
    pub(super) fn sync_gradients(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry, times: &[f32]) -> Result<(), RenderError> {
        for (k, slot) in p.slots.iter_mut().enumerate() {
            if let Some((tex, held)) = &mut slot.gradients.own {
                let t = p.volumes[k].clamp_time(times[k]);
                if t != *held {
                    write_3d(&self.gpu, tex, &gradient_texels(&encoding::central_gradients_at(&p.volumes[k], t, |_| {})));
                    *held = t;
                }
            }
        }
        let want = precomputed_wanted(&p.compiled.plan, g, reg)?;
        if want == p.precomputed_gradients() {
            return Ok(());
        }
        for (k, on) in want.iter().enumerate() {
            let v = p.volumes[k].clone();
            let gradients = &mut p.slots[k].gradients;
            gradients.view = if *on && v.frames > 1 {
                let own = match gradients.own.take() {
                    Some(own) => own,
                    None => {
                        let t = v.clamp_time(times[k]);
                        let grads = encoding::central_gradients_at(&v, t, |_| {});
                        let label = format!("gradients of {}", v.source.display());
                        (texture_3d(&self.gpu, &label, v.dims, GRADIENT_FORMAT, &gradient_texels(&grads))?, t)
                    }
                };
                let view = own.0.create_view(&wgpu::TextureViewDescriptor::default());
                gradients.own = Some(own);
                view
            } else if *on {
                self.textures.gradients(&self.gpu, &v)?.create_view(&wgpu::TextureViewDescriptor::default())
            } else {
                gradients.own = None;
                stand_in_gradient(&self.gpu)?.create_view(&wgpu::TextureViewDescriptor::default())
            };
            gradients.on = *on;
        }
        p.bind_groups = self.bind_groups(p)?;
        Ok(())
    }
}

/// A 1×1×1 zero gradient, bound where no node asks for precomputed gradients.
pub(super) fn stand_in_gradient(gpu: &Gpu) -> Result<wgpu::Texture, RenderError> {
    texture_3d(gpu, "gradient stand-in", [1, 1, 1], GRADIENT_FORMAT, &[0u8; 8])
}

/// A 3D texture of `dims` texels holding `bytes` (tightly packed, x fastest).
fn texture_3d(gpu: &Gpu, label: &str, dims: [usize; 3], format: wgpu::TextureFormat, bytes: &[u8]) -> Result<wgpu::Texture, RenderError> {
    texture_3d_with(gpu, label, dims, format, wgpu::TextureUsages::empty(), bytes)
}

/// [`texture_3d`] with `extra` usages besides sampling and uploads.
fn texture_3d_with(
    gpu: &Gpu,
    label: &str,
    dims: [usize; 3],
    format: wgpu::TextureFormat,
    extra: wgpu::TextureUsages,
    bytes: &[u8],
) -> Result<wgpu::Texture, RenderError> {
    let size = wgpu::Extent3d { width: dims[0] as u32, height: dims[1] as u32, depth_or_array_layers: dims[2] as u32 };
    // The label names the file: an out-of-memory error says which volume.
    gpu.allocate(label, bytes.len() as u64, Fault::OutOfMemoryOnUpload, || {
        let tex = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST | extra,
            view_formats: &[],
        });
        write_3d(gpu, &tex, bytes);
        tex
    })
}

/// Overwrites all of the 3D texture `tex` with `bytes` (tightly packed, x fastest).
pub(super) fn write_3d(gpu: &Gpu, tex: &wgpu::Texture, bytes: &[u8]) {
    let size = tex.size();
    let texel = tex.format().block_copy_size(None).unwrap_or(4);
    gpu.queue.write_texture(
        wgpu::TexelCopyTextureInfo { texture: tex, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
        bytes,
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(texel * size.width), rows_per_image: Some(size.height) },
        size,
    );
}

/// An error unless `v` fits the GPU's 3D texture limit.
fn check_3d_limit(gpu: &Gpu, v: &Volume) -> Result<(), RenderError> {
    let max = gpu.device.limits().max_texture_dimension_3d as usize;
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

/// Copies all of `tex` (a 2D image, or a 3D one read as `rows` rows of
/// `row_bytes` bytes: height × depth) into a mappable buffer at the end of
/// `encoder`, submits it, waits, and returns the rows without their
/// copy-alignment padding.
pub(super) fn read_texture(
    gpu: &Gpu,
    encoder: wgpu::CommandEncoder,
    tex: &wgpu::Texture,
    row_bytes: u32,
    rows: u32,
    label: &str,
) -> Result<Vec<u8>, RenderError> {
    let mut r = Readback::start(gpu, encoder, tex, row_bytes, rows, label);
    r.finish(gpu, true)?.ok_or_else(|| RenderError::Gpu(format!("{label}: the wait ended unmapped")))
}

/// A texture's copy into a mappable buffer, submitted and being mapped:
/// [`Readback::finish`] takes its rows once the GPU got there, waiting or
/// not (the viewer asks each UI frame instead of blocking one).
pub(super) struct Readback {
    buffer: wgpu::Buffer,
    padded: u32,
    row_bytes: u32,
    mapped: std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
}

impl Readback {
    /// Appends the copy of `tex` (rows of `row_bytes`, height × depth) to
    /// `encoder`, submits it and asks for the buffer's mapping.
    pub(super) fn start(
        gpu: &Gpu,
        mut encoder: wgpu::CommandEncoder,
        tex: &wgpu::Texture,
        row_bytes: u32,
        rows: u32,
        label: &str,
    ) -> Readback {
        let size = tex.size();
        let padded = row_bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: padded as u64 * rows as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo { texture: tex, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(size.height) },
            },
            size,
        );
        gpu.queue.submit([encoder.finish()]);
        let (tx, mapped) = std::sync::mpsc::channel();
        buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        Readback { buffer, padded, row_bytes, mapped }
    }

    /// The rows without their copy-alignment padding once the buffer is
    /// mapped (`wait`: blocks until it is), or `None` while the GPU is not
    /// there yet.
    pub(super) fn finish(&mut self, gpu: &Gpu, wait: bool) -> Result<Option<Vec<u8>>, RenderError> {
        let poll = if wait { wgpu::PollType::Wait { submission_index: None, timeout: None } } else { wgpu::PollType::Poll };
        gpu.device.poll(poll).map_err(|e| RenderError::Gpu(e.to_string()))?;
        let r = if wait {
            self.mapped.recv().map_err(|e| RenderError::Gpu(e.to_string()))?
        } else {
            match self.mapped.try_recv() {
                Ok(r) => r,
                Err(std::sync::mpsc::TryRecvError::Empty) => return Ok(None),
                Err(e) => return Err(RenderError::Gpu(e.to_string())),
            }
        };
        r.map_err(|e| RenderError::Gpu(e.to_string()))?;
        gpu.take_errors()?;
        let slice = self.buffer.slice(..);
        let mapped = slice.get_mapped_range().map_err(|e| RenderError::Gpu(e.to_string()))?;
        let mut out = Vec::with_capacity(mapped.len() / self.padded.max(1) as usize * self.row_bytes as usize);
        for row in mapped.chunks(self.padded as usize) {
            out.extend_from_slice(&row[..self.row_bytes as usize]);
        }
        drop(mapped);
        self.buffer.unmap();
        Ok(Some(out))
    }
}
