//! `modulate.probe` (nodes/modulate/probe.wgsl): a volumetric probe — the
//! focal table inside a sphere (soft-edged), the context colour at reduced
//! opacity outside.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{Sample, lut_lookup, smoothstep, window01};
use crate::reference::stages::{ColourOp, OpCtx, Result};
use glam::{Vec3, Vec4};

struct Probe {
    row: usize,
    center: Vec3,
    radius: f32,
    edge: f32,
    context_opacity: f32,
    window: (f32, f32),
    opacity: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn ColourOp>> {
    let p = &n.params;
    Ok(Box::new(Probe {
        row: n.lut("lut")?,
        center: p.vec3("center")?,
        radius: p.f32("radius")?,
        edge: p.f32("edge")?,
        context_opacity: p.f32("context_opacity")?,
        window: (p.f32("window_center")?, p.f32("window_width")?),
        opacity: p.f32("opacity")?,
    }))
}

impl ColourOp for Probe {
    fn apply(&self, c: Vec4, s: &Sample, ctx: &OpCtx) -> Vec4 {
        let d = s.pos.distance(self.center);
        let (radius, edge) = (self.radius, self.edge);
        let context = c.truncate().extend(c.w * self.context_opacity);
        let mut w = if d <= radius { 1.0 } else { 0.0 };
        if edge > 0.0 {
            w = 1.0 - smoothstep(radius - 0.5 * edge, radius + 0.5 * edge, d);
        }
        if w <= 0.0 {
            return context;
        }
        let fc = lut_lookup(&ctx.atlas[self.row], window01(s.value, self.window.0, self.window.1));
        context.lerp(fc.truncate().extend(fc.w * self.opacity), w)
    }
}
