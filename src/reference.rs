//! The CPU reference ray caster: the oracle the GPU images are tested
//! against. It implements the same semantics as the generated shader —
//! camera rays through pixel centres, each volume's own box, samples at
//! `entry + (n + ½)·step`, hand-written trilinear interpolation, 256-texel
//! LUT rows, opacity correction, early ray termination — for the node kinds
//! it models, in plain Rust with glam. A graph using a kind it does not model
//! is an error, never a silent difference.

use crate::compile::plan::Plan;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::render::data::{self, FrameData};
use crate::value::Typed;
use crate::volume::Volume;
use glam::{Mat3, Mat4, Vec2, Vec3, Vec4};
use std::collections::BTreeMap;

type Params = BTreeMap<String, Typed>;

fn f(p: &Params, name: &str) -> f32 {
    match p.get(name) {
        Some(Typed::Floats(v)) => v[0],
        _ => 0.0,
    }
}
fn v3(p: &Params, name: &str) -> Vec3 {
    match p.get(name) {
        Some(Typed::Floats(v)) if v.len() >= 3 => Vec3::new(v[0], v[1], v[2]),
        _ => Vec3::ZERO,
    }
}
fn v4(p: &Params, name: &str) -> Vec4 {
    match p.get(name) {
        Some(Typed::Floats(v)) if v.len() >= 4 => Vec4::new(v[0], v[1], v[2], v[3]),
        _ => Vec4::ZERO,
    }
}
fn u(p: &Params, name: &str) -> u32 {
    match p.get(name) {
        Some(Typed::U32(x)) => *x,
        _ => 0,
    }
}
fn m4(p: &Params, name: &str) -> Mat4 {
    match p.get(name) {
        Some(Typed::Floats(v)) if v.len() == 16 => Mat4::from_cols_slice(v),
        _ => Mat4::IDENTITY,
    }
}

/// One volume's voxels as f32, with its grid.
struct Grid<'a> {
    dims: [i32; 3],
    values: &'a [f32],
}

impl Grid<'_> {
    fn fetch(&self, i: [i32; 3]) -> f32 {
        let c = |x: i32, d: i32| x.clamp(0, d - 1) as usize;
        let (x, y, z) = (c(i[0], self.dims[0]), c(i[1], self.dims[1]), c(i[2], self.dims[2]));
        self.values[x + self.dims[0] as usize * (y + self.dims[1] as usize * z)]
    }
    fn trilinear(&self, v: Vec3) -> f32 {
        let b = v.floor();
        let fr = v - b;
        let i = [b.x as i32, b.y as i32, b.z as i32];
        let at = |dx, dy, dz| self.fetch([i[0] + dx, i[1] + dy, i[2] + dz]);
        let mix = |a: f32, b: f32, t: f32| a * (1.0 - t) + b * t;
        let x00 = mix(at(0, 0, 0), at(1, 0, 0), fr.x);
        let x10 = mix(at(0, 1, 0), at(1, 1, 0), fr.x);
        let x01 = mix(at(0, 0, 1), at(1, 0, 1), fr.x);
        let x11 = mix(at(0, 1, 1), at(1, 1, 1), fr.x);
        mix(mix(x00, x10, fr.y), mix(x01, x11, fr.y), fr.z)
    }
    fn nearest(&self, v: Vec3) -> f32 {
        let n = (v + Vec3::splat(0.5)).floor();
        self.fetch([n.x as i32, n.y as i32, n.z as i32])
    }
    fn gradient(&self, v: Vec3) -> Vec3 {
        let d = |o: Vec3| self.trilinear(v + o) - self.trilinear(v - o);
        0.5 * Vec3::new(d(Vec3::X), d(Vec3::Y), d(Vec3::Z))
    }
}

#[derive(Clone, Copy, Default)]
struct Sample {
    value: f32,
    normal: Vec3,
}

