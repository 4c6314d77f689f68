//! The CPU reference ray caster: the oracle the GPU images are tested
//! against. It implements the same semantics as the generated shader —
//! camera rays through pixel centres, each volume's own box, samples at
//! `entry + (n + ½)·step`, hand-written trilinear interpolation (of each volume at its
//! node's `time`, blended from two frames as the renderer uploads it), 256-texel
//! LUT rows, opacity correction, early ray termination — for the node kinds
//! it models, in plain Rust with glam. A graph using a kind it does not model
//! is an error, never a silent difference. A volume pass's mask has its own
//! oracle, [`volume_pass`]; [`render`] takes whatever volume the caller puts
//! in the pass's slot.

mod cutting;
mod mask;
mod objects;
mod peeling;

pub use mask::volume_pass;

use crate::compile::plan::{ExtraSource, Plan};
use crate::encoding::{self, FrameData};
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::value::Typed;
use crate::volume::Volume;
use cutting::{FieldRef, FrameCtx, IntervalArg, Ivs, Ray};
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
    gradient: Vec3,
    normal: Vec3,
    pos: Vec3,
}

fn rotation3(deg: Vec3) -> Mat3 {
    let r = deg * (std::f32::consts::PI / 180.0);
    Mat3::from_rotation_z(r.z) * Mat3::from_rotation_y(r.y) * Mat3::from_rotation_x(r.x)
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

fn window01(v: f32, c: f32, w: f32) -> f32 {
    ((v - c) / w.max(1e-20) + 0.5).clamp(0.0, 1.0)
}

fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The value an extra input arrives as: a sample of another volume, or a
/// control node's point / plane.
#[derive(Clone, Copy)]
enum Extra {
    Field(Sample),
    /// A `handle` field input (or an unconnected optional one: `field_none`).
    Handle(FieldRef),
    Plane {
        normal: Vec3,
        point: Vec3,
    },
    Point(Vec3),
}

fn extra_field(x: &[Extra]) -> Sample {
    match x.first() {
        Some(Extra::Field(s)) => *s,
        _ => Sample::default(),
    }
}

struct ClipResult {
    keep: bool,
    dist: f32,
    normal: Vec3,
}

fn clip_eval(kind: &str, p: &Params, pos: Vec3, x: &[Extra]) -> ClipResult {
    match kind {
        "clip.mask" => {
            let inside = extra_field(x).value > f(p, "threshold");
            ClipResult { keep: if u(p, "keep") == 1 { inside } else { !inside }, dist: 3.4e38, normal: Vec3::ZERO }
        }
        "clip.plane" => {
            let Some(Extra::Plane { normal, point }) = x.first().copied() else {
                return ClipResult { keep: true, dist: f32::MAX, normal: Vec3::ZERO };
            };
            let len = normal.length();
            if len < 1e-9 {
                return ClipResult { keep: true, dist: 3.4e38, normal: Vec3::ZERO };
            }
            let flip = u(p, "flip") == 1;
            let n = if flip { -normal / len } else { normal / len };
            let off = if flip { -f(p, "offset") } else { f(p, "offset") };
            let d = (pos - point).dot(n) - off;
            ClipResult { keep: d <= 0.0, dist: -d, normal: n }
        }
        _ => {
            // clip.box
            let r = rotation3(v3(p, "rotate"));
            let local = r.transpose() * (pos - v3(p, "center"));
            let q = local.abs() - 0.5 * v3(p, "size");
            let mut axis = 0;
            if q.y > q.x && q.y >= q.z {
                axis = 1;
            } else if q.z > q.x && q.z > q.y {
                axis = 2;
            }
            let mut outward = Vec3::ZERO;
            outward[axis] = if local[axis] >= 0.0 { 1.0 } else { -1.0 };
            let face = r * outward;
            let inside = -q.max_element();
            if u(p, "keep") == 0 {
                ClipResult { keep: inside >= 0.0, dist: inside, normal: face }
            } else {
                ClipResult { keep: inside <= 0.0, dist: q.max(Vec3::ZERO).length(), normal: -face }
            }
        }
    }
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

fn focus(c: Vec4, s: &Sample, p: &Params, x: &[Extra]) -> Vec4 {
    let Some(Extra::Point(point)) = x.first().copied() else { return c };
    let d = ((s.pos - point).length() - f(p, "radius")).max(0.0) / f(p, "width");
    let fo = match u(p, "falloff") {
        0 => (1.0 - d).clamp(0.0, 1.0),
        1 => 1.0 - smoothstep(0.0, 1.0, d),
        _ => (-0.5 * d * d).exp(),
    };
    let mix = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let grey = Vec3::splat(luminance(c.truncate()));
    let rgb = grey.lerp(c.truncate(), mix(f(p, "min_saturation"), 1.0, fo));
    rgb.extend(c.w * mix(f(p, "min_opacity"), 1.0, fo))
}

fn combine(kind: &str, p: &Params, cs: &[Vec4]) -> Vec4 {
    let blend = |skip: Option<usize>, weights: Option<Vec4>| {
        let mut rgb = Vec3::ZERO;
        let mut alpha = 0.0;
        for (i, col) in cs.iter().enumerate() {
            if Some(i) == skip {
                continue;
            }
            let wgt = match weights {
                Some(w) if i < 4 => w[i],
                _ => 1.0,
            };
            let ai = col.w * wgt;
            rgb += col.truncate() * ai;
            alpha += ai;
        }
        if alpha <= 0.0 { Vec4::ZERO } else { (rgb / alpha).extend(alpha.min(1.0)) }
    };
    match kind {
        "combine.linear" => blend(None, Some(v4(p, "weights"))),
        "combine.opacity_color" => {
            let (a, b) = (cs[0], cs[cs.len() - 1]);
            let mut w = f(p, "color_weight");
            if u(p, "follow_color_opacity") == 1 {
                w *= b.w;
            }
            a.truncate().lerp(b.truncate(), w).extend(a.w)
        }
        "combine.threshold_override" => {
            let k = (u(p, "override_input").max(1) as usize).min(cs.len()) - 1;
            if cs[k].w > f(p, "level") { cs[k] } else { blend(Some(k), None) }
        }
        _ => {
            // combine.max
            let (rgb, alpha) = cs.iter().fold((Vec3::ZERO, 0.0f32), |(rgb, a), c| (rgb.max(c.truncate() * c.w), a.max(c.w)));
            if alpha <= 0.0 { Vec4::ZERO } else { (rgb / alpha).min(Vec3::ONE).extend(alpha) }
        }
    }
}

enum Composite {
    OpacityPeeling(peeling::OpacityPeeling),
    SkullPeeling(peeling::SkullPeeling),
    ClippedSkullPeeling(peeling::ClippedSkullPeeling),
    FrontToBack { two: objects::TwoLevel, ert: f32 },
    Mip(Vec4),
    Minip(Vec4, bool),
    Average(Vec4, f32),
    FirstHit { hit: Vec4, threshold: f32 },
}

const MODELLED: &[&str] = &[
    "volume",
    "transform",
    "clip.plane",
    "clip.box",
    "clip.mask",
    "pass.skull_mask",
    "classify.lut1d",
    "classify.masked",
    "classify.lut2d",
    "classify.objects",
    "classify.smooth_boundaries",
    "shade.phong",
    "modulate.focus",
    "combine.linear",
    "combine.max",
    "combine.opacity_color",
    "combine.threshold_override",
    "composite.front_to_back",
    "composite.mip",
    "composite.minip",
    "composite.average",
    "composite.first_hit",
    "composite.opacity_peeling",
    "composite.skull_peeling",
    "composite.clipped_skull_peeling",
    "control.plane",
    "control.point",
    "modulate.probe",
    "section.plane",
    "ray.lens",
];

struct NodeModel {
    kind: String,
    params: Params,
    /// Indices into the chain's extras, in argument order.
    extras: Vec<usize>,
    /// Atlas rows of the node's LUT resources, by resource name.
    luts: BTreeMap<String, usize>,
}

enum ExtraModel {
    Field { slot: usize, m: Mat4, interpolation: u32 },
    Handle(FieldRef),
    Plane { normal: Vec3, point: Vec3 },
    Point(Vec3),
}

struct ChainModel {
    /// Gradients from the precomputed texture (central differences at voxel
    /// centres, interpolated) instead of central differences on the fly.
    precomputed: bool,
    slot: usize,
    m: Mat4,
    interpolation: u32,
    classify_gradient: bool,
    ops_gradient: bool,
    clips: Vec<NodeModel>,
    classify: NodeModel,
    ops: Vec<NodeModel>,
    extras: Vec<ExtraModel>,
    /// The chain's own field as a handle (kinds with `needs = ["input_handle"]`).
    input_ref: FieldRef,
    /// A segmented classify's object table, first atlas row, light and smoothing.
    objects: Option<(crate::value::objects::ObjectTable, usize, Vec4, bool)>,
}

/// Renders `g` on the CPU; straight-alpha float RGBA per pixel, row by row.
pub fn render(g: &SceneGraph, reg: &Registry, plan: &Plan, volumes: &[&Volume], size: [u32; 2]) -> Result<Vec<Vec4>, String> {
    cast(g, reg, plan, volumes, size, None).map(|(pixels, _)| pixels)
}

/// The world point a click on `pixel` of an image of `size` picks: where the
/// pixel's ray, exactly as this reference (and so the GPU) casts it, makes
/// the pixel's colour — clips, cuts, peeling, objects, lenses and all.
/// Accumulating composites: the last sample at which the accumulated opacity
/// rises through half its final value (after a peeling reset, in the layer
/// that shows); MIP / MinIP: the sample kept; average: the first sample
/// with any opacity; first hit: the hit. None where the pixel shows nothing.
pub fn pick(
    g: &SceneGraph,
    reg: &Registry,
    plan: &Plan,
    volumes: &[&Volume],
    size: [u32; 2],
    pixel: [u32; 2],
) -> Result<Option<Vec3>, String> {
    if pixel[0] >= size[0] || pixel[1] >= size[1] {
        return Ok(None);
    }
    let (_, trace) = cast(g, reg, plan, volumes, size, Some(pixel))?;
    Ok(trace.pick())
}

/// One composited sample of a traced ray.
struct TraceStep {
    pos: Vec3,
    /// The sample's combined colour.
    colour: Vec4,
    /// The composite's accumulated opacity after it (accumulating kinds).
    accumulated: Option<f32>,
}

#[derive(Default)]
struct Trace {
    steps: Vec<TraceStep>,
    /// Set by a first-hit composite: where it stopped.
    first_hit: Option<Vec3>,
    /// Inside a lens: where its focal ray found the sample it shows.
    lens_hit: Option<Vec3>,
    /// How the composite makes the pixel (set as steps are recorded).
    rule: PickRule,
}

/// Which sample makes a pixel's colour, by composite kind.
#[derive(Default, Clone, Copy)]
enum PickRule {
    /// Accumulating kinds: where the opacity rises through half its final value.
    #[default]
    HalfOpacity,
    /// MIP: the most opaque sample.
    Brightest,
    /// MinIP: the least opaque sample.
    Darkest,
    /// Average: the first sample with any opacity.
    FirstOpaque,
    /// First hit: the sample it stopped at.
    FirstHit,
}

impl Trace {
    fn pick(&self) -> Option<Vec3> {
        if self.lens_hit.is_some() {
            return self.lens_hit;
        }
        let at = |i: Option<usize>| i.map(|i| self.steps[i].pos);
        let best = |better: fn(f32, f32) -> bool| {
            let mut best: Option<usize> = None;
            for (i, s) in self.steps.iter().enumerate().filter(|(_, s)| s.colour.w > 0.0) {
                if best.is_none_or(|b| better(s.colour.w, self.steps[b].colour.w)) {
                    best = Some(i);
                }
            }
            at(best)
        };
        match self.rule {
            PickRule::Brightest => best(|a, b| a > b),
            PickRule::Darkest => best(|a, b| a < b),
            PickRule::FirstOpaque => at(self.steps.iter().position(|s| s.colour.w > 0.0)),
            PickRule::FirstHit => self.first_hit,
            PickRule::HalfOpacity => {
                let last = self.steps.last()?.accumulated?;
                if last <= 0.0 {
                    return None;
                }
                let half = 0.5 * last;
                let mut below = true;
                let mut pick = None;
                for s in &self.steps {
                    let a = s.accumulated.unwrap_or(0.0);
                    if below && a >= half {
                        pick = Some(s.pos);
                    }
                    below = a < half;
                }
                pick
            }
        }
    }
}

impl Composite {
    fn pick_rule(&self) -> PickRule {
        match self {
            Composite::Mip(_) => PickRule::Brightest,
            Composite::Minip(..) => PickRule::Darkest,
            Composite::Average(..) => PickRule::FirstOpaque,
            Composite::FirstHit { .. } => PickRule::FirstHit,
            _ => PickRule::HalfOpacity,
        }
    }

    /// The opacity accumulated so far (the kinds that accumulate).
    fn accumulated(&self) -> Option<f32> {
        match self {
            Composite::FrontToBack { two, .. } => Some(two.acc.w),
            Composite::OpacityPeeling(p) => Some(p.alpha()),
            Composite::SkullPeeling(p) => Some(p.alpha()),
            Composite::ClippedSkullPeeling(p) => Some(p.alpha()),
            _ => None,
        }
    }
}

/// Casts every pixel (`only` none) or one pixel, whose samples it then
/// also traces.
fn cast(
    g: &SceneGraph,
    reg: &Registry,
    plan: &Plan,
    volumes: &[&Volume],
    size: [u32; 2],
    only: Option<[u32; 2]>,
) -> Result<(Vec<Vec4>, Trace), String> {
    let frame: FrameData = encoding::frame_data(g, plan, volumes, size);
    let luts = encoding::lut_rows(plan, g, reg).map_err(|d| d.to_string())?;
    let params = |id: u32| encoding::node_params(g, reg, id).map_err(|d| d.to_string());
    let kind = |id: u32| g.node(id).map(|n| n.kind.clone()).unwrap_or_default();
    for inst in &plan.instances {
        if !MODELLED.contains(&inst.kind.as_str()) && !cutting::INTERVAL_KINDS.contains(&inst.kind.as_str()) {
            return Err(format!("the reference does not model `{}`", inst.kind));
        }
    }
    let needs_gradient = |id: u32| reg.kind(&kind(id)).is_some_and(|k| k.needs_gradient);
    let registration = |ts: &[u32]| -> Result<Mat4, String> {
        let mut m = Mat4::IDENTITY;
        for t in ts {
            m = transform_matrix(&params(*t)?) * m;
        }
        Ok(m)
    };
    // Each volume at its node's `time` (a blend of two frames for a 4D file),
    // exactly the values the renderer uploads.
    let times = encoding::volume_times(plan, g, reg).map_err(|d| d.to_string())?;
    let frames: Vec<Vec<f32>> = volumes.iter().zip(&times).map(|(v, t)| v.time_f32(*t)).collect();
    let grids: Vec<Grid> = volumes
        .iter()
        .zip(&frames)
        .map(|(v, vals)| Grid { dims: [v.dims[0] as i32, v.dims[1] as i32, v.dims[2] as i32], values: vals })
        .collect();
    // Per-ray nodes: their parameters, field handles and LUT rows.
    let lut_row = |id: u32| plan.luts.iter().find(|l| l.node == id).map(|l| l.row as usize);
    let mut per_ray: BTreeMap<u32, (String, Params, Vec<PerRayArg>)> = BTreeMap::new();
    for r in &plan.per_ray {
        let mut args = Vec::new();
        for e in &r.extras {
            args.push(match &e.source {
                ExtraSource::Field { volume_slot, volume, transforms } => PerRayArg::Field(FieldRef {
                    slot: *volume_slot,
                    m: frame.volumes[*volume_slot].voxel_from_world * registration(transforms)?.inverse(),
                    dims: {
                        let d = frame.volumes[*volume_slot].dims;
                        Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32)
                    },
                    nearest: u(&params(*volume)?, "interpolation") == 1,
                }),
                ExtraSource::Intervals { node } => PerRayArg::Intervals(*node),
                ExtraSource::Chain { chain } => PerRayArg::Chain(*chain),
                ExtraSource::Control { .. } | ExtraSource::Unconnected => {
                    return Err(format!("the reference does not model control or unconnected inputs of `{}`", kind(r.node)));
                }
            });
        }
        per_ray.insert(r.node, (kind(r.node), params(r.node)?, args));
    }
    let mut chains = Vec::new();
    for c in &plan.chains {
        let model = |id: u32| -> Result<NodeModel, String> {
            Ok(NodeModel {
                kind: kind(id),
                params: params(id)?,
                extras: c.extras.iter().enumerate().filter(|(_, e)| e.node == id).map(|(j, _)| j).collect(),
                luts: plan.luts.iter().filter(|l| l.node == id).map(|l| (l.resource.clone(), l.row as usize)).collect(),
            })
        };
        let mut extras = Vec::new();
        let dims_at = |k: usize| {
            let d = frame.volumes[k].dims;
            Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32)
        };
        for e in &c.extras {
            extras.push(match &e.source {
                ExtraSource::Field { volume_slot, volume, transforms } if e.handle => ExtraModel::Handle(FieldRef {
                    slot: *volume_slot,
                    m: frame.volumes[*volume_slot].voxel_from_world * registration(transforms)?.inverse(),
                    dims: dims_at(*volume_slot),
                    nearest: u(&params(*volume)?, "interpolation") == 1,
                }),
                ExtraSource::Unconnected => ExtraModel::Handle(objects::field_none()),
                ExtraSource::Field { volume_slot, volume, transforms } => ExtraModel::Field {
                    slot: *volume_slot,
                    m: frame.volumes[*volume_slot].voxel_from_world * registration(transforms)?.inverse(),
                    interpolation: u(&params(*volume)?, "interpolation"),
                },
                ExtraSource::Control { node, ty } => {
                    let p = params(*node)?;
                    if ty == "Plane" {
                        ExtraModel::Plane { normal: v3(&p, "normal"), point: v3(&p, "point") }
                    } else {
                        ExtraModel::Point(v3(&p, "pos"))
                    }
                }
                ExtraSource::Intervals { .. } | ExtraSource::Chain { .. } => {
                    return Err("a chain node cannot take intervals or chain colours".into());
                }
            });
        }
        let classify_gradient = needs_gradient(c.classify) || c.clips.iter().any(|id| needs_gradient(*id));
        let precomputed = match c.gradient_mode {
            Some(n) => params(n)?.get("gradient") == Some(&Typed::U32(1)),
            None => false,
        };
        let chain_m = frame.volumes[c.volume_slot].voxel_from_world * registration(&c.transforms)?.inverse();
        let classify_p = params(c.classify)?;
        let objects = match classify_p.get("objects") {
            Some(Typed::Objects(t)) => Some((
                (**t).clone(),
                plan.luts.iter().find(|l| l.node == c.classify).map_or(0, |l| l.row as usize),
                Vec4::new(f(&classify_p, "ambient"), f(&classify_p, "diffuse"), f(&classify_p, "specular"), f(&classify_p, "shininess")),
                kind(c.classify) == "classify.smooth_boundaries" && u(&classify_p, "enabled") == 1,
            )),
            _ => None,
        };
        chains.push(ChainModel {
            input_ref: FieldRef {
                slot: c.volume_slot,
                m: chain_m,
                dims: dims_at(c.volume_slot),
                nearest: u(&params(c.volume)?, "interpolation") == 1,
            },
            objects,
            precomputed,
            slot: c.volume_slot,
            m: frame.volumes[c.volume_slot].voxel_from_world * registration(&c.transforms)?.inverse(),
            interpolation: u(&params(c.volume)?, "interpolation"),
            classify_gradient,
            ops_gradient: c.colour_ops.iter().any(|id| needs_gradient(*id)),
            clips: c.clips.iter().map(|id| model(*id)).collect::<Result<_, _>>()?,
            classify: model(c.classify)?,
            ops: c.colour_ops.iter().map(|id| model(*id)).collect::<Result<_, _>>()?,
            extras,
        });
    }
    let combine_kind = kind(plan.combine);
    let combine_p = params(plan.combine)?;
    let composite_kind = kind(plan.composite);
    let composite_p = params(plan.composite)?;
    // Precomputed gradient grids, for the slots that use them.
    let grad_grids: Vec<Option<Vec<[f32; 4]>>> = (0..volumes.len())
        .map(|k| chains.iter().any(|c| c.slot == k && c.precomputed).then(|| encoding::central_gradients_at(volumes[k], times[k], |_| {})))
        .collect();
    let grad_at = |slot: usize, v: Vec3| -> Vec3 {
        let grid = grad_grids[slot].as_ref().expect("precomputed gradients exist for this slot");
        let dims = grids[slot].dims;
        let b = v.floor();
        let fr = v - b;
        let mut acc = Vec3::ZERO;
        for corner in 0..8 {
            let o = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let idx: Vec<usize> = (0..3).map(|a| ((b[a] as i32 + o[a]).clamp(0, dims[a] - 1)) as usize).collect();
            let w: f32 = (0..3).map(|a| if o[a] == 1 { fr[a] } else { 1.0 - fr[a] }).product();
            let g = grid[idx[0] + dims[0] as usize * (idx[1] + dims[1] as usize * idx[2])];
            acc += w * Vec3::new(g[0], g[1], g[2]);
        }
        acc
    };
    let dims_of = |slot: usize| Vec3::new(grids[slot].dims[0] as f32, grids[slot].dims[1] as f32, grids[slot].dims[2] as f32);
    let inside_box = |v: Vec3, slot: usize| v.cmpge(Vec3::splat(-0.5)).all() && v.cmple(dims_of(slot) - Vec3::splat(0.5)).all();
    let sample =
        |slot: usize, v: Vec3, interpolation: u32| if interpolation == 1 { grids[slot].nearest(v) } else { grids[slot].trilinear(v) };

    let sample_dyn = |slot: usize, v: Vec3, nearest: bool| sample(slot, v, if nearest { 1 } else { 0 });
    // The composite's field inputs (the skull-peeling CT), sampled at a world point.
    let composite_fields: Vec<FieldRef> = per_ray
        .get(&plan.composite)
        .map(|(_, _, args)| args.iter().filter_map(|a| if let PerRayArg::Field(f) = a { Some(*f) } else { None }).collect())
        .unwrap_or_default();
    // Its rgba inputs (in port-name order): the chains whose colours it receives.
    let composite_chains: Vec<usize> = per_ray
        .get(&plan.composite)
        .map(|(_, _, args)| args.iter().filter_map(|a| if let PerRayArg::Chain(c) = a { Some(*c) } else { None }).collect())
        .unwrap_or_default();
    // `cols`: every chain's colour at the sample (empty for a section, which
    // is no chain's sample: the rgba inputs are clear there, as on the GPU).
    let composite_step = |comp: &mut Composite, c: Vec4, cols: &[Vec4], inside: u32, index: u32, pos: Vec3, hit: objects::Hit| -> bool {
        let premul = (c.truncate() * c.w).extend(c.w);
        let chain_colour = |k: usize| composite_chains.get(k).and_then(|c| cols.get(*c)).copied().unwrap_or(Vec4::ZERO);
        match comp {
            Composite::ClippedSkullPeeling(cp) => {
                let bone = composite_fields.first().map_or(0.0, |fr| cutting::field_value(fr, pos, &sample_dyn));
                cp.step(c, chain_colour(0), chain_colour(1), index, bone, frame.step_mm, frame.opacity_unit)
            }
            Composite::OpacityPeeling(op) => op.step(c, frame.step_mm, frame.opacity_unit),
            Composite::SkullPeeling(sp) => {
                let bone = composite_fields.first().map_or(0.0, |fr| cutting::field_value(fr, pos, &sample_dyn));
                sp.step(c, index, bone, frame.step_mm, frame.opacity_unit)
            }
            Composite::FrontToBack { two, ert } => two.step(c, hit, frame.step_mm, frame.opacity_unit, *ert),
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
            Composite::FirstHit { hit, threshold } => {
                if c.w >= *threshold && c.w > 0.0 {
                    *hit = c.truncate().extend(1.0);
                    false
                } else {
                    true
                }
            }
        }
    };
    let fctx = FrameCtx { step: frame.step_mm, max_samples: frame.max_samples, forward: frame.forward };
    let (w, h) = (size[0] as usize, size[1] as usize);
    let camera_ray = |px: usize, py: usize| -> Ray {
        let (origin, dir) = encoding::camera_ray(&frame, Vec2::new(px as f32 + 0.5, py as f32 + 0.5));
        Ray { origin, dir, focal: false }
    };
    // Pre-passes first, as on the GPU: one texel per pixel.
    let mut pass_images: BTreeMap<u32, Vec<Vec4>> = BTreeMap::new();
    for node in plan.passes.iter().filter(|p| p.writes == "texture").filter_map(|p| p.node) {
        let (_, p, args) = &per_ray[&node];
        let Some(PerRayArg::Field(voi)) = args.first() else { return Err("the idvr pre-pass needs its VOI".into()) };
        let mut img = Vec::with_capacity(w * h);
        // Casting one pixel reads only the texels within `d` of it.
        let reach = u(p, "d") as i64;
        let needed =
            |px: usize, py: usize| only.is_none_or(|[x, y]| (px as i64 - x as i64).abs() <= reach && (py as i64 - y as i64).abs() <= reach);
        for py in 0..h {
            for px in 0..w {
                if !needed(px, py) {
                    img.push(Vec4::ZERO);
                    continue;
                }
                let r = camera_ray(px, py);
                let o = (voi.m * r.origin.extend(1.0)).truncate();
                let d = (voi.m * r.dir.extend(0.0)).truncate();
                let (t0, t1) = cutting::ray_box(o, d, Vec3::splat(-0.5), voi.dims - Vec3::splat(0.5));
                img.push(cutting::idvr_pre_pass(p, &r, &Ivs::one(t0.max(0.0), t1), voi, &fctx, &sample_dyn));
            }
        }
        pass_images.insert(node, img);
    }
    let mut out = Vec::with_capacity(w * h);
    let mut trace = Trace::default();
    let bg = Vec4::from(frame.background);
    let pixels: Vec<(usize, usize)> = match only {
        Some([x, y]) => vec![(x as usize, y as usize)],
        None => (0..h).flat_map(|py| (0..w).map(move |px| (px, py))).collect(),
    };
    let tracing = only.is_some();
    let mut record = |comp: &Composite, pos: Vec3, colour: Vec4| {
        if tracing {
            if let Composite::FirstHit { hit, .. } = comp
                && hit.w > 0.0
                && trace.first_hit.is_none()
            {
                trace.first_hit = Some(pos);
            }
            trace.rule = comp.pick_rule();
            trace.steps.push(TraceStep { pos, colour, accumulated: comp.accumulated() });
        }
    };
    for (px, py) in pixels {
        let camera = camera_ray(px, py);
        let ray = match plan.ray.and_then(|r| per_ray.get(&r)) {
            Some((k, p, _)) if k == "ray.lens" => cutting::lens_ray(p, camera, &fctx),
            _ => camera,
        };
        let (origin, dir) = (ray.origin, ray.dir);
        let ray_in = |m: &Mat4| ((*m * origin.extend(1.0)).truncate(), (*m * dir.extend(0.0)).truncate());
        let rays: Vec<(Vec3, Vec3)> = chains.iter().map(|c| ray_in(&c.m)).collect();
        let extra_rays: Vec<Vec<Option<(Vec3, Vec3)>>> = chains
            .iter()
            .map(|c| c.extras.iter().map(|e| if let ExtraModel::Field { m, .. } = e { Some(ray_in(m)) } else { None }).collect())
            .collect();
        // Each chain's intervals: its box in front of the eye, cut by the
        // interval nodes that apply to it; the loop walks their union.
        let mut ivs_c: Vec<Ivs> = chains
            .iter()
            .zip(&rays)
            .map(|(c, (o, d))| {
                let (t0, t1) = cutting::ray_box(*o, *d, Vec3::splat(-0.5), dims_of(c.slot) - Vec3::splat(0.5));
                Ivs::one(t0.max(0.0), t1)
            })
            .collect();
        let mut cut = vec![false; chains.len()];
        for use_ in &plan.intervals {
            for &c in &use_.chains {
                cut[c] = true;
                let px = PixelPasses { fr: &fctx, sample: &sample_dyn, pixel: (px as i32, py as i32), size, passes: &pass_images };
                ivs_c[c] = eval_interval(use_.node, &per_ray, &ray, &ivs_c[c], &px, 0)?;
            }
        }
        let union = ivs_c.iter().skip(1).fold(ivs_c[0].clone(), |acc, x| acc.union(x));
        let step = frame.step_mm;
        if ray.focal
            && let Some((_, p, args)) = plan.ray.and_then(|r| per_ray.get(&r))
        {
            let Some(PerRayArg::Field(fr)) = args.first() else { return Err("ray.lens needs its volume".into()) };
            let row = &luts[lut_row(plan.ray.unwrap_or_default()).unwrap_or(0)];
            let (c, at) = cutting::lens_focal(p, &ray, &union, fr, row, &fctx, &sample_dyn);
            trace.lens_hit = at;
            out.push(c + (1.0 - c.w) * (bg.truncate() * bg.w).extend(bg.w));
            continue;
        }
        // Sections: (t, straight colour), composited once each, in depth order among the samples.
        let mut sections: Vec<(f32, Vec4, bool)> = Vec::new();
        for sec in &plan.sections {
            let (_, p, args) = &per_ray[sec];
            let Some(PerRayArg::Field(fr)) = args.first() else { return Err("section.plane needs its volume".into()) };
            let st = cutting::section_t(p, &ray);
            let sc = if st >= 0.0 { cutting::section(p, &ray, st, fr, &luts[lut_row(*sec).unwrap_or(0)], &sample_dyn) } else { Vec4::ZERO };
            sections.push((st, sc, st < 0.0 || sc.w <= 0.0));
        }
        let mut comp = match composite_kind.as_str() {
            "composite.front_to_back" => Composite::FrontToBack { two: objects::TwoLevel::default(), ert: f(&composite_p, "ert") },
            "composite.mip" => Composite::Mip(Vec4::ZERO),
            "composite.minip" => Composite::Minip(Vec4::ONE, false),
            "composite.average" => Composite::Average(Vec4::ZERO, 0.0),
            "composite.opacity_peeling" => Composite::OpacityPeeling(peeling::OpacityPeeling::new(&composite_p)),
            "composite.skull_peeling" => Composite::SkullPeeling(peeling::SkullPeeling::new(&composite_p)),
            "composite.clipped_skull_peeling" => Composite::ClippedSkullPeeling(peeling::ClippedSkullPeeling::new(
                &composite_p,
                Vec2::new(px as f32 + 0.5, py as f32 + 0.5),
                Vec2::new(w as f32, h as f32),
            )),
            _ => Composite::FirstHit { hit: Vec4::ZERO, threshold: f(&composite_p, "threshold") },
        };
        let mut index = 0u32;
        let mut done = false;
        for &(a, b) in &union.0 {
            if done {
                break;
            }
            let mut k = 0u32;
            let mut t = a + 0.5 * step;
            while t <= b && index < frame.max_samples {
                for sec in sections.iter_mut() {
                    if !sec.2 && !done && t >= sec.0 {
                        sec.2 = true;
                        let at = ray.origin + sec.0 * ray.dir;
                        done = !composite_step(&mut comp, sec.1, &[], 1, index, at, objects::Hit::default());
                        record(&comp, at, sec.1);
                    }
                }
                if done {
                    break;
                }
                let pos = origin + t * dir;
                let mut inside = 0u32;
                let mut hit = objects::Hit::default();
                let mut cols = Vec::with_capacity(chains.len());
                for (ci, ((c, (o, d)), xr)) in chains.iter().zip(&rays).zip(&extra_rays).enumerate() {
                    let v = *o + t * *d;
                    let mut col = Vec4::ZERO;
                    if inside_box(v, c.slot) && (!cut[ci] || ivs_c[ci].contains(t)) {
                        let mut s = Sample { value: sample(c.slot, v, c.interpolation), pos, ..Default::default() };
                        let extras: Vec<Extra> = c
                            .extras
                            .iter()
                            .zip(xr)
                            .map(|(e, r)| match (e, r) {
                                (ExtraModel::Field { slot, interpolation, .. }, Some((xo, xd))) => {
                                    let xv = *xo + t * *xd;
                                    let value = if inside_box(xv, *slot) { sample(*slot, xv, *interpolation) } else { 0.0 };
                                    Extra::Field(Sample { value, pos, ..Default::default() })
                                }
                                (ExtraModel::Handle(fr), _) => Extra::Handle(*fr),
                                (ExtraModel::Plane { normal, point }, _) => Extra::Plane { normal: *normal, point: *point },
                                (ExtraModel::Point(p), _) => Extra::Point(*p),
                                _ => Extra::Point(Vec3::ZERO),
                            })
                            .collect();
                        let args = |n: &NodeModel| -> Vec<Extra> { n.extras.iter().map(|j| extras[*j]).collect() };
                        let mut keep = true;
                        let mut cut: Option<Vec3> = None;
                        for clip in &c.clips {
                            let k = clip_eval(&clip.kind, &clip.params, pos, &args(clip));
                            if !k.keep {
                                keep = false;
                            } else if k.dist < step {
                                cut = Some(k.normal);
                            }
                        }
                        if keep {
                            inside += 1;
                            let gradient = |s: &mut Sample| {
                                let gv = if c.precomputed { grad_at(c.slot, v) } else { grids[c.slot].gradient(v) };
                                let gw = Mat3::from_mat4(c.m).transpose() * gv;
                                let len = gw.length();
                                s.gradient = gw;
                                let (lo, hi) = frame.volumes[c.slot].range;
                                let floor = 1e-5 * lo.abs().max(hi.abs()).max(1e-12);
                                s.normal = if len > floor { -gw / len } else { Vec3::ZERO };
                                if let Some(n) = cut {
                                    s.normal = n;
                                }
                            };
                            if c.classify_gradient {
                                gradient(&mut s);
                            } else if let Some(n) = cut {
                                s.normal = n;
                            }
                            let cp = &c.classify.params;
                            let x = window01(s.value, f(cp, "window_center"), f(cp, "window_width"));
                            col = if let Some((table, base, light, smooth)) = &c.objects {
                                let handles: Vec<FieldRef> = args(&c.classify)
                                    .into_iter()
                                    .map(|x| if let Extra::Handle(fr) = x { fr } else { objects::field_none() })
                                    .collect();
                                let model = objects::Objects { table, atlas: &luts, base: *base, light: *light, smooth: *smooth };
                                let range = |k: usize| frame.volumes[k].range;
                                let env = objects::Env {
                                    vols: std::array::from_fn(|k| handles.get(k).copied().unwrap_or_else(objects::field_none)),
                                    labels: FieldRef { nearest: true, ..c.input_ref },
                                    sample: &sample_dyn,
                                    range: &range,
                                    ortho_forward: frame.orthographic.then_some(frame.forward),
                                    eye: frame.eye,
                                };
                                let (col, h) = model.classify(pos, &env);
                                if hit.id == 0 {
                                    hit = h;
                                }
                                col
                            } else if c.classify.kind == "classify.lut2d" {
                                let y = (s.gradient.length() / f(cp, "gradient_max")).clamp(0.0, 1.0);
                                let v = y * (encoding::LUT2D_ROWS - 1) as f32;
                                let r0 = (v.floor() as usize).min(encoding::LUT2D_ROWS - 1);
                                let r1 = (r0 + 1).min(encoding::LUT2D_ROWS - 1);
                                let base = c.classify.luts["lut"];
                                let lc = lut_lookup(&luts[base + r0], x).lerp(lut_lookup(&luts[base + r1], x), v - r0 as f32);
                                lc.truncate().extend(lc.w * f(cp, "opacity"))
                            } else if c.classify.kind == "classify.masked" {
                                let mask = extra_field(&args(&c.classify));
                                let (res, op) = if mask.value > f(cp, "threshold") {
                                    ("lut_inside", "opacity_inside")
                                } else {
                                    ("lut_outside", "opacity_outside")
                                };
                                let lc = lut_lookup(&luts[c.classify.luts[res]], x);
                                lc.truncate().extend(lc.w * f(cp, op))
                            } else {
                                let lc = lut_lookup(&luts[c.classify.luts["lut"]], x);
                                lc.truncate().extend(lc.w * f(cp, "opacity"))
                            };
                            if !c.ops.is_empty() && col.w > 0.0 {
                                if c.ops_gradient && !c.classify_gradient {
                                    gradient(&mut s);
                                }
                                for op in &c.ops {
                                    col = match op.kind.as_str() {
                                        "shade.phong" => phong(col, &s, -dir, &op.params, frame.light),
                                        "modulate.probe" => probe(col, &s, &op.params, &luts[op.luts["lut"]]),
                                        _ => focus(col, &s, &op.params, &args(op)),
                                    };
                                }
                            }
                        }
                    }
                    cols.push(col);
                }
                let c = combine(&combine_kind, &combine_p, &cols[..plan.combine_inputs]);
                let go = composite_step(&mut comp, c, &cols, inside, index, pos, hit);
                if inside > 0 {
                    record(&comp, pos, c);
                }
                if !go {
                    done = true;
                    break;
                }
                index += 1;
                k += 1;
                t = a + (k as f32 + 0.5) * step;
            }
        }
        // Sections behind every sample.
        for sec in sections.iter_mut() {
            if !sec.2 && !done {
                sec.2 = true;
                let at = ray.origin + sec.0 * ray.dir;
                done = !composite_step(&mut comp, sec.1, &[], 1, index, at, objects::Hit::default());
                record(&comp, at, sec.1);
            }
        }
        let result = match comp {
            Composite::FrontToBack { two, .. } => two.finish(),
            Composite::OpacityPeeling(op) => op.finish(),
            Composite::SkullPeeling(sp) => sp.finish(),
            Composite::ClippedSkullPeeling(cp) => cp.finish(),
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
            Composite::FirstHit { hit, .. } => hit,
        };
        out.push(result + (1.0 - result.w) * (bg.truncate() * bg.w).extend(bg.w));
    }
    Ok((out, trace))
}

