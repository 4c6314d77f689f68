//! The ray caster on the GPU: its render pipeline and bind group layouts,
//! built from naga's reflection of the compiled module ([`CachedPipeline`],
//! cached by the renderer per structure hash), a prepared graph's bind
//! groups, and drawing a frame into a view or reading one back as an image.

use super::prepass;
use super::volume_pass::{self, PassPipelines};
use super::{Prepared, RenderError, Renderer, TARGET_FORMAT, resources};
use crate::compile::Compiled;
use crate::encoding;
use crate::graph::SceneGraph;
use crate::volume::Volume;
use std::collections::BTreeMap;

/// Everything built for one graph structure: the ray caster, the bind group
/// layouts reflected from its module, and its passes' pipelines.
pub(super) struct CachedPipeline {
    pub(super) pipeline: wgpu::RenderPipeline,
    pub(super) layouts: Vec<wgpu::BindGroupLayout>,
    /// Pre-passes (node, pipeline), in plan order: each renders its node's
    /// `pre_pass` into a texture the ray caster reads (group 3).
    pub(super) prepasses: Vec<(u32, wgpu::RenderPipeline)>,
    /// Volume passes, in `plan.volume_passes` order.
    pub(super) volume_passes: Vec<PassPipelines>,
}

/// A ray-casting render pipeline (entry points `vs_main`, `fs_main`) over
/// `layouts`; shader and pipeline validation errors come back as errors.
pub(super) fn raycast_pipeline(
    device: &wgpu::Device,
    layouts: &[wgpu::BindGroupLayout],
    wgsl: &str,
    label: &str,
) -> Result<wgpu::RenderPipeline, RenderError> {
    fullscreen_pipeline(device, layouts, wgsl, label, "fs_main", TARGET_FORMAT)
}

