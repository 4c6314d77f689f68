//! The oracle's model of segmented rendering: `classify.objects` and
//! `classify.smooth_boundaries` (nodes/classify/objects_common.wgsl,
//! objects.wgsl, smooth_boundaries.wgsl) and the two-level front-to-back
//! compositing that `composite.front_to_back` does for their segments. The
//! same steps as the WGSL, in the same f32 order.

use super::cutting::{FieldRef, Sampler, field_value};
use super::lut_lookup;
use crate::encoding::LUT2D_ROWS;
use crate::value::objects::ObjectTable;
use glam::{Mat3, Vec3, Vec4};

/// What `classify_object` reports (prelude `ObjectHit`): 1 + object index
/// (0: no segment), MIP segment or not, the value a MIP segment maximizes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Hit {
    pub id: u32,
    pub mip: bool,
    pub value: f32,
}

/// One objects node, ready to classify samples.
pub struct Objects<'a> {
    pub table: &'a ObjectTable,
    /// The whole atlas, and the node's first `tables` row in it.
    pub atlas: &'a [Vec<[f32; 4]>],
    pub base: usize,
    /// Ambient, diffuse, specular, shininess.
    pub light: Vec4,
    /// `classify.smooth_boundaries` with `enabled`: search and re-classify boundary samples.
    pub smooth: bool,
}

/// What a sample's classification reads besides the node.
pub struct Env<'a> {
    pub vols: [FieldRef; 4],
    /// The label map (nearest).
    pub labels: FieldRef,
    pub sample: Sampler<'a>,
    /// A volume slot's value range (for the normal floor).
    pub range: &'a dyn Fn(usize) -> (f32, f32),
    /// Orthographic camera: its viewing direction; perspective: the eye.
    pub ortho_forward: Option<Vec3>,
    pub eye: Vec3,
}

/// A field that samples nothing (prelude `field_none`).
pub fn field_none() -> FieldRef {
    FieldRef { slot: usize::MAX, m: glam::Mat4::ZERO, dims: Vec3::ZERO, nearest: false }
}

