//! `clip.mask` (nodes/clip/mask.wgsl): keeps where a mask volume is below
//! or above a threshold.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Clip, ClipResult, Extra, Result, extra_field};
use glam::Vec3;

struct ClipMask {
    threshold: f32,
    keep_above: bool,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Clip>> {
    Ok(Box::new(ClipMask { threshold: n.params.f32("threshold")?, keep_above: n.params.u32("keep")? == 1 }))
}

impl Clip for ClipMask {
    fn clip(&self, _: Vec3, x: &[Extra]) -> ClipResult {
        let inside = extra_field(x).value > self.threshold;
        ClipResult { keep: if self.keep_above { inside } else { !inside }, dist: 3.4e38, normal: Vec3::ZERO }
    }
}
