//! `interval.convex` (nodes/interval/convex.wgsl): the intersection of up
//! to eight half-spaces n·x ≤ d (a plane [n, d] with n = 0 is unused), by
//! inclusion or exclusion.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Ivs, Ray, T_FAR, cut_object, ray_halfspace};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};
use glam::Vec4;

struct Convex {
    planes: [Vec4; 8],
    mode: u32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    let mut planes = [Vec4::ZERO; 8];
    for (i, pl) in planes.iter_mut().enumerate() {
        *pl = n.params.vec4(&format!("plane{i}"))?;
    }
    Ok(Box::new(Convex { planes, mode: n.params.u32("mode")? }))
}

impl Interval for Convex {
    fn interval(&self, ray: &Ray, ivs: &Ivs, _: &[IntervalArg], _: &IntervalCtx) -> Result<Ivs> {
        let mut c = (-T_FAR, T_FAR);
        let mut any = false;
        for pl in &self.planes {
            if pl.truncate().dot(pl.truncate()) > 0.0 {
                let h = ray_halfspace(ray.origin, ray.dir, pl.truncate(), pl.w);
                c = (c.0.max(h.0), c.1.min(h.1));
                any = true;
            }
        }
        if !any {
            c = (1.0, -1.0);
        }
        Ok(cut_object(ivs, c, self.mode))
    }
}
