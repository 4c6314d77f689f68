//! The plain data a frame needs, computed on the CPU from the graph, the
//! plan and the loaded volumes: camera matrices, sampling settings, volume
//! geometry (the `Frame` uniform), every node's parameters packed by the
//! plan's layout (the `Params` uniform), and the transfer-function atlas.
//! The GPU renderer uploads it; the CPU reference ray caster reads it
//! directly, so both see exactly the same numbers.

use crate::compile::plan::{FieldSource, Plan};
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::graph::{Camera, Projection, Scene, SceneGraph, StepUnit};
use crate::registry::{Registry, presets};
use crate::value::Typed;
use crate::volume::Volume;
use glam::{DVec4, Mat4, Vec2, Vec3, Vec4};
use std::collections::BTreeMap;

/// Width of each transfer-function row in the atlas (texels).
pub const LUT_WIDTH: usize = 256;
/// Rows of a 2D transfer function (gradient-magnitude steps).
pub const LUT2D_ROWS: usize = 64;

/// Rasterizes 2D boxes: texel (i, j) sits at x = i/(W−1), g = j/(ROWS−1);
/// each box covers its rectangle with a one-texel linear edge, and where
/// boxes overlap the most opaque wins.
pub fn rasterize_2d(boxes: &[crate::value::TfBox]) -> Vec<Vec<[f32; 4]>> {
    let edge_x = 1.0 / (LUT_WIDTH - 1) as f32;
    let edge_g = 1.0 / (LUT2D_ROWS - 1) as f32;
    (0..LUT2D_ROWS)
        .map(|j| {
            let g = j as f32 * edge_g;
            (0..LUT_WIDTH)
                .map(|i| {
                    let x = i as f32 * edge_x;
                    let mut best = [0.0f32; 4];
                    for b in boxes {
                        let cover = |v: f32, lo: f32, hi: f32, e: f32| ((v - lo) / e + 1.0).min((hi - v) / e + 1.0).clamp(0.0, 1.0);
                        let w = cover(x, b.x[0], b.x[1], edge_x) * cover(g, b.g[0], b.g[1], edge_g);
                        let a = b.rgba[3] * w;
                        if a > best[3] {
                            best = [b.rgba[0], b.rgba[1], b.rgba[2], a];
                        }
                    }
                    best
                })
                .collect()
        })
        .collect()
}
/// Hard cap on samples per ray: a guard against hangs, far above any real ray.
pub const MAX_SAMPLES_CAP: u32 = 1 << 20;

#[derive(Debug, Clone, PartialEq)]
pub struct VolumeGeom {
    pub voxel_from_world: Mat4,
    pub dims: [u32; 3],
    pub frames: u32,
    pub range: (f32, f32),
}

/// Everything in the `Frame` uniform.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameData {
    pub world_from_clip: Mat4,
    /// Inverse of projection × the view's rotation: clip space to world
    /// offsets from the eye. Rays are unprojected with it (see [`camera_ray`]).
    pub eye_from_clip: Mat4,
    pub eye: Vec3,
    pub orthographic: bool,
    pub forward: Vec3,
    pub light: Vec3,
    pub size: [u32; 2],
    pub background: [f32; 4],
    pub step_mm: f32,
    pub opacity_unit: f32,
    pub max_samples: u32,
    pub volumes: Vec<VolumeGeom>,
}

/// Central differences at every voxel centre of frame 0 (voxel-index units,
/// edges clamped as the shader's fetches are), as RGBA with a = 0.
pub fn central_gradients(v: &Volume) -> Vec<[f32; 4]> {
    central_gradients_with(v, |_| {})
}

/// [`central_gradients`], calling `slice_done(k)` after each z slice (for progress).
pub fn central_gradients_with(v: &Volume, slice_done: impl FnMut(usize)) -> Vec<[f32; 4]> {
    gradients_of(&v.frame_f32(0), v.dims, slice_done)
}

/// [`central_gradients`] of the volume at continuous time `t` (see
/// [`Volume::time_f32`]): what a 4D volume's precomputed gradients hold.
pub fn central_gradients_at(v: &Volume, t: f32, slice_done: impl FnMut(usize)) -> Vec<[f32; 4]> {
    gradients_of(&v.time_f32(t), v.dims, slice_done)
}

/// Per volume slot of `plan`: its volume node's `time` parameter as written
/// (not yet clamped to the file's frames; see [`Volume::clamp_time`]).
pub fn volume_times(plan: &Plan, g: &SceneGraph, reg: &Registry) -> Result<Vec<f32>, Diagnostics> {
    let mut d = Diagnostics::default();
    let mut out = Vec::with_capacity(plan.volumes.len());
    for slot in &plan.volumes {
        match node_params(g, reg, slot.node) {
            Ok(p) => out.push(match p.get("time") {
                Some(Typed::Floats(x)) => x[0],
                _ => 0.0,
            }),
            Err(e) => d.push(e),
        }
    }
    if d.is_empty() { Ok(out) } else { Err(d) }
}