/// A pipeline drawing one full-screen triangle with fragment entry `entry`.
pub(super) fn fullscreen_pipeline(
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
pub(super) fn build_pipeline(device: &wgpu::Device, c: &Compiled) -> Result<CachedPipeline, RenderError> {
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
            naga::TypeInner::Array { .. } if matches!(var.space, naga::AddressSpace::Storage { .. }) => wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: None,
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
    // Said before wgpu refuses the layout, in the user's terms.
    let textures = groups.values().flatten().filter(|e| matches!(e.ty, wgpu::BindingType::Texture { .. })).count() as u32;
    let limit = device.limits().max_sampled_textures_per_shader_stage;
    if textures > limit {
        return Err(RenderError::Limits(format!(
            "the graph's ray-casting shader reads {textures} textures (each volume one, each shaded volume with precomputed \
             gradients a second, the tables and masks the rest); this GPU binds at most {limit} per shader stage: \
             render fewer volumes at once or shade some without precomputed gradients"
        )));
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
    let prepasses = prepass::pipelines(device, c, &layouts)?;
    let volume_passes = volume_pass::pipelines(device, c)?;
    Ok(CachedPipeline { pipeline, layouts, prepasses, volume_passes })
}

impl Renderer {
    /// Bind groups for the cached pipeline's layouts, from naga's reflection.
    pub(super) fn bind_groups(&self, p: &Prepared) -> Result<Vec<wgpu::BindGroup>, RenderError> {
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
                    Some("skip_grid") => match &p.skip {
                        Some(s) => s.buffer.as_entire_binding(),
                        None => return Err(RenderError::Gpu("the shader skips empty space but no skip grid was made".into())),
                    },
                    Some("lut_atlas") => wgpu::BindingResource::TextureView(&p.lut_view),
                    Some(name) if name.starts_with("vol") => wgpu::BindingResource::TextureView(&p.slots[slot("vol", name)?].view),
                    Some(name) if name.starts_with("grad") => {
                        wgpu::BindingResource::TextureView(&p.slots[slot("grad", name)?].gradients.view)
                    }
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

    fn write_frame(&self, p: &Prepared, g: &SceneGraph, size: [u32; 2]) {
        let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
        let mut f = encoding::frame_data(g, &p.compiled.plan, &vols, size);
        p.set_decodes(&mut f);
        self.gpu.queue.write_buffer(&p.frame_buf, 0, &encoding::frame_bytes(&f));
    }

    /// Records the ray-casting pass into `view` (a TARGET_FORMAT texture of `size`).
    pub fn draw(&self, p: &Prepared, g: &SceneGraph, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView, size: [u32; 2]) {
        self.draw_with(&self.pipelines[p.structure_hash()].pipeline, p, g, encoder, view, size, None);
    }

    /// Records the ray-casting pass for rows `rows` of the frame only (a
    /// scissor): the rest of `view` keeps what it holds. The pixels drawn are
    /// exactly those a whole frame has there — each pixel's ray depends on
    /// its own position only — so a frame drawn band by band over several
    /// submissions equals one drawn at once. Pre-passes (which fill their
    /// textures for the whole frame) run with the first band, `rows.start == 0`.
    pub fn draw_rows(
        &self,
        p: &Prepared,
        g: &SceneGraph,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        size: [u32; 2],
        rows: std::ops::Range<u32>,
    ) {
        self.draw_with(&self.pipelines[p.structure_hash()].pipeline, p, g, encoder, view, size, Some(rows));
    }

    /// The ray-casting pass with any pipeline compatible with `p`'s bind
    /// groups, after the pre-passes it reads; `rows`: only those rows.
    #[allow(clippy::too_many_arguments)]
    fn draw_with(
        &self,
        pipeline: &wgpu::RenderPipeline,
        p: &Prepared,
        g: &SceneGraph,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        size: [u32; 2],
        rows: Option<std::ops::Range<u32>>,
    ) {
        self.write_frame(p, g, size);
        let cached = &self.pipelines[p.structure_hash()];
        let first_band = rows.as_ref().is_none_or(|r| r.start == 0);
        let pass_textures =
            if first_band { self.record_prepasses(cached, p, encoder, size) } else { self.prepass_bind_group(cached, p, encoder, size) };
        // A band keeps the rows other bands drew.
        let load = if rows.is_some() { wgpu::LoadOp::Load } else { wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT) };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("raycast"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load, store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(pipeline);
        if let Some(r) = rows {
            let (y0, y1) = (r.start.min(size[1]), r.end.min(size[1]));
            pass.set_scissor_rect(0, y0, size[0], y1.saturating_sub(y0));
        }
        for (i, bg) in p.bind_groups.iter().enumerate() {
            pass.set_bind_group(i as u32, bg, &[]);
        }
        if let Some(bg) = &pass_textures {
            pass.set_bind_group(3, bg, &[]);
        }
        pass.draw(0..3, 0..1);
    }

    /// Renders the graph's view at `size` (`scene.size` for `render`) and
    /// reads it back: one frame, or with `scene.stereo` both eyes (each drawn
    /// by the same pipeline with its own `Frame`) composed side by side or as
    /// an anaglyph.
    pub fn render_view(&self, p: &Prepared, g: &SceneGraph, size: [u32; 2]) -> Result<image::RgbaImage, RenderError> {
        match encoding::stereo::eye_graphs(g, size)? {
            None => self.render_image(p, g, size),
            Some([left, right]) => {
                let l = self.render_image(p, &left, left.scene.size)?;
                let r = self.render_image(p, &right, right.scene.size)?;
                Ok(encoding::stereo::compose(g.scene.stereo.mode, &l, &r))
            }
        }
    }

    /// Renders one frame of `size` pixels and reads it back.
    pub fn render_image(&self, p: &Prepared, g: &SceneGraph, size: [u32; 2]) -> Result<image::RgbaImage, RenderError> {
        self.render_image_with(&self.pipelines[p.structure_hash()].pipeline, p, g, size)
    }

    /// One frame drawn as the viewer refines a still frame: in bands of
    /// `band_rows` rows ([`Renderer::draw_rows`]), each its own submission,
    /// then read back. It equals [`Renderer::render_image`] (tested).
    pub fn render_image_in_bands(
        &self,
        p: &Prepared,
        g: &SceneGraph,
        size: [u32; 2],
        band_rows: u32,
    ) -> Result<image::RgbaImage, RenderError> {
        let device = &self.gpu.device;
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("banded target"),
            size: wgpu::Extent3d { width: size[0].max(1), height: size[1].max(1), depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: TARGET_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = target.create_view(&wgpu::TextureViewDescriptor::default());
        let mut y = 0;
        while y < size[1] {
            let end = (y + band_rows.max(1)).min(size[1]);
            let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("band") });
            self.draw_rows(p, g, &mut encoder, &view, size, y..end);
            self.gpu.queue.submit([encoder.finish()]);
            y = end;
        }
        let encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        let pixels = resources::read_texture(&self.gpu, encoder, &target, 4 * size[0], size[1], "readback");
        self.gpu.check_lost()?;
        image::RgbaImage::from_raw(size[0], size[1], pixels?).ok_or_else(|| RenderError::Gpu("readback size mismatch".into()))
    }

    /// Renders and reads back one frame drawn by `pipeline`.
    pub(super) fn render_image_with(
        &self,
        pipeline: &wgpu::RenderPipeline,
        p: &Prepared,
        g: &SceneGraph,
        size: [u32; 2],
    ) -> Result<image::RgbaImage, RenderError> {
        self.start_image_with(pipeline, p, g, size)?.wait(self)
    }

    /// Draws one frame of `size` pixels and starts reading it back, without
    /// waiting: where a thread must not block (a browser's), ask
    /// [`PendingImage::try_take`] each frame; [`Renderer::render_image`] is
    /// this and [`PendingImage::wait`].
    pub fn start_image(&self, p: &Prepared, g: &SceneGraph, size: [u32; 2]) -> Result<PendingImage, RenderError> {
        self.start_image_with(&self.pipelines[p.structure_hash()].pipeline, p, g, size)
    }

    fn start_image_with(
        &self,
        pipeline: &wgpu::RenderPipeline,
        p: &Prepared,
        g: &SceneGraph,
        size: [u32; 2],
    ) -> Result<PendingImage, RenderError> {
        let device = &self.gpu.device;
        let max = device.limits().max_texture_dimension_2d;
        if size[0] > max || size[1] > max || size[0] == 0 || size[1] == 0 {
            return Err(RenderError::Limits(format!(
                "an image of {}×{} pixels exceeds this GPU's limit of {max} per side",
                size[0], size[1]
            )));
        }
        if self.gpu.take_fault(super::Fault::LoseDevice) {
            // A real loss, as a driver reset would cause: wgpu reports the device lost.
            device.destroy();
        }
        let extent = wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 };
        // The target and its readback copy: 4 bytes a pixel each.
        let what = format!("the {}×{} render target", size[0], size[1]);
        let target = self.gpu.allocate(&what, 8 * size[0] as u64 * size[1] as u64, super::Fault::OutOfMemoryOnRender, || {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("target"),
                size: extent,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: TARGET_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        })?;
        let view = target.create_view(&wgpu::TextureViewDescriptor::default());
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        self.draw_with(pipeline, p, g, &mut encoder, &view, size, None);
        let readback = resources::Readback::start(&self.gpu, encoder, &target, 4 * size[0], size[1], "readback");
        Ok(PendingImage { readback, size })
    }
}

/// A frame drawn and on its way back from the GPU ([`Renderer::start_image`]).
pub struct PendingImage {
    readback: resources::Readback,
    size: [u32; 2],
}

impl PendingImage {
    /// The image once the GPU has delivered it, `None` before; never blocks.
    pub fn try_take(&mut self, r: &Renderer) -> Result<Option<image::RgbaImage>, RenderError> {
        self.take(r, false)
    }

    /// The image, waiting for it (native threads).
    pub fn wait(mut self, r: &Renderer) -> Result<image::RgbaImage, RenderError> {
        self.take(r, true)?.ok_or_else(|| RenderError::Gpu("readback: the wait ended unmapped".into()))
    }

    fn take(&mut self, r: &Renderer, wait: bool) -> Result<Option<image::RgbaImage>, RenderError> {
        let pixels = self.readback.finish(&r.gpu, wait);
        // A loss shows as failed mapping or polling first: say what happened.
        r.gpu.check_lost()?;
        let Some(pixels) = pixels? else { return Ok(None) };
        let [w, h] = self.size;
        image::RgbaImage::from_raw(w, h, pixels).map(Some).ok_or_else(|| RenderError::Gpu("readback size mismatch".into()))
    }
}
