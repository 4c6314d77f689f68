//! `classify.lut1d` (nodes/classify/lut1d.wgsl): a 1D table over a window,
//! its opacity scaled.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Sample, lut_lookup, window01};
use crate::reference::stages::{Classify, ClassifyCtx, Hit, Result};
use glam::Vec4;

struct Lut1d {
    row: usize,
    window: (f32, f32),
    opacity: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Classify>> {
    let p = &n.params;
    Ok(Box::new(Lut1d { row: n.lut("lut")?, window: (p.f32("window_center")?, p.f32("window_width")?), opacity: p.f32("opacity")? }))
}

impl Classify for Lut1d {
    fn classify(&self, s: &Sample, ctx: &ClassifyCtx) -> (Vec4, Hit) {
        let lc = lut_lookup(&ctx.atlas[self.row], window01(s.value, self.window.0, self.window.1));
        (lc.truncate().extend(lc.w * self.opacity), Hit::default())
    }
}
