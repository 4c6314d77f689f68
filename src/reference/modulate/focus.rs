//! `modulate.focus` (nodes/modulate/focus.wgsl): focus of attention —
//! outside a sphere about the focus point, opacity and saturation fall off
//! (linear, smoothstep or gaussian) towards their minimums.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Sample, luminance, smoothstep};
use crate::reference::stages::{ColourOp, Extra, OpCtx, Result};
use glam::{Vec3, Vec4};

struct Focus {
    radius: f32,
    width: f32,
    falloff: u32,
    min_saturation: f32,
    min_opacity: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn ColourOp>> {
    let p = &n.params;
    Ok(Box::new(Focus {
        radius: p.f32("radius")?,
        width: p.f32("width")?,
        falloff: p.u32("falloff")?,
        min_saturation: p.f32("min_saturation")?,
        min_opacity: p.f32("min_opacity")?,
    }))
}

impl ColourOp for Focus {
    fn apply(&self, c: Vec4, s: &Sample, ctx: &OpCtx) -> Vec4 {
        let Some(Extra::Point(point)) = ctx.extras.first().copied() else { return c };
        let d = ((s.pos - point).length() - self.radius).max(0.0) / self.width;
        let fo = match self.falloff {
            0 => (1.0 - d).clamp(0.0, 1.0),
            1 => 1.0 - smoothstep(0.0, 1.0, d),
            _ => (-0.5 * d * d).exp(),
        };
        let mix = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let grey = Vec3::splat(luminance(c.truncate()));
        let rgb = grey.lerp(c.truncate(), mix(self.min_saturation, 1.0, fo));
        rgb.extend(c.w * mix(self.min_opacity, 1.0, fo))
    }
}
