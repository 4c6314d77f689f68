//! `ray.lens` (nodes/ray/lens.wgsl): a magnifying lens — camera rays
//! through a disk about `center` (perpendicular to the view) converge through
//! a focal point and show the first sample of their volume at least
//! `threshold` opaque under the lens's table, uncomposited.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{FieldRef, FrameCtx, Ivs, Ray, Sampler, field_value, lut_lookup, window01};
use crate::reference::stages::{RayKind, Result};
use glam::{Vec3, Vec4};

struct Lens {
    row: usize,
    center: Vec3,
    radius: f32,
    focal_distance: f32,
    magnification: f32,
    window: (f32, f32),
    threshold: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn RayKind>> {
    let p = &n.params;
    Ok(Box::new(Lens {
        row: n.lut("lut")?,
        center: p.vec3("center")?,
        radius: p.f32("radius")?,
        focal_distance: p.f32("focal_distance")?,
        magnification: p.f32("magnification")?,
        window: (p.f32("window_center")?, p.f32("window_width")?),
        threshold: p.f32("threshold")?,
    }))
}

impl RayKind for Lens {
    fn ray(&self, r: Ray, fr: &FrameCtx) -> Ray {
        let n = fr.forward;
        let dn = r.dir.dot(n);
        if dn.abs() < 1e-8 {
            return r;
        }
        let c = self.center;
        let hit = r.origin + (c - r.origin).dot(n) / dn * r.dir;
        if hit.distance(c) >= self.radius {
            return r;
        }
        let fp = c - self.focal_distance * n;
        let q = c + (hit - c) / self.magnification;
        Ray { origin: fp, dir: (q - fp).normalize(), focal: true }
    }

    fn focal(
        &self,
        ray: &Ray,
        ivs: &Ivs,
        volume: &FieldRef,
        atlas: &[Vec<[f32; 4]>],
        fr: &FrameCtx,
        sample: Sampler,
    ) -> (Vec4, Option<Vec3>) {
        let mut budget = fr.max_samples;
        for &(a, b) in &ivs.0 {
            let mut k = 0u32;
            loop {
                let t = a + (k as f32 + 0.5) * fr.step;
                if t > b || budget == 0 {
                    break;
                }
                budget -= 1;
                let at = ray.origin + t * ray.dir;
                let c = lut_lookup(&atlas[self.row], window01(field_value(volume, at, sample), self.window.0, self.window.1));
                if c.w >= self.threshold && c.w > 0.0 {
                    return (c.truncate().extend(1.0), Some(at));
                }
                k += 1;
            }
        }
        (Vec4::ZERO, None)
    }
}
