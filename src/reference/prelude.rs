//! The oracle's twin of `src/wgsl/prelude.wgsl`: the sampling, geometry and
//! compositing helpers every node model uses, in the same f32 order as the
//! WGSL (trilinear fetches with clamped edges, ray–box entry and exit,
//! 256-texel table lookups, opacity correction, front-to-back "over").

use glam::{Mat3, Mat4, Vec3, Vec4};

/// `T_FAR` of the prelude: "never" along a ray.
pub const T_FAR: f32 = 3.4e38;

/// One volume's voxels as f32 (at its node's `time`), with its grid.
pub struct Grid {
    pub dims: [i32; 3],
    pub values: Vec<f32>,
}

impl Grid {
    fn fetch(&self, i: [i32; 3]) -> f32 {
        let c = |x: i32, d: i32| x.clamp(0, d - 1) as usize;
        let (x, y, z) = (c(i[0], self.dims[0]), c(i[1], self.dims[1]), c(i[2], self.dims[2]));
        self.values[x + self.dims[0] as usize * (y + self.dims[1] as usize * z)]
    }
    pub fn trilinear(&self, v: Vec3) -> f32 {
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
    pub fn nearest(&self, v: Vec3) -> f32 {
        let n = (v + Vec3::splat(0.5)).floor();
        self.fetch([n.x as i32, n.y as i32, n.z as i32])
    }
    /// Central differences of the trilinear field, voxel-index units.
    pub fn gradient(&self, v: Vec3) -> Vec3 {
        let d = |o: Vec3| self.trilinear(v + o) - self.trilinear(v - o);
        0.5 * Vec3::new(d(Vec3::X), d(Vec3::Y), d(Vec3::Z))
    }
    pub fn dims_f32(&self) -> Vec3 {
        Vec3::new(self.dims[0] as f32, self.dims[1] as f32, self.dims[2] as f32)
    }
    /// Whether voxel position `v` lies in the box [-0.5, dims - 0.5].
    pub fn contains(&self, v: Vec3) -> bool {
        v.cmpge(Vec3::splat(-0.5)).all() && v.cmple(self.dims_f32() - Vec3::splat(0.5)).all()
    }
}

/// The prelude's `Sample`: what a chain's nodes see of one sample point.
#[derive(Clone, Copy, Default)]
pub struct Sample {
    pub value: f32,
    /// World-space gradient (mm⁻¹), where the chain computes one.
    pub gradient: Vec3,
    /// Unit normal (−gradient), the cut face's normal on a clipped face, or zero.
    pub normal: Vec3,
    /// World position (mm).
    pub pos: Vec3,
}

/// The prelude's `Ray`; `focal` marks a lens's redirected ray.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub focal: bool,
}

/// A volume a node samples itself (the prelude's `FieldRef`).
#[derive(Clone, Copy)]
pub struct FieldRef {
    pub slot: usize,
    /// voxel ← world: the slot's inverse affine after its registration.
    pub m: Mat4,
    pub dims: Vec3,
    pub nearest: bool,
}

/// A field that samples nothing (prelude `field_none`).
pub fn field_none() -> FieldRef {
    FieldRef { slot: usize::MAX, m: Mat4::ZERO, dims: Vec3::ZERO, nearest: false }
}

/// Samples volume slot `slot` at a voxel position (trilinear, or nearest).
pub type Sampler<'a> = &'a dyn Fn(usize, Vec3, bool) -> f32;

/// The prelude's `field_value`: the field at a world point, 0 off its grid.
pub fn field_value(fr: &FieldRef, world: Vec3, sample: Sampler) -> f32 {
    let v = (fr.m * world.extend(1.0)).truncate();
    if v.cmplt(Vec3::splat(-0.5)).any() || v.cmpgt(fr.dims - Vec3::splat(0.5)).any() {
        return 0.0;
    }
    sample(fr.slot, v, fr.nearest)
}

