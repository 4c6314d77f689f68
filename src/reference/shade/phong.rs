//! `shade.phong` (nodes/shade/phong.wgsl): two-sided Blinn-Phong with the
//! sample's normal (the gradient, or the cut face's), headlight or fixed
//! light; samples without a normal stay unshaded.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::Sample;
use crate::reference::stages::{ColourOp, OpCtx, Result};
use glam::{Vec3, Vec4};

struct Phong {
    ambient: f32,
    diffuse: f32,
    specular: f32,
    shininess: f32,
    fixed_light: bool,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn ColourOp>> {
    let p = &n.params;
    Ok(Box::new(Phong {
        ambient: p.f32("ambient")?,
        diffuse: p.f32("diffuse")?,
        specular: p.f32("specular")?,
        shininess: p.f32("shininess")?,
        fixed_light: p.u32("light")? == 1,
    }))
}

impl ColourOp for Phong {
    fn apply(&self, c: Vec4, s: &Sample, ctx: &OpCtx) -> Vec4 {
        let view = ctx.view;
        if s.normal.length_squared() < 0.25 {
            return c;
        }
        let n = if s.normal.dot(view) >= 0.0 { s.normal } else { -s.normal };
        let l = if self.fixed_light { ctx.light.normalize() } else { view };
        let diff = n.dot(l).max(0.0);
        let h = (l + view).normalize();
        let spec = n.dot(h).max(0.0).powf(self.shininess);
        let rgb = c.truncate() * (self.ambient + self.diffuse * diff) + Vec3::splat(self.specular * spec);
        rgb.min(Vec3::ONE).extend(c.w)
    }
}
