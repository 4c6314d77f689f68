//! The oracle's model of the per-ray stages: interval lists and the interval
//! kinds (cutting planes and objects, CVR), the section plane and the
//! magnifying lens — the same arithmetic, in the same f32 order, as their
//! WGSL bodies under `nodes/interval`, `nodes/section` and `nodes/ray`.

use super::{Params, f, u, v3, v4};
use glam::{Mat3, Mat4, Vec3, Vec4};

/// `T_FAR` of the prelude.
pub const T_FAR: f32 = 3.4e38;
const MAX_INTERVALS: usize = 4;

/// Sorted, disjoint [a, b] pieces of the ray parameter (the prelude's `Intervals`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ivs(pub Vec<(f32, f32)>);

impl Ivs {
    pub fn one(a: f32, b: f32) -> Ivs {
        let mut r = Ivs::default();
        r.push(a, b);
        r
    }
    fn push(&mut self, a: f32, b: f32) {
        if b <= a || self.0.len() >= MAX_INTERVALS {
            return;
        }
        self.0.push((a, b));
    }
    pub fn intersect(&self, y: &Ivs) -> Ivs {
        let mut r = Ivs::default();
        for &(xa, xb) in &self.0 {
            for &(ya, yb) in &y.0 {
                r.push(xa.max(ya), xb.min(yb));
            }
        }
        r
    }
    /// As `intervals_union`: merged by start; past MAX_INTERVALS pieces the
    /// smallest gaps close.
    pub fn union(&self, y: &Ivs) -> Ivs {
        let (mut i, mut j) = (0, 0);
        let mut v: Vec<(f32, f32)> = Vec::new();
        while i < self.0.len() || j < y.0.len() {
            let (sa, sb) = if j >= y.0.len() || (i < self.0.len() && self.0[i].0 <= y.0[j].0) {
                i += 1;
                self.0[i - 1]
            } else {
                j += 1;
                y.0[j - 1]
            };
            match v.last_mut() {
                Some(last) if sa <= last.1 => last.1 = last.1.max(sb),
                _ => v.push((sa, sb)),
            }
        }
        while v.len() > MAX_INTERVALS {
            let mut best = 1;
            for k in 2..v.len() {
                if v[k].0 - v[k - 1].1 < v[best].0 - v[best - 1].1 {
                    best = k;
                }
            }
            v[best - 1].1 = v[best].1;
            v.remove(best);
        }
        Ivs(v)
    }
    pub fn subtract(&self, c0: f32, c1: f32) -> Ivs {
        if c1 < c0 {
            return self.clone();
        }
        let mut r = Ivs::default();
        for &(a, b) in &self.0 {
            r.push(a, b.min(c0));
            r.push(a.max(c1), b);
        }
        r
    }
    pub fn contains(&self, t: f32) -> bool {
        self.0.iter().any(|&(a, b)| t >= a && t <= b)
    }
}

#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub focal: bool,
}

/// A volume a per-ray node samples itself (the prelude's `FieldRef`).
#[derive(Clone, Copy)]
pub struct FieldRef {
    pub slot: usize,
    pub m: Mat4,
    pub dims: Vec3,
    pub nearest: bool,
}

/// Samples volume slot `slot` at a voxel position (trilinear or nearest).
pub type Sampler<'a> = &'a dyn Fn(usize, Vec3, bool) -> f32;

pub fn field_value(fr: &FieldRef, world: Vec3, sample: Sampler) -> f32 {
    let v = (fr.m * world.extend(1.0)).truncate();
    if v.cmplt(Vec3::splat(-0.5)).any() || v.cmpgt(fr.dims - Vec3::splat(0.5)).any() {
        return 0.0;
    }
    sample(fr.slot, v, fr.nearest)
}

