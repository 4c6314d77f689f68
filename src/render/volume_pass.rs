//! Volume passes (`pass.*` nodes, see [`crate::mask`]) on the GPU: their two
//! compute pipelines, a prepared graph's state for each ([`MaskState`]),
//! keeping every mask current — only when its key changes, loaded from the
//! node's `file` ([`crate::mask::stored`]) or computed and stored ([`crate::mask::computed`]) — and
//! running one pass ([`Renderer::compute_mask`]).

use super::{Prepared, RenderError, Renderer, resources};
use crate::compile::{Compiled, Plan};
use crate::encoding;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::Volume;
use std::collections::BTreeMap;
use std::sync::Arc;

/// A volume pass's two compute pipelines (layouts derived by wgpu from the module).
pub(super) struct PassPipelines {
    node: u32,
    depth: wgpu::ComputePipeline,
    voxelize: wgpu::ComputePipeline,
}

/// A prepared graph's state for one volume pass: its capture frame and
/// pass uniforms, and the key of the volume its slot's texture holds.
pub(super) struct MaskState {
    node: u32,
    slot: usize,
    frame_buf: wgpu::Buffer,
    pass_buf: wgpu::Buffer,
    key: Option<String>,
    /// A computed mask whose CPU copy is on its way back (deferred readback).
    pending: Option<PendingMask>,
}

impl MaskState {
    pub(super) fn has_pending(&self) -> bool {
        self.pending.is_some()
    }
}

/// A mask the pass wrote into its slot's texture, read back without blocking.
struct PendingMask {
    key: String,
    /// The graph it was computed for: where its `file` is written.
    graph: SceneGraph,
    readback: resources::Readback,
}

/// The compute pipelines of `c`'s volume passes, in `plan.volume_passes` order.
pub(super) fn pipelines(device: &wgpu::Device, c: &Compiled) -> Result<Vec<PassPipelines>, RenderError> {
    let mut volume_passes = Vec::new();
    for pass in &c.passes {
        let label = format!("volgraph volume pass {}", pass.node);
        volume_passes.push(PassPipelines {
            node: pass.node,
            depth: compute_pipeline(device, &pass.wgsl, &label, "cs_depth")?,
            voxelize: compute_pipeline(device, &pass.wgsl, &label, "cs_voxelize")?,
        });
    }
    Ok(volume_passes)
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

/// A state per volume pass of `plan`, no mask made yet; `frame_size` is the
/// frame uniform's size for `plan`'s volume slots.
pub(super) fn mask_states(device: &wgpu::Device, plan: &Plan, frame_size: u64) -> Vec<MaskState> {
    plan.volume_passes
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
            pending: None,
        })
        .collect()
}

impl Renderer {
    /// Brings every volume pass's mask whose key changed up to date (loaded
    /// from its `file` or computed, as [`crate::mask::stored`] decides); its
    /// slot's texture is rewritten in place.
    pub(super) fn sync_masks(&mut self, p: &mut Prepared, g: &SceneGraph, reg: &Registry, times: &[f32]) -> Result<(), RenderError> {
        for i in 0..p.masks.len() {
            let (node, slot) = (p.masks[i].node, p.masks[i].slot);
            let vp = p.compiled.plan.volume_passes[i].clone();
            let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
            let key = crate::mask::key(&p.compiled.plan, g, reg, &vp, &vols, times)?;
            let held = p.masks[i].pending.as_ref().map(|m| m.key.as_str()).or(p.masks[i].key.as_deref());
            if held == Some(key.as_str()) {
                continue;
            }
            // A newer key replaces a readback still on its way (its texture is overwritten too).
            p.masks[i].pending = None;
            // The grid volume as loaded: the mask's `source` derives from its path.
            // At the level the slot is drawn at (`volume::level`): the mask's grid is its slot's.
            let grid = self.volume_at(&g.resolve_path(&p.compiled.plan.volumes[slot].file), p.factors[slot])?;
            if let Some(mask) = crate::mask::stored(g, node, &grid, &key)? {
                // A computed mask is in the texture already (the pass writes it there); a loaded one is not.
                resources::write_3d(&self.gpu, &p.slots[slot].texture, bytemuck::cast_slice(&mask.frame_f32(0)));
                p.mask_loads += 1;
                p.volumes[slot] = Arc::new(mask);
                p.masks[i].key = Some(key);
                continue;
            }
            let readback = self.compute_mask(p, i, g, reg)?;
            p.masks[i].pending = Some(PendingMask { key, graph: g.clone(), readback });
        }
        self.finish_masks(p, !self.defer_mask_readback).map(|_| ())
    }

    /// Takes the CPU copies of computed masks whose readback has arrived
    /// (`wait`: all of them, blocking): each becomes its slot's volume and
    /// is written to its node's `file` when one is set. Returns how many
    /// arrived; [`Prepared::masks_pending`] says how many are still coming.
    pub fn finish_masks(&mut self, p: &mut Prepared, wait: bool) -> Result<usize, RenderError> {
        let mut arrived = 0;
        for i in 0..p.masks.len() {
            let Some(pending) = p.masks[i].pending.as_mut() else { continue };
            let Some(bytes) = pending.readback.finish(&self.gpu, wait)? else { continue };
            let Some(pending) = p.masks[i].pending.take() else { continue };
            let (node, slot) = (p.masks[i].node, p.masks[i].slot);
            // Counted even when saving it then fails: the GPU did compute it.
            p.mask_computes += 1;
            arrived += 1;
            let grid = self.volume_at(&pending.graph.resolve_path(&p.compiled.plan.volumes[slot].file), p.factors[slot])?;
            let mask = crate::mask::computed(&pending.graph, node, &grid, &pending.key, bytemuck::pod_collect_to_vec(&bytes))?;
            p.volumes[slot] = Arc::new(mask);
            p.masks[i].key = Some(pending.key);
        }
        Ok(arrived)
    }

    /// Runs volume pass `i` of `p` on the GPU: the depth image from its
    /// capture view, then the voxelization into its slot's texture; returns
    /// the mask's readback (f32 values, x fastest), started.
    fn compute_mask(&self, p: &Prepared, i: usize, g: &SceneGraph, reg: &Registry) -> Result<resources::Readback, RenderError> {
        let device = &self.gpu.device;
        let m = &p.masks[i];
        let params = encoding::node_params(g, reg, m.node)?;
        let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
        let mut frame = crate::mask::capture_frame(g, &params, &vols);
        p.set_decodes(&mut frame);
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
        let tex = &p.slots[m.slot].texture;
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
                other => wgpu::BindingResource::TextureView(&p.slots[other.strip_prefix("vol")?.parse::<usize>().ok()?].view),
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
        Ok(resources::Readback::start(&self.gpu, encoder, tex, 4 * nx, ny * nz, "mask readback"))
    }
}