fn gradients_of(vals: &[f32], dims: [usize; 3], mut slice_done: impl FnMut(usize)) -> Vec<[f32; 4]> {
    let [nx, ny, nz] = dims;
    let at = |i: usize, j: usize, k: usize| vals[i + nx * (j + ny * k)];
    let mut out = Vec::with_capacity(vals.len());
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let d = |a: f32, b: f32| 0.5 * (a - b);
                out.push([
                    d(at((i + 1).min(nx - 1), j, k), at(i.saturating_sub(1), j, k)),
                    d(at(i, (j + 1).min(ny - 1), k), at(i, j.saturating_sub(1), k)),
                    d(at(i, j, (k + 1).min(nz - 1)), at(i, j, k.saturating_sub(1))),
                    0.0,
                ]);
            }
        }
        slice_done(k);
    }
    out
}

/// Camera matrices, sampling distance and volume geometry for one frame.
pub fn frame_data(g: &SceneGraph, plan: &Plan, volumes: &[&Volume], size: [u32; 2]) -> FrameData {
    let _ = plan;
    frame_data_with(&g.camera, &g.scene, volumes, size)
}

/// A camera's matrices for an image of a given size.
pub struct CameraMatrices {
    /// The view-projection, clip ← world.
    pub clip_from_world: Mat4,
    /// The unit viewing direction.
    pub forward: Vec3,
    pub world_from_clip: Mat4,
    /// Eye-centred world offsets ← clip: the inverse of projection × the
    /// view's rotation (no translation), for rays as offsets from the eye.
    pub eye_from_clip: Mat4,
}

/// The matrices of `cam` for an image of `size`.
pub fn camera_matrices(cam: &Camera, size: [u32; 2]) -> CameraMatrices {
    let eye = Vec3::from(cam.eye);
    let target = Vec3::from(cam.target);
    let mut forward = (target - eye).normalize_or_zero();
    if forward == Vec3::ZERO {
        forward = Vec3::Y;
    }
    let mut up = Vec3::from(cam.up).normalize_or_zero();
    if up.cross(forward).length_squared() < 1e-8 {
        // Up parallel to the view: pick any perpendicular so the matrix exists.
        up = if forward.z.abs() < 0.9 { Vec3::Z } else { Vec3::Y };
    }
    let view = Mat4::look_to_rh(eye, forward, up);
    let aspect = size[0] as f32 / size[1].max(1) as f32;
    let proj = match cam.projection {
        Projection::Perspective => Mat4::perspective_rh(cam.fov_y.to_radians(), aspect, 1.0, 10_000.0),
        Projection::Orthographic => {
            let hh = cam.ortho_height * 0.5;
            let hw = cam.ortho_width.map_or(hh * aspect, |w| w * 0.5);
            Mat4::orthographic_rh(-hw, hw, -hh, hh, -1000.0, 10_000.0)
        }
    };
    let clip_from_world = proj * view;
    // Rays are unprojected as offsets from the eye (see `camera_ray`): the
    // inverse of projection × the view's rotation alone.
    let eye_from_clip = (proj * Mat4::look_to_rh(Vec3::ZERO, forward, up)).inverse();
    CameraMatrices { clip_from_world, forward, world_from_clip: clip_from_world.inverse(), eye_from_clip }
}

