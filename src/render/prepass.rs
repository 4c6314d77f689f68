//! Pre-passes: a node's `pre_pass` rendered per pixel into a texture of the
//! frame's size, which the ray caster then reads (bind group 3). Owns their
//! pipelines, their targets ([`PassTargets`], made on the first draw at a
//! size) and recording them ahead of the ray-casting pass.

use super::raycast::{CachedPipeline, fullscreen_pipeline};
use super::{Prepared, RenderError, Renderer};
use crate::compile::Compiled;

/// Format of the textures pre-passes write (a depth and a length per pixel need floats).
const PASS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

/// A prepared graph's pre-pass textures at one image size, and the group-3
/// bind group that shows them to the ray caster. Made on first draw at a size.
pub(super) struct PassTargets {
    size: [u32; 2],
    views: Vec<wgpu::TextureView>,
    bind_group: Option<wgpu::BindGroup>,
}

/// The pre-pass pipelines of `c` (node, pipeline), in plan order, over the
/// ray caster's bind group `layouts`.
pub(super) fn pipelines(
    device: &wgpu::Device,
    c: &Compiled,
    layouts: &[wgpu::BindGroupLayout],
) -> Result<Vec<(u32, wgpu::RenderPipeline)>, RenderError> {
    // A pre-pass reads groups 0–2 only: it must not see the texture it writes.
    let mut prepasses = Vec::new();
    for node in c.plan.passes.iter().filter(|p| p.writes == "texture").filter_map(|p| p.node) {
        let label = format!("volgraph pre-pass {node}");
        prepasses.push((
            node,
            fullscreen_pipeline(device, &layouts[..layouts.len().min(3)], &c.wgsl, &label, &format!("fs_pass{node}"), PASS_FORMAT)?,
        ));
    }
    Ok(prepasses)
}

impl Renderer {
    /// Records `cached`'s pre-passes over `p`'s bind groups into `encoder`,
    /// into targets of `size` pixels; returns the bind group that shows them
    /// to the ray caster (none without pre-passes).
    pub(super) fn record_prepasses(
        &self,
        cached: &CachedPipeline,
        p: &Prepared,
        encoder: &mut wgpu::CommandEncoder,
        size: [u32; 2],
    ) -> Option<wgpu::BindGroup> {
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
        targets.as_ref().and_then(|t| t.bind_group.clone())
    }

    /// For a later band of a frame ([`Renderer::draw_rows`]): the bind group
    /// of the pre-pass textures its first band drew at `size`, or, where
    /// there are none at that size, the pre-passes recorded now.
    pub(super) fn prepass_bind_group(
        &self,
        cached: &CachedPipeline,
        p: &Prepared,
        encoder: &mut wgpu::CommandEncoder,
        size: [u32; 2],
    ) -> Option<wgpu::BindGroup> {
        let drawn = {
            let targets = p.pass_targets.lock().unwrap_or_else(|e| e.into_inner());
            targets.as_ref().filter(|t| t.size == size).map(|t| t.bind_group.clone())
        };
        match drawn {
            Some(bind_group) => bind_group,
            None => self.record_prepasses(cached, p, encoder, size),
        }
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
}