pub fn ray_box(o: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> (f32, f32) {
    let inv = Vec3::ONE / d;
    let ta = (lo - o) * inv;
    let tb = (hi - o) * inv;
    let (mn, mx) = (ta.min(tb), ta.max(tb));
    (mn.x.max(mn.y).max(mn.z), mx.x.min(mx.y).min(mx.z))
}

fn ray_sphere(o: Vec3, d: Vec3, c: Vec3, r: f32) -> (f32, f32) {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.dot(oc) - r * r);
    if disc < 0.0 {
        return (1.0, -1.0);
    }
    let h = disc.sqrt();
    (-b - h, -b + h)
}

fn ray_halfspace(o: Vec3, d: Vec3, n: Vec3, dist: f32) -> (f32, f32) {
    let e = n.dot(o) - dist;
    let fd = n.dot(d);
    if fd > 0.0 {
        (-T_FAR, -e / fd)
    } else if fd < 0.0 {
        (-e / fd, T_FAR)
    } else if e <= 0.0 {
        (-T_FAR, T_FAR)
    } else {
        (1.0, -1.0)
    }
}

fn cut_object(ivs: &Ivs, c: (f32, f32), mode: u32) -> Ivs {
    if mode == 0 {
        if c.0 > c.1 {
            return Ivs::default();
        }
        return ivs.intersect(&Ivs::one(c.0, c.1));
    }
    ivs.subtract(c.0, c.1)
}

/// What an interval node's extra inputs arrive as.
pub enum IntervalArg {
    Field(FieldRef),
    Intervals(Ivs),
}

/// The interval kinds the oracle models.
pub const INTERVAL_KINDS: &[&str] = &[
    "interval.plane",
    "interval.box",
    "interval.sphere",
    "interval.convex",
    "interval.union",
    "interval.cvr",
    "interval.idvr_frustum",
    "interval.curvilinear_crop",
];

/// Scene-wide numbers per-ray bodies read from the frame uniform.
pub struct FrameCtx {
    pub step: f32,
    pub max_samples: u32,
    pub forward: Vec3,
}

