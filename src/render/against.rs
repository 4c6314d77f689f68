//! Rendering a prepared graph with a hand-written shader instead of the
//! composed one, for `volgraph bench` (`VOLGRAPH_BENCH_AGAINST`) and the tests
//! that hold the composed shader to a hand-written reference
//! (benches/avm_case_reference.wgsl). The hand-written shader must declare the
//! same bindings with the same layouts as the generated one (it runs on the
//! [`Prepared`] buffers and bind groups as they are); its pipeline is built
//! once against the cached pipeline's bind group layouts, so frame timings
//! exclude pipeline creation.

use super::{Prepared, RenderError, Renderer, TARGET_FORMAT};
use crate::graph::SceneGraph;

/// A render pipeline from hand-written WGSL, compatible with the bind groups
/// of the [`Prepared`] graph it was built for.
pub struct HandWritten {
    pipeline: wgpu::RenderPipeline,
    structure_hash: String,
}

impl Renderer {
    /// Builds a pipeline from `wgsl` (entry points `vs_main` and `fs_main`)
    /// with the bind group layouts of `p`'s pipeline. Shader and pipeline
    /// validation errors come back as [`RenderError::Gpu`].
    pub fn hand_written(&self, p: &Prepared, wgsl: &str) -> Result<HandWritten, RenderError> {
        let device = &self.gpu.device;
        let cached = self
            .pipelines
            .get(p.structure_hash())
            .ok_or_else(|| RenderError::Gpu(format!("no pipeline cached for structure {}", p.structure_hash())))?;
        let layout_refs: Vec<Option<&wgpu::BindGroupLayout>> = cached.layouts.iter().map(Some).collect();
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("hand-written"),
            bind_group_layouts: &layout_refs,
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("hand-written"),
            source: wgpu::ShaderSource::Wgsl(wgsl.into()),
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("hand-written raycast"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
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
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(format!("hand-written shader: {err}")));
        }
        Ok(HandWritten { pipeline, structure_hash: p.structure_hash().to_string() })
    }

    /// [`Renderer::render_image`] with the hand-written pipeline: same frame
    /// uniform, bind groups, target and readback.
    pub fn render_image_hand_written(
        &self,
        p: &Prepared,
        g: &SceneGraph,
        size: [u32; 2],
        hw: &HandWritten,
    ) -> Result<image::RgbaImage, RenderError> {
        if hw.structure_hash != p.structure_hash() {
            return Err(RenderError::Gpu(format!(
                "hand-written pipeline was built for structure {}, not {}",
                hw.structure_hash,
                p.structure_hash()
            )));
        }
        let device = &self.gpu.device;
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
        self.write_frame(p, g, size);
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("raycast (hand-written)"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&hw.pipeline);
            for (i, bg) in p.bind_groups.iter().enumerate() {
                pass.set_bind_group(i as u32, bg, &[]);
            }
            pass.draw(0..3, 0..1);
        }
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
