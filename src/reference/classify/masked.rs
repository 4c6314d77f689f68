//! `classify.masked` (nodes/classify/masked.wgsl): a mask volume above its
//! threshold picks the inside table and opacity, else the outside one.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Sample, lut_lookup, window01};
use crate::reference::stages::{Classify, ClassifyCtx, Hit, Result, extra_field};
use glam::Vec4;

struct Masked {
    inside: (usize, f32),
    outside: (usize, f32),
    window: (f32, f32),
    threshold: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Classify>> {
    let p = &n.params;
    Ok(Box::new(Masked {
        inside: (n.lut("lut_inside")?, p.f32("opacity_inside")?),
        outside: (n.lut("lut_outside")?, p.f32("opacity_outside")?),
        window: (p.f32("window_center")?, p.f32("window_width")?),
        threshold: p.f32("threshold")?,
    }))
}

impl Classify for Masked {
    fn classify(&self, s: &Sample, ctx: &ClassifyCtx) -> (Vec4, Hit) {
        let x = window01(s.value, self.window.0, self.window.1);
        let (row, opacity) = if extra_field(ctx.extras).value > self.threshold { self.inside } else { self.outside };
        let lc = lut_lookup(&ctx.atlas[row], x);
        (lc.truncate().extend(lc.w * opacity), Hit::default())
    }
}
