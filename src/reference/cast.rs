//! The ray march: for every pixel (or one, traced for picking) the camera
//! ray — through the ray node if there is one —, each chain's intervals
//! (its box in front of the eye, cut by the interval nodes that apply to
//! it), then samples at a + (k + ½)·step along the union of those
//! intervals, each chain run stage by stage (clips → classify → shade /
//! modulate), combined and composited, sections composited at their depth.
//! The same order of operations as the emitted `fs_main`.

use super::error::{ReferenceError, Result};
use super::prelude::{Ivs, Ray, Sample, Sampler, ray_box};
use super::scene::{ChainModel, ExtraModel, PerRayArg, Scene};
use super::stages::{ClassifyCtx, CompositeRay, Extra, Hit, IntervalArg, IntervalCtx, OpCtx, Step};
use super::trace::Trace;
use glam::{Mat3, Vec2, Vec3, Vec4};
use std::collections::BTreeMap;

/// Casts every pixel (`only` none) or one pixel, whose samples it then also traces.
pub fn cast(scene: &Scene, size: [u32; 2], only: Option<[u32; 2]>) -> Result<(Vec<Vec4>, Trace)> {
    let sampler = |slot: usize, v: Vec3, nearest: bool| scene.sample(slot, v, nearest);
    let sample: Sampler = &sampler;
    let (w, h) = (size[0] as usize, size[1] as usize);
    let passes = pre_passes(scene, size, only, sample)?;
    let bg = Vec4::from(scene.frame.background);
    let over_background = |c: Vec4| c + (1.0 - c.w) * (bg.truncate() * bg.w).extend(bg.w);
    let pixels: Vec<(usize, usize)> = match only {
        Some([x, y]) => vec![(x as usize, y as usize)],
        None => (0..h).flat_map(|py| (0..w).map(move |px| (px, py))).collect(),
    };
    let mut trace = only.map(|_| Trace::default());
    let mut out = Vec::with_capacity(pixels.len());
    for (px, py) in pixels {
        let camera = camera_ray(scene, px, py);
        let ray = scene.ray.as_ref().map_or(camera, |r| r.model.ray(camera, &scene.fctx));
        let (ivs, cut) = chain_intervals(scene, &ray, (px as i32, py as i32), size, &passes, sample)?;
        let union = ivs.iter().skip(1).fold(ivs[0].clone(), |acc, x| acc.union(x));
        if ray.focal
            && let Some(r) = &scene.ray
        {
            let volume = r.volume.ok_or_else(|| ReferenceError::Inputs {
                node: scene.plan.ray.unwrap_or_default(),
                kind: "ray".into(),
                message: "a focal ray needs its volume".into(),
            })?;
            let (c, at) = r.model.focal(&ray, &union, &volume, &scene.atlas, &scene.fctx, sample);
            if let Some(t) = trace.as_mut() {
                t.lens_hit = at;
            }
            out.push(over_background(c));
            continue;
        }
        let pixel = Vec2::new(px as f32 + 0.5, py as f32 + 0.5);
        let mut comp = scene.composite.begin(pixel, Vec2::new(w as f32, h as f32));
        let jit = crate::encoding::sample_offset(&scene.frame, px as u32, py as u32);
        let mut march = March { scene, ray, sample, comp: comp.as_mut(), trace: trace.as_mut(), index: 0, done: false, jit };
        march.run(&ivs, &cut, &union);
        out.push(over_background(comp.finish()));
    }
    Ok((out, trace.unwrap_or_default()))
}

fn camera_ray(scene: &Scene, px: usize, py: usize) -> Ray {
    let (origin, dir) = crate::encoding::camera_ray(&scene.frame, Vec2::new(px as f32 + 0.5, py as f32 + 0.5));
    Ray { origin, dir, focal: false }
}

/// Pre-passes first, as on the GPU: one texel per pixel (for one traced
/// pixel, only the texels the main pass reads around it).
fn pre_passes(scene: &Scene, size: [u32; 2], only: Option<[u32; 2]>, sample: Sampler) -> Result<BTreeMap<u32, Vec<Vec4>>> {
    let mut images = BTreeMap::new();
    for node in &scene.pre_passes {
        let iv = &scene.intervals[node];
        let args = resolve_fields(&iv.args);
        let reach = iv.model.pre_pass_reach();
        let needed =
            |px: usize, py: usize| only.is_none_or(|[x, y]| (px as i64 - x as i64).abs() <= reach && (py as i64 - y as i64).abs() <= reach);
        let mut img = Vec::with_capacity(size[0] as usize * size[1] as usize);
        for py in 0..size[1] as usize {
            for px in 0..size[0] as usize {
                let texel = if needed(px, py) {
                    iv.model.pre_pass(&camera_ray(scene, px, py), &args, &scene.fctx, sample)
                } else {
                    Some(Vec4::ZERO)
                };
                img.push(texel.ok_or_else(|| ReferenceError::Inputs {
                    node: *node,
                    kind: "interval".into(),
                    message: "its model has no pre-pass".into(),
                })?);
            }
        }
        images.insert(*node, img);
    }
    Ok(images)
}

