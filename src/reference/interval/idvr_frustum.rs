//! `interval.idvr_frustum` (nodes/interval/idvr_frustum.wgsl): the CBS
//! IDVR cutout. Pass 1 (`pre_pass`) records per pixel where the ray meets
//! the volume of interest; pass 2 cuts a frustum in front of it, from the
//! longest VOI run within `d` pixels (sampled every `stride` pixels),
//! narrowing between radii r₂ and r₁.

use super::field_arg;
use crate::reference::params::NodeCtx;
use crate::reference::prelude::{FrameCtx, Ivs, Ray, Sampler, T_FAR, field_value, ray_box};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};
use glam::{Vec3, Vec4};

struct IdvrFrustum {
    node: u32,
    voi_threshold: f32,
    d: u32,
    stride: u32,
    r1: f32,
    r2: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    let p = &n.params;
    Ok(Box::new(IdvrFrustum {
        node: n.node(),
        voi_threshold: p.f32("voi_threshold")?,
        d: p.u32("d")?,
        stride: p.u32("stride")?,
        r1: p.f32("r1")?,
        r2: p.f32("r2")?,
    }))
}

const KIND: &str = "interval.idvr_frustum";

impl Interval for IdvrFrustum {
    /// Pass 2 at the pixel, from the pass-1 image.
    fn interval(&self, _: &Ray, ivs: &Ivs, _: &[IntervalArg], ctx: &IntervalCtx) -> Result<Ivs> {
        let pass = ctx.pass.ok_or_else(|| crate::reference::ReferenceError::Inputs {
            node: self.node,
            kind: KIND.into(),
            message: "its pre-pass did not run".into(),
        })?;
        let (px, size) = (ctx.pixel, ctx.size);
        let Some(&(entry, _)) = ivs.0.first() else { return Ok(ivs.clone()) };
        let d = self.d as i32;
        let s = (self.stride as i32).max(1);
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
            return Ok(ivs.clone());
        }
        let r1_max = 2.0f32.sqrt() * d as f32;
        let r1 = if self.r1 > 0.0 { self.r1.min(r1_max) } else { r1_max };
        let r2 = self.r2.min(r1);
        let rv = (depth_d - entry).max(0.0);
        let mut c = rv;
        if nearest > r2 {
            c = rv - rv * (nearest - r2) / (r1 - r2).max(1e-6);
        }
        if c <= 0.0 {
            return Ok(ivs.clone());
        }
        Ok(ivs.intersect(&Ivs::one(entry + c, T_FAR)))
    }

    /// Pass 1: (deepest VOI t, VOI length, first VOI t, hit) along the camera
    /// ray through the VOI's box.
    fn pre_pass(&self, ray: &Ray, args: &[IntervalArg], fr: &FrameCtx, sample: Sampler) -> Option<Vec4> {
        let voi = field_arg(args, self.node, KIND, "voi").ok()?;
        let o = (voi.m * ray.origin.extend(1.0)).truncate();
        let d = (voi.m * ray.dir.extend(0.0)).truncate();
        let (t0, t1) = ray_box(o, d, Vec3::splat(-0.5), voi.dims - Vec3::splat(0.5));
        let ivs = Ivs::one(t0.max(0.0), t1);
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
                if field_value(voi, ray.origin + t * ray.dir, sample) >= self.voi_threshold {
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
        Some(Vec4::new(last, len, first, hit))
    }

    fn pre_pass_reach(&self) -> i64 {
        self.d as i64
    }
}