fn field_gradient(f: &FieldRef, world: Vec3, sample: Sampler) -> Vec3 {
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

fn normal_floor(range: (f32, f32)) -> f32 {
    1e-5 * range.0.abs().max(range.1.abs()).max(1e-12)
}

fn headlight_phong(c: Vec4, normal: Vec3, view: Vec3, k: Vec4) -> Vec4 {
    if normal.length_squared() < 0.25 {
        return c;
    }
    let n = if normal.dot(view) >= 0.0 { normal } else { -normal };
    let diff = n.dot(view).max(0.0);
    let spec = n.dot(view).max(0.0).powf(k.w);
    let rgb = c.truncate() * (k.x + k.y * diff) + Vec3::splat(k.z * spec);
    rgb.min(Vec3::ONE).extend(c.w)
}

impl Objects<'_> {
    fn row(&self, r: u32) -> &[[f32; 4]] {
        &self.atlas[self.base + r as usize]
    }

    /// The object a label says a point is in; invisible objects are the background.
    fn object_at(&self, pos: Vec3, env: &Env) -> usize {
        let l = field_value(&env.labels, pos, env.sample).round();
        if !(0.0..=65535.0).contains(&l) {
            return 0;
        }
        let i = l as usize;
        let o = self.row((i >> 8) as u32)[i & 255][0] as usize;
        if self.table.objects.get(o).is_none_or(|ob| !ob.visible) { 0 } else { o }
    }

    fn field(&self, o: usize, env: &Env) -> FieldRef {
        env.vols[(self.table.objects[o].components[0].volume as usize).min(3)]
    }

    /// §5.5's search along ± the gradient and eq. 1.
    fn smooth_object(&self, o: usize, pos: Vec3, env: &Env) -> usize {
        let rec = &self.table.objects[o];
        let f = self.field(o, env);
        let g = field_gradient(&f, pos, env.sample);
        let len = g.length();
        let slot_range = if f.slot == usize::MAX { (0.0, 0.0) } else { (env.range)(f.slot) };
        if len <= normal_floor(slot_range) {
            return o;
        }
        let dir = g / len;
        for i in 1..=rec.steps {
            for sgn in [1.0f32, -1.0] {
                let q = pos + sgn * i as f32 * rec.step * dir;
                let adj = self.object_at(q, env);
                if adj != o {
                    let (iso_cur, iso_adj) = (rec.boundary_iso, self.table.objects[adj].boundary_iso);
                    let i_cur = field_value(&f, pos, env.sample);
                    let i_adj = field_value(&self.field(adj, env), pos, env.sample);
                    return if i_adj > iso_adj && (iso_adj > iso_cur || i_cur < iso_cur) { adj } else { o };
                }
            }
        }
        o
    }

    /// The straight colour of the sample at `pos`, and its segment.
    pub fn classify(&self, pos: Vec3, env: &Env) -> (Vec4, Hit) {
        let mut o = self.object_at(pos, env);
        if self.smooth {
            o = self.smooth_object(o, pos, env);
        }
        self.classify_as(o, pos, env)
    }

    fn classify_as(&self, o: usize, pos: Vec3, env: &Env) -> (Vec4, Hit) {
        let rec = &self.table.objects[o];
        let none = (Vec4::ZERO, Hit::default());
        if !rec.visible {
            return none;
        }
        let (lo, hi) = (Vec3::from(rec.clip_min), Vec3::from(rec.clip_max));
        if pos.cmplt(lo).any() || pos.cmpgt(hi).any() {
            return none;
        }
        let rows = self.table.component_rows();
        let first: usize = self.table.objects[..o].iter().map(|x| x.components.len()).sum();
        let mode = rec.mode as u32;
        let (mut rgb, mut alpha) = (Vec3::ZERO, 0.0f32);
        let (mut value0, mut rgb0, mut normal0) = (0.0, Vec3::ZERO, Vec3::ZERO);
        for (k, comp) in rec.components.iter().enumerate() {
            let (row, is2d) = rows[first + k];
            let f = env.vols[(comp.volume as usize).min(3)];
            let value = field_value(&f, pos, env.sample);
            let x = super::window01(value, comp.window_center, comp.window_width);
            let mut g = Vec3::ZERO;
            if is2d || (k == 0 && (mode == 1 || mode == 3)) {
                g = field_gradient(&f, pos, env.sample);
            }
            let c = if is2d {
                let y = (g.length() / comp.gradient_max).clamp(0.0, 1.0);
                let v = y * (LUT2D_ROWS - 1) as f32;
                let r0 = (v.floor() as u32).min(LUT2D_ROWS as u32 - 1);
                let r1 = (r0 + 1).min(LUT2D_ROWS as u32 - 1);
                lut_lookup(self.row(row + r0), x).lerp(lut_lookup(self.row(row + r1), x), v - r0 as f32)
            } else {
                lut_lookup(self.row(row), x)
            };
            if k == 0 {
                value0 = value;
                rgb0 = c.truncate();
                let len = g.length();
                let floor = if f.slot == usize::MAX { normal_floor((0.0, 0.0)) } else { normal_floor((env.range)(f.slot)) };
                normal0 = if len > floor { -g / len } else { Vec3::ZERO };
            }
            let a = c.w * comp.weight;
            rgb += c.truncate() * a;
            alpha += a;
        }
        let mut col = if alpha > 0.0 { (rgb / alpha).extend(alpha.min(1.0)) } else { Vec4::ZERO };
        col.w *= rec.opacity;
        let view = match env.ortho_forward {
            Some(f) => -f,
            None => (env.eye - pos).normalize(),
        };
        let mut hit = Hit { id: o as u32 + 1, mip: false, value: value0 };
        match mode {
            1 => col = headlight_phong(col, normal0, view, self.light),
            2 => hit.mip = true,
            3 => {
                col = if value0 >= rec.iso { headlight_phong(rgb0.extend(rec.opacity), normal0, view, self.light) } else { Vec4::ZERO };
            }
            _ => {}
        }
        (col, hit)
    }
}

/// `composite.front_to_back`, two-level: segments of one object id; a MIP
/// segment composites its maximum-value sample's colour once, at its end.
#[derive(Default)]
pub struct TwoLevel {
    pub acc: Vec4,
    seg: u32,
    mip: bool,
    best: Vec4,
    best_value: f32,
}

impl TwoLevel {
    fn close(&mut self) {
        if self.mip {
            let a = self.best.w.clamp(0.0, 1.0);
            super::peeling::accumulate(&mut self.acc, self.best, a);
        }
        self.mip = false;
    }

    /// One sample; false stops the ray (early termination at `ert`).
    pub fn step(&mut self, c: Vec4, hit: Hit, step: f32, unit: f32, ert: f32) -> bool {
        if hit.id != self.seg {
            self.close();
            self.seg = hit.id;
        }
        if hit.mip {
            if !self.mip || hit.value > self.best_value {
                self.best = c;
                self.best_value = hit.value;
            }
            self.mip = true;
            return true;
        }
        super::peeling::accumulate(&mut self.acc, c, super::peeling::corrected(c.w, step, unit));
        self.acc.w < ert
    }

    pub fn finish(mut self) -> Vec4 {
        self.close();
        self.acc
    }
}