fn resolve_fields(args: &[PerRayArg]) -> Vec<IntervalArg> {
    args.iter().filter_map(|a| if let PerRayArg::Field(f) = a { Some(IntervalArg::Field(*f)) } else { None }).collect()
}

/// Each chain's intervals along `ray` and whether an interval node cuts it.
fn chain_intervals(
    scene: &Scene,
    ray: &Ray,
    pixel: (i32, i32),
    size: [u32; 2],
    passes: &BTreeMap<u32, Vec<Vec4>>,
    sample: Sampler,
) -> Result<(Vec<Ivs>, Vec<bool>)> {
    let mut ivs: Vec<Ivs> = scene
        .chains
        .iter()
        .map(|c| {
            let (o, d) = in_volume(&c.m, ray);
            let (t0, t1) = ray_box(o, d, Vec3::splat(-0.5), scene.grids[c.slot].dims_f32() - Vec3::splat(0.5));
            Ivs::one(t0.max(0.0), t1)
        })
        .collect();
    let mut cut = vec![false; ivs.len()];
    for use_ in &scene.plan.intervals {
        for &c in &use_.chains {
            cut[c] = true;
            let ctx = IntervalCtx { frame: &scene.fctx, sample, pixel, size, pass: None };
            ivs[c] = eval_interval(scene, use_.node, ray, &ivs[c], &ctx, passes, 0)?;
        }
    }
    Ok((ivs, cut))
}

/// Interval node `node` on `ivs`, after the interval nodes it reads.
fn eval_interval(
    scene: &Scene,
    node: u32,
    ray: &Ray,
    ivs: &Ivs,
    ctx: &IntervalCtx,
    passes: &BTreeMap<u32, Vec<Vec4>>,
    depth: usize,
) -> Result<Ivs> {
    let iv = scene.intervals.get(&node).ok_or_else(|| ReferenceError::Inputs {
        node,
        kind: "interval".into(),
        message: "not planned".into(),
    })?;
    if depth > 64 {
        return Err(ReferenceError::Inputs { node, kind: "interval".into(), message: "interval nodes nest too deeply".into() });
    }
    let mut args = Vec::new();
    for a in &iv.args {
        args.push(match a {
            PerRayArg::Field(f) => IntervalArg::Field(*f),
            PerRayArg::Intervals(dep) => IntervalArg::Intervals(eval_interval(scene, *dep, ray, ivs, ctx, passes, depth + 1)?),
            PerRayArg::Chain(_) => {
                return Err(ReferenceError::Inputs {
                    node,
                    kind: "interval".into(),
                    message: "an interval node cannot take a chain colour".into(),
                });
            }
        });
    }
    let ctx = IntervalCtx { pass: passes.get(&node).map(|v| v.as_slice()), ..*ctx };
    iv.model.interval(ray, ivs, &args, &ctx)
}

/// A ray in a volume's voxel space.
fn in_volume(m: &glam::Mat4, ray: &Ray) -> (Vec3, Vec3) {
    ((*m * ray.origin.extend(1.0)).truncate(), (*m * ray.dir.extend(0.0)).truncate())
}

/// A section's depth and colour along one ray, and whether it is composited yet.
struct SectionHit {
    t: f32,
    colour: Vec4,
    done: bool,
}

/// One pixel's march through its samples.
struct March<'a, 'c> {
    scene: &'a Scene<'a>,
    ray: Ray,
    sample: Sampler<'a>,
    comp: &'c mut dyn CompositeRay,
    trace: Option<&'c mut Trace>,
    index: u32,
    done: bool,
    /// The pixel's sample offset: samples at a + (k + jit)·step.
    jit: f32,
}

impl March<'_, '_> {
    fn composite(&mut self, colour: Vec4, chains: &[Vec4], inside: u32, pos: Vec3, hit: Hit) {
        let s = Step {
            colour,
            chains,
            inside,
            index: self.index,
            pos,
            hit,
            step: self.scene.frame.step_mm,
            opacity_unit: self.scene.frame.opacity_unit,
            sample: self.sample,
        };
        self.done = !self.comp.step(&s);
        if inside > 0
            && let Some(t) = self.trace.as_mut()
        {
            t.record(&*self.comp, self.scene.composite.pick_rule(), pos, colour);
        }
    }

    /// Composites the sections in front of `t` (all of them: `t` = ∞).
    fn sections(&mut self, sections: &mut [SectionHit], t: f32) {
        for sec in sections.iter_mut() {
            if !sec.done && !self.done && t >= sec.t {
                sec.done = true;
                let at = self.ray.origin + sec.t * self.ray.dir;
                self.composite(sec.colour, &[], 1, at, Hit::default());
            }
        }
    }

