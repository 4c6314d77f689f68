//! The oracle's model of a volume pass: `nodes/pass/skull_mask.wgsl`'s depth
//! image (skull peeling's state machine from [`super::peeling`], shared with
//! the composite) and the generated voxelization of
//! `compile::emit::emit_volume_pass` — the same f32 arithmetic, on the CPU.

use super::cutting::{self, FieldRef, Ivs};
use super::peeling::SkullPeeling;
use super::{Grid, transform_matrix};
use crate::compile::plan::{ExtraSource, Plan};
use crate::encoding;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::volume::Volume;
use glam::{Mat4, Vec2, Vec3, Vec4};
use std::collections::BTreeMap;

/// The kinds of volume pass the oracle models.
pub const PASS_KINDS: &[&str] = &["pass.skull_mask"];

/// The volume pass node `node` of `plan` computes (`volumes`: per slot of
/// `plan`, the pass's own slot only for its grid), on its grid.
pub fn volume_pass(g: &SceneGraph, reg: &Registry, plan: &Plan, volumes: &[&Volume], node: u32) -> Result<Volume, String> {
    let vp = plan.volume_passes.iter().find(|v| v.node == node).ok_or(format!("node {node} is not a planned volume pass"))?;
    let kind = g.node(node).map(|n| n.kind.clone()).unwrap_or_default();
    if !PASS_KINDS.contains(&kind.as_str()) {
        return Err(format!("the reference does not model `{kind}`"));
    }
    let params = |id: u32| encoding::node_params(g, reg, id).map_err(|d| d.to_string());
    let p = params(node)?;
    let frame = crate::mask::capture_frame(g, &p, volumes);
    let times = encoding::volume_times(plan, g, reg).map_err(|d| d.to_string())?;
    let registration = |ts: &[u32]| -> Result<Mat4, String> {
        let mut m = Mat4::IDENTITY;
        for t in ts {
            m = transform_matrix(&params(*t)?) * m;
        }
        Ok(m)
    };
    // The pass's field inputs, by port name, and the values of their slots.
    let mut fields: BTreeMap<String, FieldRef> = BTreeMap::new();
    let mut values: BTreeMap<usize, Vec<f32>> = BTreeMap::new();
    for e in &vp.extras {
        if let ExtraSource::Field { volume_slot, volume, transforms } = &e.source {
            let d = frame.volumes[*volume_slot].dims;
            fields.insert(
                e.port.clone(),
                FieldRef {
                    slot: *volume_slot,
                    m: frame.volumes[*volume_slot].voxel_from_world * registration(transforms)?.inverse(),
                    dims: Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32),
                    nearest: super::u(&params(*volume)?, "interpolation") == 1,
                },
            );
            values.entry(*volume_slot).or_insert_with(|| volumes[*volume_slot].time_f32(times[*volume_slot]));
        }
    }
    let grids: BTreeMap<usize, Grid> = values
        .iter()
        .map(|(k, v)| {
            let d = volumes[*k].dims;
            (*k, Grid { dims: [d[0] as i32, d[1] as i32, d[2] as i32], values: v })
        })
        .collect();
    let sample = |slot: usize, v: Vec3, nearest: bool| match grids.get(&slot) {
        Some(grid) if nearest => grid.nearest(v),
        Some(grid) => grid.trilinear(v),
        None => 0.0,
    };
    let (Some(bone), Some(mr)) = (fields.get("bone"), fields.get("mr")) else {
        return Err("pass.skull_mask needs its bone and mr inputs".into());
    };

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
                let (t0, t1) = cutting::ray_box(o, d, Vec3::splat(-0.5), f.dims - Vec3::splat(0.5));
                ivs = ivs.union(&Ivs::one(t0.max(0.0), t1));
            }
            let t = skull_depth(&p, origin, dir, &ivs, bone, mr, &sample, frame.step_mm, frame.opacity_unit, frame.max_samples);
            depth.push(if t < cutting::T_FAR { (origin + t * dir - frame.eye).dot(frame.forward) } else { cutting::T_FAR });
        }
    }

    // Pass 2: voxelize the grid against the depth image (shadow mapping).
    let grid = volumes[vp.slot];
    let world_from_voxel = (frame.volumes[vp.slot].voxel_from_world * registration(&vp.grid_transforms)?.inverse()).inverse();
    let clip_from_world = crate::mask::clip_from_world(&p);
    let bias = crate::mask::bias(&p);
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

/// `pass_depth` of `pass.skull_mask`: the ray parameter of the first tissue
/// sample skull peeling keeps along origin + t·dir, `T_FAR` when none.
#[allow(clippy::too_many_arguments)]
fn skull_depth(
    p: &super::Params,
    origin: Vec3,
    dir: Vec3,
    ivs: &Ivs,
    bone: &FieldRef,
    mr: &FieldRef,
    sample: cutting::Sampler,
    step: f32,
    unit: f32,
    budget: u32,
) -> f32 {
    let mut st = SkullPeeling::new(p);
    let tissue = super::f(p, "tissue");
    let mut first = cutting::T_FAR;
    let mut index = 0u32;
    for &(a, b) in &ivs.0 {
        let mut k = 0u32;
        loop {
            let t = a + (k as f32 + 0.5) * step;
            if t > b || index >= budget {
                break;
            }
            let pos = origin + t * dir;
            let c = Vec4::new(1.0, 1.0, 1.0, if cutting::field_value(mr, pos, sample) >= tissue { 1.0 } else { 0.0 });
            let before = st.alpha();
            st.peel(c, index, cutting::field_value(bone, pos, sample), step, unit);
            if st.alpha() <= 0.0 {
                first = cutting::T_FAR;
            } else if before <= 0.0 {
                first = t;
            }
            // Behind the peel, past T₂: nothing later resets it.
            if st.alpha() > 0.0 && st.settled(index, step) {
                return first;
            }
            k += 1;
            index += 1;
        }
    }
    if st.alpha() > 0.0 { first } else { cutting::T_FAR }
}
