//! `section.plane` (nodes/section/plane.wgsl): an opaque section of one
//! volume's raw data through a plane, with its own table and window.

use crate::reference::params::NodeCtx;
use crate::reference::prelude::{FieldRef, Ray, Sampler, field_value, lut_lookup, window01};
use crate::reference::stages::{Result, Section};
use glam::{Vec3, Vec4};

struct SectionPlane {
    row: usize,
    normal: Vec3,
    point: Vec3,
    window: (f32, f32),
    opacity: f32,
}

pub fn build(n: &NodeCtx) -> Result<Box<dyn Section>> {
    let p = &n.params;
    Ok(Box::new(SectionPlane {
        row: n.lut("lut")?,
        normal: p.vec3("normal")?,
        point: p.vec3("point")?,
        window: (p.f32("window_center")?, p.f32("window_width")?),
        opacity: p.f32("opacity")?,
    }))
}

impl Section for SectionPlane {
    fn t(&self, ray: &Ray) -> f32 {
        let n = self.normal.normalize();
        let dn = ray.dir.dot(n);
        if dn.abs() < 1e-8 {
            return -1.0;
        }
        (self.point - ray.origin).dot(n) / dn
    }

    fn colour(&self, ray: &Ray, t: f32, volume: &FieldRef, atlas: &[Vec<[f32; 4]>], sample: Sampler) -> Vec4 {
        let pos = ray.origin + t * ray.dir;
        let v = (volume.m * pos.extend(1.0)).truncate();
        if v.cmplt(Vec3::splat(-0.5)).any() || v.cmpgt(volume.dims - Vec3::splat(0.5)).any() {
            return Vec4::ZERO;
        }
        let x = window01(field_value(volume, pos, sample), self.window.0, self.window.1);
        lut_lookup(&atlas[self.row], x).truncate().extend(self.opacity)
    }
}
