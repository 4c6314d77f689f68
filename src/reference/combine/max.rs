//! `combine.max` (nodes/combine/max.wgsl): per channel the largest
//! premultiplied colour and the largest opacity.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Combine, Result};
use glam::{Vec3, Vec4};

struct Max;

pub fn build(_: &NodeCtx) -> Result<Box<dyn Combine>> {
    Ok(Box::new(Max))
}

impl Combine for Max {
    fn combine(&self, cs: &[Vec4]) -> Vec4 {
        let (rgb, alpha) = cs.iter().fold((Vec3::ZERO, 0.0f32), |(rgb, a), c| (rgb.max(c.truncate() * c.w), a.max(c.w)));
        if alpha <= 0.0 { Vec4::ZERO } else { (rgb / alpha).min(Vec3::ONE).extend(alpha) }
    }
}
