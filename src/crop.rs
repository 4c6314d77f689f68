//! Curvilinear cropping (Query tools §I-A, §III): the depth-from-surface
//! volume `interval.curvilinear_crop` peels.
//!
//! On the anatomy's own grid: a voxel is *inside* when its value is at least
//! `threshold`; a *surface* voxel is an inside voxel with an outside (or
//! off-grid) 6-neighbour. Every inside voxel gets its Euclidean distance in
//! mm (anisotropic spacing) to the nearest region surface voxel centre — an exact
//! separable distance transform (Felzenszwalb & Huttenlocher's lower envelope
//! of parabolas, one pass per axis, f64 inside; it also yields *which*
//! seed is nearest, the feature transform). The distance is exact
//! for distances between voxel centres: against the continuous surface the
//! error is at most half a voxel diagonal (the surface is voxelized).
//!
//! The *region* picks the surface the distance is measured from: `whole`
//! (every surface voxel, sulcal walls included) or `rect`, a screen
//! rectangle [x0, y0, x1, y1] in normalized image coordinates (0..1,
//! top-left origin) under the graph's camera and the aspect of
//! `scene.size`: the surface voxels first hit by rays through it (512 rays
//! per image width, marched at half a voxel, nearest voxel) and their
//! surface 26-neighbours — the *visible* surface there. The crop then
//! follows that visible surface inward; at the rectangle's rim it rounds off
//! (a voxel beside the region within `crop_depth` of its rim is hidden too).
//! Voxels outside the head (below the threshold) get depth 0: hidden
//! whenever `crop_depth` > 0 — empty space for the anatomy, and it keeps
//! trilinear interpolation at the surface between small depths (a large
//! value there would blend into the surface layer and keep it). When the
//! region has no surface at all (a rectangle that misses the head) every
//! voxel gets [`FAR`]: nothing is hidden.
//!
//! The volume is recomputed (the renderer rewrites its texture in place)
//! whenever [`Key`] changes: the threshold, the region, the source's time,
//! and — for a `rect` region — the camera. `crop_depth` is a uniform.

use crate::encoding::FrameData;
use crate::value::Typed;
use crate::volume::{Volume, Voxels};
use glam::{Mat4, Vec2, Vec3, Vec4};
use std::collections::BTreeMap;

/// Depth of every voxel when the region holds no surface voxel: never hidden.
pub const FAR: f32 = 1.0e4;
/// Rays per image width (and height, at the image's aspect) for a `rect` region.
pub const REGION_RAYS: u32 = 512;

/// Everything the depth volume depends on: equal keys, equal volumes.
#[derive(Debug, Clone, PartialEq)]
pub struct Key {
    pub threshold: f32,
    /// 0 = whole surface, 1 = screen rectangle.
    pub region: u32,
    pub rect: [f32; 4],
    /// world ← clip of the graph's camera at `scene.size` (zeros for `whole`).
    pub view: [f32; 16],
    pub time: f32,
}

impl Key {
    /// The key of crop node parameters `p`, the frame (camera) and the source's time.
    pub fn new(p: &BTreeMap<String, Typed>, frame: &FrameData, time: f32) -> Key {
        let floats = |n: &str| match p.get(n) {
            Some(Typed::Floats(v)) => v.clone(),
            _ => vec![0.0; 4],
        };
        let region = match p.get("region") {
            Some(Typed::U32(r)) => *r,
            _ => 0,
        };
        let r = floats("rect");
        Key {
            threshold: floats("threshold")[0],
            region,
            rect: if region == 1 { [r[0], r[1], r[2], r[3]] } else { [0.0; 4] },
            view: if region == 1 { frame.world_from_clip.to_cols_array() } else { [0.0; 16] },
            time,
        }
    }
}

/// The key of crop node `node` of a planned graph (`volumes`: the slots' volumes, for the frame).
pub fn key_for(
    plan: &crate::compile::Plan,
    g: &crate::graph::SceneGraph,
    reg: &crate::registry::Registry,
    volumes: &[&Volume],
    node: u32,
    time: f32,
) -> Result<Key, crate::diag::Diagnostic> {
    let p = crate::encoding::node_params(g, reg, node)?;
    let frame = crate::encoding::frame_data(g, plan, volumes, g.scene.size);
    Ok(Key::new(&p, &frame, time))
}

/// The `source` a derived volume carries: its source's path with
/// `#surface_depth.{node}` appended, so that caches keyed by path (the
/// renderer's textures, the viewer's slice volumes) never take it for the anatomy.
pub fn derived_source(source: &std::path::Path, node: u32) -> std::path::PathBuf {
    format!("{}#{}.{node}", source.display(), crate::registry::Derivation::SurfaceDepth.name()).into()
}