    fn run(&mut self, ivs: &[Ivs], cut: &[bool], union: &Ivs) {
        let scene = self.scene;
        let mut sections: Vec<SectionHit> = scene
            .sections
            .iter()
            .map(|s| {
                let t = s.model.t(&self.ray);
                let colour = if t >= 0.0 { s.model.colour(&self.ray, t, &s.volume, &scene.atlas, self.sample) } else { Vec4::ZERO };
                SectionHit { t, colour, done: t < 0.0 || colour.w <= 0.0 }
            })
            .collect();
        let rays: Vec<(Vec3, Vec3)> = scene.chains.iter().map(|c| in_volume(&c.m, &self.ray)).collect();
        let step = scene.frame.step_mm;
        for &(a, b) in &union.0 {
            if self.done {
                break;
            }
            let mut k = 0u32;
            let mut t = a + (k as f32 + self.jit) * step;
            while t <= b && self.index < scene.frame.max_samples {
                self.sections(&mut sections, t);
                if self.done {
                    break;
                }
                let pos = self.ray.origin + t * self.ray.dir;
                let (mut inside, mut hit) = (0u32, Hit::default());
                let mut cols = Vec::with_capacity(scene.chains.len());
                for (ci, c) in scene.chains.iter().enumerate() {
                    let v = rays[ci].0 + t * rays[ci].1;
                    let active = scene.grids[c.slot].contains(v) && (!cut[ci] || ivs[ci].contains(t));
                    let col = if active { self.chain_sample(c, v, t, pos, &mut inside, &mut hit) } else { Vec4::ZERO };
                    cols.push(col);
                }
                let c = scene.combine.combine(&cols[..scene.plan.combine_inputs]);
                self.composite(c, &cols, inside, pos, hit);
                if self.done {
                    break;
                }
                self.index += 1;
                k += 1;
                t = a + (k as f32 + self.jit) * step;
            }
        }
        // Sections behind every sample.
        self.sections(&mut sections, f32::INFINITY);
    }

    /// Chain `c`'s colour at voxel position `v` (ray parameter `t`, world `pos`):
    /// clips, classify, then the colour operations on a visible sample.
    fn chain_sample(&self, c: &ChainModel, v: Vec3, t: f32, pos: Vec3, inside: &mut u32, hit: &mut Hit) -> Vec4 {
        let scene = self.scene;
        let mut s = Sample { value: scene.sample(c.slot, v, c.nearest), pos, ..Default::default() };
        let extras: Vec<Extra> = c
            .extras
            .iter()
            .map(|e| match e {
                ExtraModel::Field { slot, m, nearest } => {
                    let (xo, xd) = in_volume(m, &self.ray);
                    let xv = xo + t * xd;
                    let value = if scene.grids[*slot].contains(xv) { scene.sample(*slot, xv, *nearest) } else { 0.0 };
                    Extra::Field(Sample { value, pos, ..Default::default() })
                }
                ExtraModel::Fixed(x) => *x,
            })
            .collect();
        let args = |idx: &[usize]| -> Vec<Extra> { idx.iter().map(|j| extras[*j]).collect() };
        let (mut keep, mut cut) = (true, None);
        for clip in &c.clips {
            let k = clip.model.clip(pos, &args(&clip.extras));
            if !k.keep {
                keep = false;
            } else if k.dist < scene.frame.step_mm {
                cut = Some(k.normal);
            }
        }
        if !keep {
            return Vec4::ZERO;
        }
        *inside += 1;
        let gradient = |s: &mut Sample| {
            let gv = if c.precomputed {
                scene.gradients[c.slot].as_ref().map_or(Vec3::ZERO, |g| g.at(v))
            } else {
                scene.grids[c.slot].gradient(v)
            };
            let gw = Mat3::from_mat4(c.m).transpose() * gv;
            let len = gw.length();
            s.gradient = gw;
            let floor = super::prelude::normal_floor(scene.frame.volumes[c.slot].range);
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
        let ctx = ClassifyCtx {
            extras: &args(&c.classify.extras),
            atlas: &scene.atlas,
            input: c.input,
            sample: self.sample,
            frame: &scene.frame,
        };
        let (mut col, h) = c.classify.model.classify(&s, &ctx);
        if hit.id == 0 {
            *hit = h;
        }
        if !c.ops.is_empty() && col.w > 0.0 {
            if c.ops_gradient && !c.classify_gradient {
                gradient(&mut s);
            }
            for op in &c.ops {
                let ctx = OpCtx { extras: &args(&op.extras), atlas: &scene.atlas, view: -self.ray.dir, light: scene.frame.light };
                col = op.model.apply(col, &s, &ctx);
            }
        }
        col
    }
}