pub fn interval(kind: &str, p: &Params, ray: &Ray, ivs: &Ivs, args: &[IntervalArg], fr: &FrameCtx, sample: Sampler) -> Ivs {
    match kind {
        "interval.plane" => {
            let n = v3(p, "normal").normalize();
            let point = v3(p, "point");
            let sigma = if (ray.origin - point).dot(n) >= 0.0 { 1.0 } else { -1.0 };
            let m = sigma * n;
            let d = m.dot(point);
            let keep = match u(p, "mode") {
                0 => ray_halfspace(ray.origin, ray.dir, m, d),
                1 => ray_halfspace(ray.origin, ray.dir, -m, -d),
                _ => {
                    let front = ray_halfspace(ray.origin, ray.dir, m, d);
                    let back = ray_halfspace(ray.origin, ray.dir, -m, f(p, "thickness") - d);
                    (front.0.max(back.0), front.1.min(back.1))
                }
            };
            ivs.intersect(&Ivs::one(keep.0, keep.1))
        }
        "interval.box" => {
            let r: Mat3 = super::rotation3(v3(p, "rotate"));
            let o = r.transpose() * (ray.origin - v3(p, "center"));
            let d = r.transpose() * ray.dir;
            let h = 0.5 * v3(p, "size");
            cut_object(ivs, ray_box(o, d, -h, h), u(p, "mode"))
        }
        "interval.sphere" => cut_object(ivs, ray_sphere(ray.origin, ray.dir, v3(p, "center"), f(p, "radius")), u(p, "mode")),
        "interval.convex" => {
            let mut c = (-T_FAR, T_FAR);
            let mut any = false;
            for i in 0..8 {
                let pl: Vec4 = v4(p, &format!("plane{i}"));
                if pl.truncate().dot(pl.truncate()) > 0.0 {
                    let h = ray_halfspace(ray.origin, ray.dir, pl.truncate(), pl.w);
                    c = (c.0.max(h.0), c.1.min(h.1));
                    any = true;
                }
            }
            if !any {
                c = (1.0, -1.0);
            }
            cut_object(ivs, c, u(p, "mode"))
        }
        "interval.union" => match args {
            [IntervalArg::Intervals(a), IntervalArg::Intervals(b)] => ivs.intersect(&a.union(b)),
            _ => Ivs::default(),
        },
        "interval.cvr" => {
            let Some(IntervalArg::Field(band)) = args.first() else { return Ivs::default() };
            let (value, d1, d2) = (f(p, "value"), f(p, "d1"), f(p, "d2"));
            let mut budget = fr.max_samples;
            for &(a, b) in &ivs.0 {
                let mut prev = 0.0f32;
                let mut k = 0u32;
                loop {
                    let t = a + (k as f32 + 0.5) * fr.step;
                    if t > b || budget == 0 {
                        break;
                    }
                    budget -= 1;
                    let fv = field_value(band, ray.origin + t * ray.dir, sample);
                    if fv >= value {
                        let mut hit = t;
                        if k > 0 && fv > prev {
                            hit = t - fr.step + (value - prev) / (fv - prev) * fr.step;
                        }
                        let s = hit + d1;
                        return ivs.intersect(&Ivs::one(s, s + d2));
                    }
                    prev = fv;
                    k += 1;
                }
            }
            Ivs::default()
        }
        // `depth` is the derived depth-from-surface volume (crate::crop), the
        // same one the renderer uploads.
        "interval.curvilinear_crop" => {
            let Some(IntervalArg::Field(depth)) = args.first() else { return Ivs::default() };
            let crop = f(p, "crop_depth");
            if crop <= 0.0 {
                return ivs.clone();
            }
            let mut budget = fr.max_samples;
            let mut out = Ivs::default();
            for &(a, b) in &ivs.0 {
                let (mut open, mut start, mut k) = (false, 0.0f32, 0u32);
                loop {
                    let t = a + (k as f32 + 0.5) * fr.step;
                    if t > b || budget == 0 {
                        break;
                    }
                    budget -= 1;
                    let keep = field_value(depth, ray.origin + t * ray.dir, sample) > crop;
                    if keep && !open {
                        open = true;
                        start = (t - 0.5 * fr.step).max(a);
                    } else if !keep && open {
                        open = false;
                        out.push(start, t - 0.5 * fr.step);
                    }
                    k += 1;
                }
                if open {
                    out.push(start, b);
                }
            }
            out
        }
        _ => ivs.clone(),
    }
}

fn lut_at(row: &[[f32; 4]], p: &Params, value: f32) -> Vec4 {
    super::lut_lookup(row, super::window01(value, f(p, "window_center"), f(p, "window_width")))
}

/// `section.plane`: the t where the ray meets the plane (< 0: never).
pub fn section_t(p: &Params, ray: &Ray) -> f32 {
    let n = v3(p, "normal").normalize();
    let dn = ray.dir.dot(n);
    if dn.abs() < 1e-8 {
        return -1.0;
    }
    (v3(p, "point") - ray.origin).dot(n) / dn
}

/// `section.plane`: its straight RGBA at t.
pub fn section(p: &Params, ray: &Ray, t: f32, volume: &FieldRef, lut: &[[f32; 4]], sample: Sampler) -> Vec4 {
    let pos = ray.origin + t * ray.dir;
    let v = (volume.m * pos.extend(1.0)).truncate();
    if v.cmplt(Vec3::splat(-0.5)).any() || v.cmpgt(volume.dims - Vec3::splat(0.5)).any() {
        return Vec4::ZERO;
    }
    lut_at(lut, p, field_value(volume, pos, sample)).truncate().extend(f(p, "opacity"))
}

/// `ray.lens`: the (possibly redirected) ray of a camera ray.
pub fn lens_ray(p: &Params, r: Ray, fr: &FrameCtx) -> Ray {
    let n = fr.forward;
    let dn = r.dir.dot(n);
    if dn.abs() < 1e-8 {
        return r;
    }
    let c = v3(p, "center");
    let hit = r.origin + (c - r.origin).dot(n) / dn * r.dir;
    if hit.distance(c) >= f(p, "radius") {
        return r;
    }
    let fp = c - f(p, "focal_distance") * n;
    let q = c + (hit - c) / f(p, "magnification");
    Ray { origin: fp, dir: (q - fp).normalize(), focal: true }
}

