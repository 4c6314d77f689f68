//! `interval.plane` (nodes/interval/plane.wgsl): cuts the ray at a plane —
//! keeps the part in front of it (seen from the eye's side), behind it, or a
//! slab of `thickness` behind it.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Ivs, Ray, ray_halfspace};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};
use glam::Vec3;

struct Plane {
    normal: Vec3,
    point: Vec3,
    mode: u32,
    thickness: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    let p = &n.params;
    Ok(Box::new(Plane { normal: p.vec3("normal")?, point: p.vec3("point")?, mode: p.u32("mode")?, thickness: p.f32("thickness")? }))
}

impl Interval for Plane {
    fn interval(&self, ray: &Ray, ivs: &Ivs, _: &[IntervalArg], _: &IntervalCtx) -> Result<Ivs> {
        let n = self.normal.normalize();
        let point = self.point;
        let sigma = if (ray.origin - point).dot(n) >= 0.0 { 1.0 } else { -1.0 };
        let m = sigma * n;
        let d = m.dot(point);
        let keep = match self.mode {
            0 => ray_halfspace(ray.origin, ray.dir, m, d),
            1 => ray_halfspace(ray.origin, ray.dir, -m, -d),
            _ => {
                let front = ray_halfspace(ray.origin, ray.dir, m, d);
                let back = ray_halfspace(ray.origin, ray.dir, -m, self.thickness - d);
                (front.0.max(back.0), front.1.min(back.1))
            }
        };
        Ok(ivs.intersect(&Ivs::one(keep.0, keep.1)))
    }
}
