//! `interval.curvilinear_crop` (nodes/interval/curvilinear_crop.wgsl):
//! peels the anatomy parallel to its surface — marches the derived
//! depth-from-surface volume (`crate::crop`, the same one the renderer
//! uploads) and keeps the pieces deeper than `crop_depth`.

use super::field_arg;
use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Ivs, Ray, field_value};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};

struct CurvilinearCrop {
    node: u32,
    crop_depth: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    Ok(Box::new(CurvilinearCrop { node: n.node(), crop_depth: n.params.f32("crop_depth")? }))
}

impl Interval for CurvilinearCrop {
    fn interval(&self, ray: &Ray, ivs: &Ivs, args: &[IntervalArg], ctx: &IntervalCtx) -> Result<Ivs> {
        let depth = field_arg(args, self.node, "interval.curvilinear_crop", "volume")?;
        let crop = self.crop_depth;
        if crop <= 0.0 {
            return Ok(ivs.clone());
        }
        let fr = ctx.frame;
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
                let keep = field_value(depth, ray.origin + t * ray.dir, ctx.sample) > crop;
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
        Ok(out)
    }
}
