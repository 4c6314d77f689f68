//! `interval.sphere` (nodes/interval/sphere.wgsl): a sphere, by inclusion
//! or exclusion.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Ivs, Ray, cut_object, ray_sphere};
use crate::reference::stages::{Interval, IntervalArg, IntervalCtx, Result};
use glam::Vec3;

struct Sphere {
    center: Vec3,
    radius: f32,
    mode: u32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Interval>> {
    let p = &n.params;
    Ok(Box::new(Sphere { center: p.vec3("center")?, radius: p.f32("radius")?, mode: p.u32("mode")? }))
}

impl Interval for Sphere {
    fn interval(&self, ray: &Ray, ivs: &Ivs, _: &[IntervalArg], _: &IntervalCtx) -> Result<Ivs> {
        Ok(cut_object(ivs, ray_sphere(ray.origin, ray.dir, self.center, self.radius), self.mode))
    }
}