/// The depth volume crop node `node` derives from `source` (at `key.time`),
/// on the same grid: f32 mm, 0 outside the head, [`FAR`] where nothing is hidden.
pub fn depth_volume(source: &Volume, node: u32, key: &Key) -> Volume {
    let values = source.time_f32(key.time);
    let depth = surface_depth(source, &values, key);
    Volume {
        source: derived_source(&source.source, node),
        dims: source.dims,
        frames: 1,
        spacing: source.spacing,
        affine: source.affine,
        voxels: Voxels::F32(depth),
        slope: 1.0,
        intercept: 0.0,
        kind_hint: source.kind_hint,
        notices: Vec::new(),
        range_cache: Default::default(),
    }
}

/// Depth from the region's surface in mm for every voxel of `values` (on `v`'s grid).
pub fn surface_depth(v: &Volume, values: &[f32], key: &Key) -> Vec<f32> {
    let [nx, ny, nz] = v.dims;
    let n = nx * ny * nz;
    let idx = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
    let inside: Vec<bool> = values.iter().map(|&x| x >= key.threshold).collect();
    let mut surface = vec![false; n];
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let i = idx(x, y, z);
                if !inside[i] {
                    continue;
                }
                let out = |dx: isize, dy: isize, dz: isize| {
                    let (a, b, c) = (x as isize + dx, y as isize + dy, z as isize + dz);
                    a < 0
                        || b < 0
                        || c < 0
                        || a >= nx as isize
                        || b >= ny as isize
                        || c >= nz as isize
                        || !inside[idx(a as usize, b as usize, c as usize)]
                };
                surface[i] = out(-1, 0, 0) || out(1, 0, 0) || out(0, -1, 0) || out(0, 1, 0) || out(0, 0, -1) || out(0, 0, 1);
            }
        }
    }
    // The seeds: the whole surface, or the visible surface under the rectangle.
    let seeds = if key.region == 1 { rect_region(v, &inside, &surface, key) } else { surface };
    let (d2, _) = distance_transform(&seeds, v.dims, v.spacing);
    let any = d2.iter().any(|d| d.is_finite());
    (0..n)
        .map(|i| match (inside[i], any) {
            (_, false) => FAR,
            (false, true) => 0.0,
            (true, true) => (d2[i].sqrt() as f32).min(FAR),
        })
        .collect()
}

/// Squared Euclidean distance (mm²) from every voxel to the nearest `seed`
/// voxel centre, and that voxel's linear index (`u32::MAX`: no seed).
pub fn distance_transform(seed: &[bool], dims: [usize; 3], spacing: [f32; 3]) -> (Vec<f64>, Vec<u32>) {
    let [nx, ny, nz] = dims;
    let mut d2: Vec<f64> = seed.iter().map(|&s| if s { 0.0 } else { f64::INFINITY }).collect();
    let mut feat: Vec<u32> = (0..seed.len()).map(|i| if seed[i] { i as u32 } else { u32::MAX }).collect();
    let strides = [1, nx, nx * ny];
    let lines = [(nx, ny * nz), (ny, nx * nz), (nz, nx * ny)];
    let mut env = Envelope::default();
    for axis in 0..3 {
        let (len, count) = lines[axis];
        let s2 = (spacing[axis] as f64).powi(2);
        let mut f = vec![0.0f64; len];
        let mut fe = vec![0u32; len];
        for l in 0..count {
            // The start of line l along `axis`.
            let start = match axis {
                0 => l * nx,
                1 => (l % nx) + (l / nx) * nx * ny,
                _ => l,
            };
            for q in 0..len {
                f[q] = d2[start + q * strides[axis]];
                fe[q] = feat[start + q * strides[axis]];
            }
            env.run(&f, s2);
            for q in 0..len {
                let i = start + q * strides[axis];
                match env.arg[q] {
                    Some(p) => {
                        let dq = q as f64 - p as f64;
                        d2[i] = f[p] + s2 * dq * dq;
                        feat[i] = fe[p];
                    }
                    None => {
                        d2[i] = f64::INFINITY;
                        feat[i] = u32::MAX;
                    }
                }
            }
        }
    }
    (d2, feat)
}

/// Lower envelope of the parabolas s2·(q − p)² + f(p) (Felzenszwalb & Huttenlocher).
#[derive(Default)]
struct Envelope {
    v: Vec<usize>,
    z: Vec<f64>,
    arg: Vec<Option<usize>>,
}