/// `ray.lens`: a focal ray's colour (premultiplied): the first visible sample, no compositing.
/// The colour, and where along the ray it was found.
pub fn lens_focal(
    p: &Params,
    ray: &Ray,
    ivs: &Ivs,
    volume: &FieldRef,
    lut: &[[f32; 4]],
    fr: &FrameCtx,
    sample: Sampler,
) -> (Vec4, Option<Vec3>) {
    let mut budget = fr.max_samples;
    for &(a, b) in &ivs.0 {
        let mut k = 0u32;
        loop {
            let t = a + (k as f32 + 0.5) * fr.step;
            if t > b || budget == 0 {
                break;
            }
            budget -= 1;
            let at = ray.origin + t * ray.dir;
            let c = lut_at(lut, p, field_value(volume, at, sample));
            if c.w >= f(p, "threshold") && c.w > 0.0 {
                return (c.truncate().extend(1.0), Some(at));
            }
            k += 1;
        }
    }
    (Vec4::ZERO, None)
}

/// `interval.idvr_frustum`, pass 1: (deepest VOI t, VOI length, first VOI t, hit).
pub fn idvr_pre_pass(p: &Params, ray: &Ray, ivs: &Ivs, voi: &FieldRef, fr: &FrameCtx, sample: Sampler) -> Vec4 {
    let mut budget = fr.max_samples;
    let (mut last, mut first, mut len, mut hit) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for &(a, b) in &ivs.0 {
        let mut k = 0u32;
        loop {
            let t = a + (k as f32 + 0.5) * fr.step;
            if t > b || budget == 0 {
                break;
            }
            budget -= 1;
            if field_value(voi, ray.origin + t * ray.dir, sample) >= f(p, "voi_threshold") {
                if hit == 0.0 {
                    first = t;
                }
                last = t;
                len += fr.step;
                hit = 1.0;
            }
            k += 1;
        }
    }
    Vec4::new(last, len, first, hit)
}

/// `interval.idvr_frustum`, pass 2 at pixel `px` of the pass-1 image `pass` (`size` pixels).
pub fn idvr_frustum(p: &Params, ivs: &Ivs, px: (i32, i32), pass: &[Vec4], size: [u32; 2]) -> Ivs {
    let Some(&(entry, _)) = ivs.0.first() else { return ivs.clone() };
    let d = u(p, "d") as i32;
    let s = (u(p, "stride") as i32).max(1);
    let (mut nearest, mut longest, mut depth_d) = (3.4e38f32, -1.0f32, 0.0f32);
    let mut dy = -d;
    while dy <= d {
        let mut dx = -d;
        while dx <= d {
            let q = (px.0 + dx, px.1 + dy);
            if q.0 >= 0 && q.1 >= 0 && q.0 < size[0] as i32 && q.1 < size[1] as i32 {
                let texel = pass[q.1 as usize * size[0] as usize + q.0 as usize];
                if texel.w > 0.0 {
                    nearest = nearest.min(glam::Vec2::new(dx as f32, dy as f32).length());
                    if texel.y > longest {
                        longest = texel.y;
                        depth_d = texel.x;
                    }
                }
            }
            dx += s;
        }
        dy += s;
    }
    if longest < 0.0 {
        return ivs.clone();
    }
    let r1_max = 2.0f32.sqrt() * d as f32;
    let r1 = if f(p, "r1") > 0.0 { f(p, "r1").min(r1_max) } else { r1_max };
    let r2 = f(p, "r2").min(r1);
    let rv = (depth_d - entry).max(0.0);
    let mut c = rv;
    if nearest > r2 {
        c = rv - rv * (nearest - r2) / (r1 - r2).max(1e-6);
    }
    if c <= 0.0 {
        return ivs.clone();
    }
    ivs.intersect(&Ivs::one(entry + c, T_FAR))
}
