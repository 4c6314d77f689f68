//! The oracle of a volume pass (`pass.*` kinds, `compile::emit::emit_volume_pass`):
//! per pixel of the pass's capture view its kind's depth ([`super::stages::PassDepth`]:
//! `pass/skull_mask.rs` for skull masks), then the generated voxelization —
//! each voxel of the grid is 1 where it lies in front of its pixel's depth
//! by more than the bias (shadow mapping), 0 elsewhere. The same f32
//! arithmetic as the compute module, on the CPU.

use super::error::{ReferenceError, Result};
use super::models::{Model, Modelled, modelled};
use super::params::{NodeCtx, NodeParams};
use super::prelude::{FieldRef, FrameCtx, Grid, Ivs, Ray, T_FAR, ray_box};
use crate::compile::plan::{ExtraSource, Plan};
use crate::encoding;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::Volume;
use glam::{Mat4, Vec2, Vec3, Vec4};
use std::collections::BTreeMap;

/// The volume pass node `node` of `plan` computes (`volumes`: per slot of
/// `plan`, the pass's own slot only for its grid), on its grid.
pub fn volume_pass(g: &SceneGraph, reg: &Registry, plan: &Plan, volumes: &[&Volume], node: u32) -> Result<Volume> {
    let kind = g.node(node).map(|n| n.kind.clone()).unwrap_or_default();
    let not_planned = || ReferenceError::Inputs { node, kind: kind.clone(), message: "not a planned volume pass".into() };
    let vp = plan.volume_passes.iter().find(|v| v.node == node).ok_or_else(not_planned)?;
    let ctx_of = |id: u32| -> Result<NodeCtx> {
        let kind = g.node(id).map(|n| n.kind.clone()).unwrap_or_default();
        Ok(NodeCtx { params: NodeParams { node: id, kind, values: encoding::node_params(g, reg, id)? }, luts: BTreeMap::new() })
    };
    let build = |id: u32| -> Result<(&'static Model, NodeCtx)> {
        match modelled(&g.node(id).map(|n| n.kind.clone()).unwrap_or_default()) {
            Modelled::Present(m) => Ok((m, ctx_of(id)?)),
            Modelled::Missing => Err(ReferenceError::Unmodelled { node: id, kind: g.node(id).map(|n| n.kind.clone()).unwrap_or_default() }),
        }
    };
    let (Model::Pass(build_pass), pass_ctx) = build(node)? else { return Err(not_planned()) };
    let depth_model = build_pass(&pass_ctx)?;
    let p = &pass_ctx.params.values;
    let frame = crate::mask::capture_frame(g, p, volumes);
    let times = encoding::volume_times(plan, g, reg)?;
    let registration = |ts: &[u32]| -> Result<Mat4> {
        let mut m = Mat4::IDENTITY;
        for t in ts {
            let (Model::Transform(b), ctx) = build(*t)? else { return Err(not_planned()) };
            m = b(&ctx)? * m;
        }
        Ok(m)
    };
    // The pass's field inputs, by port name, and the values of their slots.
    let mut fields: BTreeMap<String, FieldRef> = BTreeMap::new();
    let mut grids: BTreeMap<usize, Grid> = BTreeMap::new();
    for e in &vp.extras {
        if let ExtraSource::Field { volume_slot, volume, transforms } = &e.source {
            let d = frame.volumes[*volume_slot].dims;
            let (Model::Volume(b), ctx) = build(*volume)? else { return Err(not_planned()) };
            fields.insert(
                e.port.clone(),
                FieldRef {
                    slot: *volume_slot,
                    m: frame.volumes[*volume_slot].voxel_from_world * registration(transforms)?.inverse(),
                    dims: Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32),
                    nearest: b(&ctx)?.nearest,
                },
            );
            let v = volumes[*volume_slot];
            grids.entry(*volume_slot).or_insert_with(|| Grid {
                dims: [v.dims[0] as i32, v.dims[1] as i32, v.dims[2] as i32],
                values: v.time_f32(times[*volume_slot]),
            });
        }
    }
    let sample = |slot: usize, v: Vec3, nearest: bool| match grids.get(&slot) {
        Some(grid) if nearest => grid.nearest(v),
        Some(grid) => grid.trilinear(v),
        None => 0.0,
    };
    let fctx = FrameCtx { step: frame.step_mm, max_samples: frame.max_samples, forward: frame.forward };

    // Pass 1: one depth per capture pixel.
    let [w, h] = frame.size;
    let mut depth = Vec::with_capacity((w * h) as usize);
    for py in 0..h {
        for px in 0..w {
            let pixel = Vec2::new(px as f32 + 0.5, py as f32 + 0.5);
            let ndc = Vec2::new(pixel.x / w as f32 * 2.0 - 1.0, 1.0 - pixel.y / h as f32 * 2.0);
            let near = frame.world_from_clip * ndc.extend(0.0).extend(1.0);
            let far = frame.world_from_clip * ndc.extend(1.0).extend(1.0);
            let origin = near.truncate() / near.w;
            let dir = (far.truncate() / far.w - origin).normalize();
            let mut ivs = Ivs::default();
            for f in fields.values() {
                let o = (f.m * origin.extend(1.0)).truncate();
                let d = (f.m * dir.extend(0.0)).truncate();
                let (t0, t1) = ray_box(o, d, Vec3::splat(-0.5), f.dims - Vec3::splat(0.5));
                ivs = ivs.union(&Ivs::one(t0.max(0.0), t1));
            }
            let ray = Ray { origin, dir, focal: false };
            let t = depth_model.depth(&ray, &ivs, &fields, &fctx, frame.opacity_unit, &sample)?;
            depth.push(if t < T_FAR { (origin + t * dir - frame.eye).dot(frame.forward) } else { T_FAR });
        }
    }

    // Pass 2: voxelize the grid against the depth image (shadow mapping).
    let grid = volumes[vp.slot];
    let world_from_voxel = (frame.volumes[vp.slot].voxel_from_world * registration(&vp.grid_transforms)?.inverse()).inverse();
    let clip_from_world = crate::mask::clip_from_world(p);
    let bias = crate::mask::bias(p);
    let (wf, hf) = (w as f32, h as f32);
    let [nx, ny, nz] = grid.dims;
    let mut mask = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let world = (world_from_voxel * Vec4::new(i as f32, j as f32, k as f32, 1.0)).truncate();
                let clip = clip_from_world * world.extend(1.0);
                let mut peeled = 0.0;
                if clip.w > 0.0 {
                    let ndc = Vec2::new(clip.x, clip.y) / clip.w;
                    let q = Vec2::new((ndc.x + 1.0) * 0.5 * wf, (1.0 - ndc.y) * 0.5 * hf);
                    if q.x >= 0.0 && q.y >= 0.0 && q.x < wf && q.y < hf {
                        let d = depth[q.y.floor() as usize * w as usize + q.x.floor() as usize];
                        if (world - frame.eye).dot(frame.forward) < d - bias {
                            peeled = 1.0;
                        }
                    }
                }
                mask.push(peeled);
            }
        }
    }
    Ok(crate::mask::mask_volume(grid, &kind, node, mask))
}
