//! `combine.opacity_color` (nodes/combine/opacity_color.wgsl): opacity from
//! the first input, colour from the last mixed in by `color_weight`
//! (optionally scaled by that input's own opacity).

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Combine, Result};
use glam::Vec4;

struct OpacityColor {
    color_weight: f32,
    follow_color_opacity: bool,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Combine>> {
    Ok(Box::new(OpacityColor { color_weight: n.params.f32("color_weight")?, follow_color_opacity: n.params.bool("follow_color_opacity")? }))
}

impl Combine for OpacityColor {
    fn combine(&self, cs: &[Vec4]) -> Vec4 {
        let (a, b) = (cs[0], cs[cs.len() - 1]);
        let mut w = self.color_weight;
        if self.follow_color_opacity {
            w *= b.w;
        }
        a.truncate().lerp(b.truncate(), w).extend(a.w)
    }
}
