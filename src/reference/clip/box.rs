//! `clip.box` (nodes/clip/box.wgsl): an oriented box keeping its inside or
//! its outside; the cut face is lit with the nearest face's normal.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::rotation3;
use crate::reference::stages::{Clip, ClipResult, Extra, Result};
use glam::{Mat3, Vec3};

struct ClipBox {
    rotation: Mat3,
    center: Vec3,
    size: Vec3,
    /// 0: keep the inside, 1: keep the outside.
    keep: u32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Clip>> {
    let p = &n.params;
    Ok(Box::new(ClipBox { rotation: rotation3(p.vec3("rotate")?), center: p.vec3("center")?, size: p.vec3("size")?, keep: p.u32("keep")? }))
}

impl Clip for ClipBox {
    fn clip(&self, pos: Vec3, _: &[Extra]) -> ClipResult {
        let r = self.rotation;
        let local = r.transpose() * (pos - self.center);
        let q = local.abs() - 0.5 * self.size;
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
        if self.keep == 0 {
            ClipResult { keep: inside >= 0.0, dist: inside, normal: face }
        } else {
            ClipResult { keep: inside <= 0.0, dist: q.max(Vec3::ZERO).length(), normal: -face }
        }
    }
}