fn transform_matrix(p: &Params) -> Mat4 {
    let r = v3(p, "rotate") * (std::f32::consts::PI / 180.0);
    let s = v3(p, "scale");
    let t = v3(p, "translate");
    m4(p, "matrix")
        * Mat4::from_translation(t)
        * Mat4::from_rotation_z(r.z)
        * Mat4::from_rotation_y(r.y)
        * Mat4::from_rotation_x(r.x)
        * Mat4::from_scale(s)
}

fn lut_lookup(row: &[[f32; 4]], x: f32) -> Vec4 {
    let w = row.len();
    let uu = x.clamp(0.0, 1.0) * (w - 1) as f32;
    let i0 = (uu.floor() as usize).min(w - 1);
    let i1 = (i0 + 1).min(w - 1);
    let fr = uu - i0 as f32;
    Vec4::from(row[i0]).lerp(Vec4::from(row[i1]), fr)
}

fn phong(c: Vec4, s: &Sample, view: Vec3, p: &Params, light: Vec3) -> Vec4 {
    if s.normal.length_squared() < 0.25 {
        return c;
    }
    let n = if s.normal.dot(view) >= 0.0 { s.normal } else { -s.normal };
    let l = if u(p, "light") == 1 { light.normalize() } else { view };
    let diff = n.dot(l).max(0.0);
    let h = (l + view).normalize();
    let spec = n.dot(h).max(0.0).powf(f(p, "shininess"));
    let rgb = c.truncate() * (f(p, "ambient") + f(p, "diffuse") * diff) + Vec3::splat(f(p, "specular") * spec);
    rgb.min(Vec3::ONE).extend(c.w)
}

enum Composite {
    FrontToBack { acc: Vec4, ert: f32 },
    Mip(Vec4),
    Minip(Vec4, bool),
    Average(Vec4, f32),
}

