//! `interval.box` (nodes/interval/box.wgsl): an oriented box, by inclusion
//! (keep what lies inside) or exclusion (cut it away).

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Ivs, Ray, cut_object, ray_box, rotation3};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};
use glam::{Mat3, Vec3};

struct BoxCut {
    rotation: Mat3,
    center: Vec3,
    size: Vec3,
    mode: u32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    let p = &n.params;
    Ok(Box::new(BoxCut { rotation: rotation3(p.vec3("rotate")?), center: p.vec3("center")?, size: p.vec3("size")?, mode: p.u32("mode")? }))
}

impl Interval for BoxCut {
    fn interval(&self, ray: &Ray, ivs: &Ivs, _: &[IntervalArg], _: &IntervalCtx) -> Result<Ivs> {
        let r = self.rotation;
        let o = r.transpose() * (ray.origin - self.center);
        let d = r.transpose() * ray.dir;
        let h = 0.5 * self.size;
        Ok(cut_object(ivs, ray_box(o, d, -h, h), self.mode))
    }
}