/// A per-ray node's extra input, resolved.
enum PerRayArg {
    Field(FieldRef),
    Intervals(u32),
    /// A composite's rgba input: the colour of this chain at the sample.
    Chain(usize),
}

type PerRayModels = BTreeMap<u32, (String, Params, Vec<PerRayArg>)>;

/// Evaluates interval node `node` (its interval inputs first) on `ivs`.
/// What interval nodes read besides the ray: the frame, the volumes, and
/// the pixel with the pre-pass images.
struct PixelPasses<'a> {
    fr: &'a FrameCtx,
    sample: cutting::Sampler<'a>,
    pixel: (i32, i32),
    size: [u32; 2],
    passes: &'a BTreeMap<u32, Vec<Vec4>>,
}

fn eval_interval(node: u32, models: &PerRayModels, ray: &Ray, ivs: &Ivs, px: &PixelPasses, depth: usize) -> Result<Ivs, String> {
    let Some((kind, p, args)) = models.get(&node) else { return Err(format!("interval node {node} is not planned")) };
    if kind == "interval.idvr_frustum" {
        let pass = px.passes.get(&node).ok_or("the idvr pre-pass did not run")?;
        return Ok(cutting::idvr_frustum(p, ivs, px.pixel, pass, px.size));
    }
    if depth > 64 {
        return Err("interval nodes nest too deeply".into());
    }
    let mut resolved = Vec::new();
    for a in args {
        resolved.push(match a {
            PerRayArg::Field(f) => IntervalArg::Field(*f),
            PerRayArg::Intervals(dep) => IntervalArg::Intervals(eval_interval(*dep, models, ray, ivs, px, depth + 1)?),
            PerRayArg::Chain(_) => return Err(format!("interval node {node} cannot take a chain colour")),
        });
    }
    Ok(cutting::interval(kind, p, ray, ivs, &resolved, px.fr, px.sample))
}

/// `modulate.probe`: the focal table inside the sphere, the context colour outside.
fn probe(c: Vec4, s: &Sample, p: &Params, lut: &[[f32; 4]]) -> Vec4 {
    let d = s.pos.distance(v3(p, "center"));
    let (radius, edge) = (f(p, "radius"), f(p, "edge"));
    let context = c.truncate().extend(c.w * f(p, "context_opacity"));
    let mut w = if d <= radius { 1.0 } else { 0.0 };
    if edge > 0.0 {
        w = 1.0 - smoothstep(radius - 0.5 * edge, radius + 0.5 * edge, d);
    }
    if w <= 0.0 {
        return context;
    }
    let fc = lut_lookup(lut, window01(s.value, f(p, "window_center"), f(p, "window_width")));
    context.lerp(fc.truncate().extend(fc.w * f(p, "opacity")), w)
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