/// Renders `g` on the CPU; straight-alpha float RGBA per pixel, row by row.
pub fn render(g: &SceneGraph, reg: &Registry, plan: &Plan, volumes: &[&Volume], size: [u32; 2]) -> Result<Vec<Vec4>, String> {
    let frame: FrameData = data::frame_data(g, plan, volumes, size);
    let luts = data::lut_rows(plan, g, reg).map_err(|d| d.to_string())?;
    let params = |id: u32| data::node_params(g, reg, id).map_err(|d| d.to_string());
    let kind = |id: u32| g.node(id).map(|n| n.kind.clone()).unwrap_or_default();
    let lut_row_of = |id: u32| plan.luts.iter().position(|l| l.node == id).unwrap_or(0);
    if plan.ray.is_some() || !plan.intervals.is_empty() {
        return Err("the reference does not model ray or interval nodes yet".into());
    }
    let frames: Vec<Vec<f32>> = volumes.iter().map(|v| v.frame_f32(0)).collect();
    let grids: Vec<Grid> = volumes
        .iter()
        .zip(&frames)
        .map(|(v, vals)| Grid { dims: [v.dims[0] as i32, v.dims[1] as i32, v.dims[2] as i32], values: vals })
        .collect();
    struct ChainModel {
        slot: usize,
        m: Mat4,
        gradient: bool,
        interpolation: u32,
        classify: (String, Params, usize),
        ops: Vec<(String, Params)>,
    }
    let mut chains = Vec::new();
    for c in &plan.chains {
        let mut reg_m = Mat4::IDENTITY;
        for t in &c.transforms {
            if kind(*t) != "transform" {
                return Err(format!("the reference does not model `{}`", kind(*t)));
            }
            reg_m = transform_matrix(&params(*t)?) * reg_m;
        }
        if !c.clips.is_empty() {
            return Err("the reference does not model clip nodes yet".into());
        }
        let ck = kind(c.classify);
        if ck != "classify.lut1d" {
            return Err(format!("the reference does not model `{ck}`"));
        }
        let mut ops = Vec::new();
        for op in &c.colour_ops {
            let k = kind(*op);
            if k != "shade.phong" {
                return Err(format!("the reference does not model `{k}`"));
            }
            ops.push((k, params(*op)?));
        }
        chains.push(ChainModel {
            slot: c.volume_slot,
            m: frame.volumes[c.volume_slot].voxel_from_world * reg_m.inverse(),
            gradient: c.needs_gradient,
            interpolation: u(&params(c.volume)?, "interpolation"),
            classify: (ck, params(c.classify)?, lut_row_of(c.classify)),
            ops,
        });
    }
    let combine_kind = kind(plan.combine);
    let combine_p = params(plan.combine)?;
    let composite_kind = kind(plan.composite);
    let composite_p = params(plan.composite)?;
    if !matches!(combine_kind.as_str(), "combine.linear" | "combine.max") {
        return Err(format!("the reference does not model `{combine_kind}`"));
    }

    let (w, h) = (size[0] as usize, size[1] as usize);
    let mut out = Vec::with_capacity(w * h);
    let bg = Vec4::from(frame.background);
    for py in 0..h {
        for px in 0..w {
            let pixel = Vec2::new(px as f32 + 0.5, py as f32 + 0.5);
            let ndc = Vec2::new(pixel.x / w as f32 * 2.0 - 1.0, 1.0 - pixel.y / h as f32 * 2.0);
            let near = frame.world_from_clip * ndc.extend(0.0).extend(1.0);
            let far = frame.world_from_clip * ndc.extend(1.0).extend(1.0);
            let origin = near.truncate() / near.w;
            let dir = (far.truncate() / far.w - origin).normalize();
            let mut tmin = f32::MAX;
            let mut tmax = f32::MIN;
            let rays: Vec<(Vec3, Vec3)> = chains
                .iter()
                .map(|c| {
                    let o = (c.m * origin.extend(1.0)).truncate();
                    let d = (c.m * dir.extend(0.0)).truncate();
                    let dims = Vec3::new(grids[c.slot].dims[0] as f32, grids[c.slot].dims[1] as f32, grids[c.slot].dims[2] as f32);
                    let inv = Vec3::ONE / d;
                    let ta = (Vec3::splat(-0.5) - o) * inv;
                    let tb = (dims - Vec3::splat(0.5) - o) * inv;
                    let (lo, hi) = (ta.min(tb), ta.max(tb));
                    let (t0, t1) = (lo.x.max(lo.y).max(lo.z), hi.x.min(hi.y).min(hi.z));
                    if t0 <= t1 {
                        tmin = tmin.min(t0);
                        tmax = tmax.max(t1);
                    }
                    (o, d)
                })
                .collect();
            let a = tmin.max(0.0);
            let step = frame.step_mm;
            let mut comp = match composite_kind.as_str() {
                "composite.front_to_back" => Composite::FrontToBack { acc: Vec4::ZERO, ert: f(&composite_p, "ert") },
                "composite.mip" => Composite::Mip(Vec4::ZERO),
                "composite.minip" => Composite::Minip(Vec4::ONE, false),
                "composite.average" => Composite::Average(Vec4::ZERO, 0.0),
                other => return Err(format!("the reference does not model `{other}`")),
            };
            if tmax > a {
                let mut t = a + 0.5 * step;
                let mut index = 0u32;
                while t <= tmax && index < frame.max_samples {
                    let mut inside = 0u32;
                    let mut cols = Vec::with_capacity(chains.len());
                    for (c, (o, d)) in chains.iter().zip(&rays) {
                        let v = *o + t * *d;
                        let grid = &grids[c.slot];
                        let hi = Vec3::new(grid.dims[0] as f32, grid.dims[1] as f32, grid.dims[2] as f32) - Vec3::splat(0.5);
                        let mut col = Vec4::ZERO;
                        if v.cmpge(Vec3::splat(-0.5)).all() && v.cmple(hi).all() {
                            inside += 1;
                            let mut s = Sample {
                                value: if c.interpolation == 1 { grid.nearest(v) } else { grid.trilinear(v) },
                                ..Default::default()
                            };
                            let (_, cp, row) = &c.classify;
                            let x = ((s.value - f(cp, "window_center")) / f(cp, "window_width").max(1e-20) + 0.5).clamp(0.0, 1.0);
                            let lc = lut_lookup(&luts[*row], x);
                            col = lc.truncate().extend(lc.w * f(cp, "opacity"));
                            if !c.ops.is_empty() && col.w > 0.0 {
                                if c.gradient {
                                    let m3 = Mat3::from_mat4(c.m);
                                    let gw = m3.transpose() * grid.gradient(v);
                                    let len = gw.length();
                                    s.normal = if len > 1e-12 { -gw / len } else { Vec3::ZERO };
                                }
                                for (_, p) in &c.ops {
                                    col = phong(col, &s, -dir, p, frame.light);
                                }
                            }
                        }
                        cols.push(col);
                    }
                    let c = match combine_kind.as_str() {
                        "combine.linear" => {
                            let weights = v4(&combine_p, "weights");
                            let mut rgb = Vec3::ZERO;
                            let mut alpha = 0.0;
                            for (i, col) in cols.iter().enumerate() {
                                let wgt = if i < 4 { weights[i] } else { 1.0 };
                                let ai = col.w * wgt;
                                rgb += col.truncate() * ai;
                                alpha += ai;
                            }
                            if alpha <= 0.0 { Vec4::ZERO } else { (rgb / alpha).extend(alpha.min(1.0)) }
                        }
                        _ => cols.iter().fold(Vec4::ZERO, |best, c| if c.w > best.w { *c } else { best }),
                    };
                    let premul = (c.truncate() * c.w).extend(c.w);
                    let go = match &mut comp {
                        Composite::FrontToBack { acc, ert } => {
                            let mut al = c.w.clamp(0.0, 1.0);
                            if al < 1.0 {
                                al = 1.0 - (1.0 - al).powf(step / frame.opacity_unit);
                            }
                            *acc += (1.0 - acc.w) * (c.truncate() * al).extend(al);
                            acc.w < *ert
                        }
                        Composite::Mip(best) => {
                            if inside > 0 {
                                *best = best.max(premul);
                            }
                            true
                        }
                        Composite::Minip(low, seen) => {
                            if inside > 0 {
                                *low = low.min(premul);
                                *seen = true;
                            }
                            true
                        }
                        Composite::Average(sum, n) => {
                            if inside > 0 {
                                *sum += premul;
                                *n += 1.0;
                            }
                            true
                        }
                    };
                    if !go {
                        break;
                    }
                    t += step;
                    index += 1;
                }
            }
            let result = match comp {
                Composite::FrontToBack { acc, .. } => acc,
                Composite::Mip(b) => b,
                Composite::Minip(l, seen) => {
                    if seen {
                        l
                    } else {
                        Vec4::ZERO
                    }
                }
                Composite::Average(s, n) => {
                    if n > 0.0 {
                        s / n
                    } else {
                        Vec4::ZERO
                    }
                }
            };
            out.push(result + (1.0 - result.w) * (bg.truncate() * bg.w).extend(bg.w));
        }
    }
    Ok(out)
}

/// The 8-bit image the GPU's unorm target would hold for these colours.
pub fn to_image(pixels: &[Vec4], size: [u32; 2]) -> image::RgbaImage {
    let mut img = image::RgbaImage::new(size[0], size[1]);
    for (i, p) in pixels.iter().enumerate() {
        let q = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
        img.put_pixel(i as u32 % size[0], i as u32 / size[0], image::Rgba([q(p.x), q(p.y), q(p.z), q(p.w)]));
    }
    img
}
