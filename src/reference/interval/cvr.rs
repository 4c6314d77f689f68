//! `interval.cvr` (nodes/interval/cvr.wgsl): confocal volume rendering —
//! where the ray first reaches `value` in the `band` volume (linearly
//! interpolated between samples), keep [hit + d₁, hit + d₁ + d₂].

use super::field_arg;
use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Ivs, Ray, field_value};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};

struct Cvr {
    node: u32,
    value: f32,
    d1: f32,
    d2: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    let p = &n.params;
    Ok(Box::new(Cvr { node: n.node(), value: p.f32("value")?, d1: p.f32("d1")?, d2: p.f32("d2")? }))
}

impl Interval for Cvr {
    fn interval(&self, ray: &Ray, ivs: &Ivs, args: &[IntervalArg], ctx: &IntervalCtx) -> Result<Ivs> {
        let band = field_arg(args, self.node, "interval.cvr", "band")?;
        let (value, d1, d2) = (self.value, self.d1, self.d2);
        let fr = ctx.frame;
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
                let fv = field_value(band, ray.origin + t * ray.dir, ctx.sample);
                if fv >= value {
                    let mut hit = t;
                    if k > 0 && fv > prev {
                        hit = t - fr.step + (value - prev) / (fv - prev) * fr.step;
                    }
                    let s = hit + d1;
                    return Ok(ivs.intersect(&Ivs::one(s, s + d2)));
                }
                prev = fv;
                k += 1;
            }
        }
        Ok(Ivs::default())
    }
}