/// [`frame_data`] for any camera and scene settings (a pass's capture view).
pub fn frame_data_with(cam: &Camera, scene: &Scene, volumes: &[&Volume], size: [u32; 2]) -> FrameData {
    let eye = Vec3::from(cam.eye);
    let CameraMatrices { forward, world_from_clip, eye_from_clip, .. } = camera_matrices(cam, size);

    let mut min_spacing = f32::INFINITY;
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    let geoms: Vec<VolumeGeom> = volumes
        .iter()
        .map(|v| {
            for s in v.spacing {
                if s > 0.0 {
                    min_spacing = min_spacing.min(s);
                }
            }
            for corner in 0..8 {
                let ijk = DVec4::new(
                    if corner & 1 == 0 { -0.5 } else { v.dims[0] as f64 - 0.5 },
                    if corner & 2 == 0 { -0.5 } else { v.dims[1] as f64 - 0.5 },
                    if corner & 4 == 0 { -0.5 } else { v.dims[2] as f64 - 0.5 },
                    1.0,
                );
                let w = (v.affine * ijk).truncate().as_vec3();
                lo = lo.min(w);
                hi = hi.max(w);
            }
            VolumeGeom {
                voxel_from_world: v.world_to_voxel().as_mat4(),
                dims: [v.dims[0] as u32, v.dims[1] as u32, v.dims[2] as u32],
                frames: v.frames as u32,
                range: v.value_range(),
            }
        })
        .collect();
    if !min_spacing.is_finite() {
        min_spacing = 1.0;
    }
    let step_mm = match scene.step_unit {
        StepUnit::Mm => scene.step,
        StepUnit::Voxel => scene.step * min_spacing,
    };
    let diag = if hi.x >= lo.x { (hi - lo).length() } else { 1.0 };
    // Generous: registration may scale a volume; the loop ends at the interval anyway.
    let max_samples = ((8.0 * diag + 2000.0) / step_mm).ceil().clamp(1.0, MAX_SAMPLES_CAP as f32) as u32;
    FrameData {
        world_from_clip,
        eye_from_clip,
        eye,
        orthographic: cam.projection == Projection::Orthographic,
        forward,
        light: Vec3::from(scene.light).normalize_or_zero(),
        size,
        background: scene.background,
        step_mm,
        opacity_unit: scene.opacity_unit,
        max_samples,
        volumes: geoms,
    }
}

/// The camera ray through the point `pixel` (pixel units, top-left origin) of
/// the frame's image: the CPU twin of the prelude's `camera_ray`, operation for
/// operation. It starts on the near plane; a perspective ray points away from
/// the eye, an orthographic one along the view.
///
/// Unprojecting the near and far points through the full inverse
/// view-projection (near 1 mm, far 10 m) loses about 1e-4 of the direction to
/// f32 cancellation (the far point's w is 1 − 0.9999), and a GPU rounds that
/// differently: up to 0.05 mm off the true ray at 0.5 m. A ray that grazes a
/// volume face moves its entry, and so every sample, by that over the grazing
/// angle (30× on a real head CT seen from just above the skull), which is
/// enough to change which samples catch a thin skin fold. Offsets from the eye
/// at the near plane have no such cancellation: the ray is good to a few ulp.
pub fn camera_ray(f: &FrameData, pixel: Vec2) -> (Vec3, Vec3) {
    let inv = Vec2::new(1.0 / f.size[0] as f32, 1.0 / f.size[1] as f32);
    let ndc = Vec2::new(pixel.x * inv.x * 2.0 - 1.0, 1.0 - pixel.y * inv.y * 2.0);
    let near = f.eye_from_clip * ndc.extend(0.0).extend(1.0);
    let p0 = near.truncate() / near.w;
    let dir = if f.orthographic { f.forward } else { p0.normalize() };
    (f.eye + p0, dir)
}

fn push_vec4(out: &mut Vec<u8>, v: Vec4) {
    out.extend_from_slice(bytemuck::cast_slice(&v.to_array()));
}
fn push_mat4(out: &mut Vec<u8>, m: &Mat4) {
    out.extend_from_slice(bytemuck::cast_slice(&m.to_cols_array()));
}

/// The `Frame` uniform's bytes (layout of `struct Frame` in the prelude).
pub fn frame_bytes(f: &FrameData) -> Vec<u8> {
    let mut out = Vec::with_capacity(160 + 96 * f.volumes.len());
    push_mat4(&mut out, &f.eye_from_clip);
    push_vec4(&mut out, f.eye.extend(if f.orthographic { 1.0 } else { 0.0 }));
    push_vec4(&mut out, f.forward.extend(0.0));
    push_vec4(&mut out, f.light.extend(0.0));
    let (w, h) = (f.size[0] as f32, f.size[1] as f32);
    push_vec4(&mut out, Vec4::new(w, h, 1.0 / w, 1.0 / h));
    push_vec4(&mut out, Vec4::from(f.background));
    push_vec4(&mut out, Vec4::new(f.step_mm, f.opacity_unit, f.max_samples as f32, 0.0));
    for v in &f.volumes {
        push_mat4(&mut out, &v.voxel_from_world);
        push_vec4(&mut out, Vec4::new(v.dims[0] as f32, v.dims[1] as f32, v.dims[2] as f32, v.frames as f32));
        push_vec4(&mut out, Vec4::new(v.range.0, v.range.1, 0.0, 0.0));
    }
    if f.volumes.is_empty() {
        out.extend_from_slice(&[0u8; 96]);
    }
    out
}