/// Entry and exit t of a ray through the box [lo, hi] (entry > exit: a miss).
pub fn ray_box(o: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> (f32, f32) {
    let inv = Vec3::ONE / d;
    let ta = (lo - o) * inv;
    let tb = (hi - o) * inv;
    let (mn, mx) = (ta.min(tb), ta.max(tb));
    (mn.x.max(mn.y).max(mn.z), mx.x.min(mx.y).min(mx.z))
}

pub fn ray_sphere(o: Vec3, d: Vec3, c: Vec3, r: f32) -> (f32, f32) {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.dot(oc) - r * r);
    if disc < 0.0 {
        return (1.0, -1.0);
    }
    let h = disc.sqrt();
    (-b - h, -b + h)
}

/// The t range where the ray is inside the half-space n·x ≤ dist.
pub fn ray_halfspace(o: Vec3, d: Vec3, n: Vec3, dist: f32) -> (f32, f32) {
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

/// A table row at x in [0, 1], linear between texels (texel i at i / (W − 1)).
pub fn lut_lookup(row: &[[f32; 4]], x: f32) -> Vec4 {
    let w = row.len();
    let uu = x.clamp(0.0, 1.0) * (w - 1) as f32;
    let i0 = (uu.floor() as usize).min(w - 1);
    let i1 = (i0 + 1).min(w - 1);
    let fr = uu - i0 as f32;
    Vec4::from(row[i0]).lerp(Vec4::from(row[i1]), fr)
}

/// A value's position in the window (centre `c`, width `w`), clamped to [0, 1].
pub fn window01(v: f32, c: f32, w: f32) -> f32 {
    ((v - c) / w.max(1e-20) + 0.5).clamp(0.0, 1.0)
}

pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

pub fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Rotation by Euler angles in degrees, z · y · x (the prelude's `rotation3`).
pub fn rotation3(deg: Vec3) -> Mat3 {
    let r = deg * (std::f32::consts::PI / 180.0);
    Mat3::from_rotation_z(r.z) * Mat3::from_rotation_y(r.y) * Mat3::from_rotation_x(r.x)
}

/// Opacity correction for the sample distance (the prelude's `step_opacity`).
pub fn corrected(alpha: f32, step: f32, unit: f32) -> f32 {
    let a = alpha.clamp(0.0, 1.0);
    if a < 1.0 { 1.0 - (1.0 - a).powf(step / unit) } else { a }
}

/// Front-to-back "over" (the prelude's `composite_over`).
pub fn accumulate(acc: &mut Vec4, c: Vec4, a: f32) {
    *acc += (1.0 - acc.w) * (c.truncate() * a).extend(a);
}

/// Below this gradient magnitude (per mm) a volume of value range `range`
/// has no normal (the prelude's `normal_floor`).
pub fn normal_floor(range: (f32, f32)) -> f32 {
    1e-5 * range.0.abs().max(range.1.abs()).max(1e-12)
}

/// The prelude's `polygon_contains`: the even-odd rule at `pixel` (pixel
/// centres at +0.5) of an image of `size` pixels, in pixels, the crossing
/// compared without a division.
pub fn polygon_contains(poly: &[[f32; 2]], pixel: glam::Vec2, size: glam::Vec2) -> bool {
    let n = poly.len().min(crate::registry::POLYGON_MAX);
    if n < 3 {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let a = glam::Vec2::from(poly[i]) * size;
        let b = glam::Vec2::from(poly[j]) * size;
        if (a.y > pixel.y) != (b.y > pixel.y) {
            let lhs = (pixel.x - a.x) * (b.y - a.y);
            let rhs = (b.x - a.x) * (pixel.y - a.y);
            if (b.y > a.y && lhs < rhs) || (b.y < a.y && lhs > rhs) {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Sorted, disjoint [a, b] pieces of the ray parameter (the prelude's
/// `Intervals`, at most [`MAX_INTERVALS`] pieces).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ivs(pub Vec<(f32, f32)>);

/// The prelude's `MAX_INTERVALS`.
pub const MAX_INTERVALS: usize = crate::limits::MAX_INTERVALS;

impl Ivs {
    pub fn one(a: f32, b: f32) -> Ivs {
        let mut r = Ivs::default();
        r.push(a, b);
        r
    }
    pub fn push(&mut self, a: f32, b: f32) {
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

/// Scene-wide numbers per-ray bodies read from the frame uniform.
pub struct FrameCtx {
    pub step: f32,
    pub max_samples: u32,
    pub forward: Vec3,
}

/// The prelude's `field_gradient`: central differences of nearest voxel
/// values at the cell's corners, trilinearly weighted, in world units.
pub fn field_gradient(f: &FieldRef, world: Vec3, sample: Sampler) -> Vec3 {
    let v = (f.m * world.extend(1.0)).truncate();
    if v.cmplt(Vec3::splat(-0.5)).any() || v.cmpgt(f.dims - Vec3::splat(0.5)).any() {
        return Vec3::ZERO;
    }
    let b = v.floor();
    let fr = v - b;
    let mut acc = Vec3::ZERO;
    for n in 0..8u32 {
        let o = Vec3::new((n & 1) as f32, ((n >> 1) & 1) as f32, ((n >> 2) & 1) as f32);
        let p = b + o;
        // Voxel values: nearest fetches at voxel centres (the WGSL's field_fetch(…, true)).
        let t = |d: Vec3| sample(f.slot, p + d, true) - sample(f.slot, p - d, true);
        let g = 0.5 * Vec3::new(t(Vec3::X), t(Vec3::Y), t(Vec3::Z));
        let w = Vec3::select(o.cmpgt(Vec3::splat(0.5)), fr, Vec3::ONE - fr);
        acc += w.x * w.y * w.z * g;
    }
    Mat3::from_mat4(f.m).transpose() * acc
}

/// The prelude's `headlight_phong` (segmented objects' shading).
pub fn headlight_phong(c: Vec4, normal: Vec3, view: Vec3, k: Vec4) -> Vec4 {
    if normal.length_squared() < 0.25 {
        return c;
    }
    let n = if normal.dot(view) >= 0.0 { normal } else { -normal };
    let diff = n.dot(view).max(0.0);
    let spec = n.dot(view).max(0.0).powf(k.w);
    let rgb = c.truncate() * (k.x + k.y * diff) + Vec3::splat(k.z * spec);
    rgb.min(Vec3::ONE).extend(c.w)
}

/// The prelude's `cut_object`: keep `ivs` inside the object's range `c`
/// (inclusion, mode 0) or outside it (exclusion).
pub fn cut_object(ivs: &Ivs, c: (f32, f32), mode: u32) -> Ivs {
    if mode == 0 {
        if c.0 > c.1 {
            return Ivs::default();
        }
        return ivs.intersect(&Ivs::one(c.0, c.1));
    }
    ivs.subtract(c.0, c.1)
}

/// Precomputed gradients of one volume (central differences at voxel
/// centres, `crate::encoding::central_gradients_at`), sampled trilinearly
/// with clamped edges like the prelude's `voxel_gradient_tex`.
pub struct GradientGrid {
    pub dims: [i32; 3],
    pub values: Vec<[f32; 4]>,
}

impl GradientGrid {
    pub fn at(&self, v: Vec3) -> Vec3 {
        let dims = self.dims;
        let b = v.floor();
        let fr = v - b;
        let mut acc = Vec3::ZERO;
        for corner in 0..8 {
            let o = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let idx: Vec<usize> = (0..3).map(|a| ((b[a] as i32 + o[a]).clamp(0, dims[a] - 1)) as usize).collect();
            let w: f32 = (0..3).map(|a| if o[a] == 1 { fr[a] } else { 1.0 - fr[a] }).product();
            let g = self.values[idx[0] + dims[0] as usize * (idx[1] + dims[1] as usize * idx[2])];
            acc += w * Vec3::new(g[0], g[1], g[2]);
        }
        acc
    }
}
