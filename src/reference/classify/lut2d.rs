//! `classify.lut2d` (nodes/classify/lut2d.wgsl): a 2D table over (windowed
//! value, gradient magnitude / gradient_max), bilinear between its
//! [`LUT2D_ROWS`] rows.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Sample, lut_lookup, window01};
use crate::reference::stages::{Classify, ClassifyCtx, Hit, Result};
use crate::value::tf::LUT2D_ROWS;
use glam::Vec4;

struct Lut2d {
    row: usize,
    window: (f32, f32),
    gradient_max: f32,
    opacity: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Classify>> {
    let p = &n.params;
    Ok(Box::new(Lut2d {
        row: n.lut("lut")?,
        window: (p.f32("window_center")?, p.f32("window_width")?),
        gradient_max: p.f32("gradient_max")?,
        opacity: p.f32("opacity")?,
    }))
}

impl Classify for Lut2d {
    fn classify(&self, s: &Sample, ctx: &ClassifyCtx) -> (Vec4, Hit) {
        let x = window01(s.value, self.window.0, self.window.1);
        let y = (s.gradient.length() / self.gradient_max).clamp(0.0, 1.0);
        let v = y * (LUT2D_ROWS - 1) as f32;
        let r0 = (v.floor() as usize).min(LUT2D_ROWS - 1);
        let r1 = (r0 + 1).min(LUT2D_ROWS - 1);
        let lc = lut_lookup(&ctx.atlas[self.row + r0], x).lerp(lut_lookup(&ctx.atlas[self.row + r1], x), v - r0 as f32);
        (lc.truncate().extend(lc.w * self.opacity), Hit::default())
    }
}
