//! `classify.objects` (nodes/classify/objects_common.wgsl, objects.wgsl):
//! segmented multi-volume rendering (Beyer §5.1, §5.4) — a label map picks
//! each sample's object, which classifies it by its own volume, table,
//! window, mode, clip box and opacity, or blends several volumes; the
//! segment goes to the composite (two-level rendering). The same steps as
//! the WGSL, in the same f32 order. `classify.smooth_boundaries` is this
//! model with §5.5's boundary search switched on.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{
    FieldRef, Sample, Sampler, field_gradient, field_none, field_value, headlight_phong, lut_lookup, normal_floor, window01,
};
use crate::reference::stages::{Classify, ClassifyCtx, Extra, Hit, Result};
use crate::value::objects::ObjectTable;
use crate::value::tf::LUT2D_ROWS;
use glam::{Vec3, Vec4};

/// One objects node, ready to classify samples.
pub struct Objects {
    table: ObjectTable,
    /// The node's first `tables` row in the atlas.
    base: usize,
    /// Ambient, diffuse, specular, shininess.
    light: Vec4,
    /// Search and re-classify boundary samples (`classify.smooth_boundaries` with `enabled`).
    smooth: bool,
}

/// What a sample's classification reads besides the node.
struct Env<'a> {
    vols: [FieldRef; 4],
    /// The label map (nearest).
    labels: FieldRef,
    atlas: &'a [Vec<[f32; 4]>],
    sample: Sampler<'a>,
    frame: &'a crate::encoding::FrameData,
    /// Orthographic camera: its viewing direction; perspective: the eye.
    ortho_forward: Option<Vec3>,
    eye: Vec3,
}

impl Env<'_> {
    fn range(&self, slot: usize) -> (f32, f32) {
        self.frame.volumes[slot].range
    }
}

/// `smooth`: whether the boundary search runs (smooth_boundaries' `enabled`).
pub fn objects_model(n: &NodeCtx, smooth: bool) -> Result<Objects> {
    let p = &n.params;
    Ok(Objects {
        table: p.objects("objects")?,
        base: n.lut("tables")?,
        light: Vec4::new(p.f32("ambient")?, p.f32("diffuse")?, p.f32("specular")?, p.f32("shininess")?),
        smooth,
    })
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Classify>> {
    Ok(Box::new(objects_model(n, false)?))
}

impl Classify for Objects {
    fn classify(&self, s: &Sample, ctx: &ClassifyCtx) -> (Vec4, Hit) {
        let handle = |k: usize| match ctx.extras.get(k) {
            Some(Extra::Handle(fr)) => *fr,
            _ => field_none(),
        };
        let env = Env {
            vols: std::array::from_fn(handle),
            labels: FieldRef { nearest: true, ..ctx.input },
            atlas: ctx.atlas,
            sample: ctx.sample,
            frame: ctx.frame,
            ortho_forward: ctx.frame.orthographic.then_some(ctx.frame.forward),
            eye: ctx.frame.eye,
        };
        self.classify_at(s.pos, &env)
    }
}

impl Objects {
    fn row<'a>(&self, env: &Env<'a>, r: u32) -> &'a [[f32; 4]] {
        &env.atlas[self.base + r as usize]
    }

    /// The object a label says a point is in; invisible objects are the background.
    fn object_at(&self, pos: Vec3, env: &Env) -> usize {
        let l = field_value(&env.labels, pos, env.sample).round();
        if !(0.0..=65535.0).contains(&l) {
            return 0;
        }
        let i = l as usize;
        let o = self.row(env, (i >> 8) as u32)[i & 255][0] as usize;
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
        let slot_range = if f.slot == usize::MAX { (0.0, 0.0) } else { env.range(f.slot) };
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
    fn classify_at(&self, pos: Vec3, env: &Env) -> (Vec4, Hit) {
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
            let x = window01(value, comp.window_center, comp.window_width);
            let mut g = Vec3::ZERO;
            if is2d || (k == 0 && (mode == 1 || mode == 3)) {
                g = field_gradient(&f, pos, env.sample);
            }
            let c = if is2d {
                let y = (g.length() / comp.gradient_max).clamp(0.0, 1.0);
                let v = y * (LUT2D_ROWS - 1) as f32;
                let r0 = (v.floor() as u32).min(LUT2D_ROWS as u32 - 1);
                let r1 = (r0 + 1).min(LUT2D_ROWS as u32 - 1);
                lut_lookup(self.row(env, row + r0), x).lerp(lut_lookup(self.row(env, row + r1), x), v - r0 as f32)
            } else {
                lut_lookup(self.row(env, row), x)
            };
            if k == 0 {
                value0 = value;
                rgb0 = c.truncate();
                let len = g.length();
                let floor = if f.slot == usize::MAX { normal_floor((0.0, 0.0)) } else { normal_floor(env.range(f.slot)) };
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