/// Every parameter of node `id`, checked, with defaults filled in.
pub fn node_params(g: &SceneGraph, reg: &Registry, id: u32) -> Result<BTreeMap<String, Typed>, Diagnostic> {
    let node = g.node(id).ok_or_else(|| Diagnostic::new(Code::MissingNode, &g.path, format!("node {id} does not exist")))?;
    let kind = reg
        .kind(&node.kind)
        .ok_or_else(|| Diagnostic::new(Code::UnknownKind, &g.path, format!("unknown node kind `{}`", node.kind)).node(id))?;
    let mut out = BTreeMap::new();
    for spec in &kind.params {
        let Some(v) = node.params.get(&spec.name).or(spec.default.as_ref()) else {
            return Err(Diagnostic::new(Code::MissingParam, &g.path, format!("missing parameter `{}`", spec.name)).node(id));
        };
        let typed = spec.check(v).map_err(|(_, e)| {
            Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}`: {e}", spec.name))
                .at(node.spans.params.get(&spec.name).cloned(), "bad value")
                .node(id)
        })?;
        out.insert(spec.name.clone(), typed);
    }
    Ok(out)
}

/// The `Params` uniform's bytes, following the plan's layout.
pub fn params_bytes(plan: &Plan, g: &SceneGraph, reg: &Registry) -> Result<Vec<u8>, Diagnostics> {
    let mut out = vec![0u8; plan.uniform.size as usize];
    let mut d = Diagnostics::default();
    let mut cache: BTreeMap<u32, BTreeMap<String, Typed>> = BTreeMap::new();
    for f in &plan.uniform.fields {
        let bytes: Vec<u8> = match &f.source {
            FieldSource::Unused => vec![0; 4],
            FieldSource::LutRow(row) => row.to_le_bytes().to_vec(),
            FieldSource::Param => {
                if let std::collections::btree_map::Entry::Vacant(slot) = cache.entry(f.node) {
                    match node_params(g, reg, f.node) {
                        Ok(p) => {
                            slot.insert(p);
                        }
                        Err(e) => {
                            d.push(e);
                            continue;
                        }
                    }
                }
                match cache[&f.node].get(&f.name) {
                    Some(Typed::Floats(xs)) => bytemuck::cast_slice(xs).to_vec(),
                    Some(Typed::I32(i)) => i.to_le_bytes().to_vec(),
                    Some(Typed::U32(u)) => u.to_le_bytes().to_vec(),
                    Some(Typed::Polygon(pts)) => polygon_bytes(pts),
                    Some(Typed::Objects(t)) => t.uniform_bytes(),
                    _ => vec![0; f.size as usize],
                }
            }
        };
        let start = f.offset as usize;
        let n = bytes.len().min(f.size as usize);
        out[start..start + n].copy_from_slice(&bytes[..n]);
    }
    if d.is_empty() { Ok(out) } else { Err(d) }
}

/// The prelude's `struct Polygon { count: u32, pts: array<vec4f, MAX / 2> }`:
/// the count, padding to 16 bytes, then the vertices two to a vec4f.
fn polygon_bytes(pts: &[[f32; 2]]) -> Vec<u8> {
    let max = crate::registry::POLYGON_MAX;
    let mut out = vec![0u8; 16 + 8 * max];
    let n = pts.len().min(max);
    out[..4].copy_from_slice(&(n as u32).to_le_bytes());
    for (i, p) in pts[..n].iter().enumerate() {
        out[16 + 8 * i..24 + 8 * i].copy_from_slice(bytemuck::cast_slice(p));
    }
    out
}

/// Every atlas row of the plan's LUT slots, in row order (straight RGBA,
/// LUT_WIDTH texels; a lut2d contributes LUT2D_ROWS rows).
pub fn lut_rows(plan: &Plan, g: &SceneGraph, reg: &Registry) -> Result<Vec<Vec<[f32; 4]>>, Diagnostics> {
    let mut rows = Vec::new();
    let mut d = Diagnostics::default();
    for slot in &plan.luts {
        let params = match node_params(g, reg, slot.node) {
            Ok(p) => p,
            Err(e) => {
                d.push(e);
                continue;
            }
        };
        match params.get(&slot.param) {
            Some(Typed::Tf2d(boxes)) => rows.extend(rasterize_2d(boxes)),
            Some(Typed::Objects(t)) => match t.atlas_rows(|src| reg.resolve_tf(src)) {
                Ok(r) => rows.extend(r),
                Err(e) => d.push(Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}`: {e}", slot.param)).node(slot.node)),
            },
            Some(Typed::Tf(src)) => match reg.resolve_tf(src) {
                Some(points) => rows.push(presets::rasterize(&points, LUT_WIDTH)),
                None => d.push(
                    Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}`: unknown transfer function", slot.param))
                        .node(slot.node),
                ),
            },
            _ => d.push(
                Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}` is not a transfer function", slot.param))
                    .node(slot.node),
            ),
        }
    }
    if d.is_empty() { Ok(rows) } else { Err(d) }
}
