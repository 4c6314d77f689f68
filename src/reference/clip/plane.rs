//! `clip.plane` (nodes/clip/plane.wgsl): keeps the side of the master
//! plane (moved by its own offset, flipped on request) the normal points
//! away from; the cut face is lit with the plane normal.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Clip, ClipResult, Extra, Result};
use glam::Vec3;

struct ClipPlane {
    flip: bool,
    offset: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Clip>> {
    Ok(Box::new(ClipPlane { flip: n.params.bool("flip")?, offset: n.params.f32("offset")? }))
}

impl Clip for ClipPlane {
    fn clip(&self, pos: Vec3, x: &[Extra]) -> ClipResult {
        let Some(Extra::Plane { normal, point }) = x.first().copied() else {
            return ClipResult { keep: true, dist: f32::MAX, normal: Vec3::ZERO };
        };
        let len = normal.length();
        if len < 1e-9 {
            return ClipResult { keep: true, dist: 3.4e38, normal: Vec3::ZERO };
        }
        let n = if self.flip { -normal / len } else { normal / len };
        let off = if self.flip { -self.offset } else { self.offset };
        let d = (pos - point).dot(n) - off;
        ClipResult { keep: d <= 0.0, dist: -d, normal: n }
    }
}
