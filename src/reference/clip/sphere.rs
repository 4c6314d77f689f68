//! `clip.sphere` (nodes/clip/sphere.wgsl): keeps the inside or the outside
//! of a sphere; the cut face is lit with the sphere's normal (inward for a
//! cut-out).

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Clip, ClipResult, Extra, Result};
use glam::Vec3;

struct ClipSphere {
    center: Vec3,
    radius: f32,
    keep_outside: bool,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Clip>> {
    let p = &n.params;
    Ok(Box::new(ClipSphere { center: p.vec3("center")?, radius: p.f32("radius")?, keep_outside: p.u32("keep")? == 1 }))
}

impl Clip for ClipSphere {
    fn clip(&self, pos: Vec3, _: &[Extra]) -> ClipResult {
        let off = pos - self.center;
        let dist = off.length();
        let outward = if dist > 1e-9 { off / dist } else { Vec3::Z };
        let depth = self.radius - dist;
        if self.keep_outside {
            ClipResult { keep: depth <= 0.0, dist: -depth, normal: -outward }
        } else {
            ClipResult { keep: depth >= 0.0, dist: depth, normal: outward }
        }
    }
}