impl Envelope {
    fn run(&mut self, f: &[f64], s2: f64) {
        self.v.clear();
        self.z.clear();
        self.arg.clear();
        for q in 0..f.len() {
            if !f[q].is_finite() {
                continue;
            }
            let fq = f[q] + s2 * (q * q) as f64;
            loop {
                let Some(&p) = self.v.last() else {
                    self.v.push(q);
                    self.z.push(f64::NEG_INFINITY);
                    break;
                };
                let s = (fq - (f[p] + s2 * (p * p) as f64)) / (2.0 * s2 * (q - p) as f64);
                if s <= *self.z.last().expect("z follows v") {
                    self.v.pop();
                    self.z.pop();
                } else {
                    self.v.push(q);
                    self.z.push(s);
                    break;
                }
            }
        }
        let mut k = 0;
        for q in 0..f.len() {
            if self.v.is_empty() {
                self.arg.push(None);
                continue;
            }
            while k + 1 < self.v.len() && self.z[k + 1] < q as f64 {
                k += 1;
            }
            self.arg.push(Some(self.v[k]));
        }
    }
}

/// The surface voxels a `rect` region selects (see the module docs).
fn rect_region(v: &Volume, inside: &[bool], surface: &[bool], key: &Key) -> Vec<bool> {
    let [nx, ny, nz] = v.dims;
    let idx = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
    let mut region = vec![false; inside.len()];
    let world_from_clip = Mat4::from_cols_array(&key.view);
    let voxel_from_world = v.affine.inverse().as_mat4();
    let step = 0.5 * v.spacing.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = Vec3::new(nx as f32, ny as f32, nz as f32) - Vec3::splat(0.5);
    let r = key.rect;
    let (x0, x1) = (r[0].min(r[2]).clamp(0.0, 1.0), r[0].max(r[2]).clamp(0.0, 1.0));
    let (y0, y1) = (r[1].min(r[3]).clamp(0.0, 1.0), r[1].max(r[3]).clamp(0.0, 1.0));
    let cols = ((x1 - x0) * REGION_RAYS as f32).ceil() as u32;
    let rows = ((y1 - y0) * REGION_RAYS as f32).ceil() as u32;
    for row in 0..rows {
        for col in 0..cols {
            let uv = Vec2::new(x0 + (col as f32 + 0.5) / cols as f32 * (x1 - x0), y0 + (row as f32 + 0.5) / rows as f32 * (y1 - y0));
            let ndc = Vec2::new(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0);
            let near: Vec4 = world_from_clip * ndc.extend(0.0).extend(1.0);
            let far: Vec4 = world_from_clip * ndc.extend(1.0).extend(1.0);
            let origin = near.truncate() / near.w;
            let dir = (far.truncate() / far.w - origin).normalize();
            let o = (voxel_from_world * origin.extend(1.0)).truncate();
            let d = (voxel_from_world * dir.extend(0.0)).truncate();
            let (t0, t1) = ray_box(o, d, Vec3::splat(-0.5), hi);
            let mut t = t0.max(0.0);
            while t <= t1 {
                let p = (o + t * d).round();
                let (x, y, z) = (p.x as usize, p.y as usize, p.z as usize);
                if p.cmpge(Vec3::ZERO).all() && x < nx && y < ny && z < nz && inside[idx(x, y, z)] {
                    for dz in -1i32..=1 {
                        for dy in -1i32..=1 {
                            for dx in -1i32..=1 {
                                let (a, b, c) = (x as i32 + dx, y as i32 + dy, z as i32 + dz);
                                if a >= 0 && b >= 0 && c >= 0 && (a as usize) < nx && (b as usize) < ny && (c as usize) < nz {
                                    let j = idx(a as usize, b as usize, c as usize);
                                    region[j] |= surface[j];
                                }
                            }
                        }
                    }
                    break;
                }
                t += step;
            }
        }
    }
    region
}

/// Entry and exit t of the ray o + t·d through the box [lo, hi].
fn ray_box(o: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> (f32, f32) {
    let inv = Vec3::ONE / d;
    let (ta, tb) = ((lo - o) * inv, (hi - o) * inv);
    let (mn, mx) = (ta.min(tb), ta.max(tb));
    (mn.max_element(), mx.min_element())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transform matches brute force on a small anisotropic grid.
    #[test]
    fn distance_transform_is_exact() {
        let dims = [7, 5, 6];
        let spacing = [1.0, 1.5, 0.7];
        let n = 7 * 5 * 6;
        let seed: Vec<bool> = (0..n).map(|i| (i * 37 + 11) % 23 == 0).collect();
        let (d2, feat) = distance_transform(&seed, dims, spacing);
        let pos = |i: usize| Vec3::new((i % 7) as f32 * spacing[0], ((i / 7) % 5) as f32 * spacing[1], (i / 35) as f32 * spacing[2]);
        for i in 0..n {
            let best = (0..n).filter(|j| seed[*j]).map(|j| pos(i).distance_squared(pos(j))).fold(f32::INFINITY, f32::min);
            assert!((d2[i] as f32 - best).abs() < 1e-3, "voxel {i}: {} vs {best}", d2[i]);
            assert!((pos(i).distance_squared(pos(feat[i] as usize)) - best).abs() < 1e-3);
        }
    }
}
