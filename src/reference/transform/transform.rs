//! `transform` (nodes/transform/transform.wgsl): registration, world ←
//! file world, as matrix × T × R(z·y·x) × S.

use crate::reference::params::NodeCtx;
use crate::reference::stages::Result;
use glam::Mat4;

pub fn build(n: &NodeCtx) -> Result<Mat4> {
    let p = &n.params;
    let r = p.vec3("rotate")? * (std::f32::consts::PI / 180.0);
    let s = p.vec3("scale")?;
    let t = p.vec3("translate")?;
    Ok(p.mat4("matrix")?
        * Mat4::from_translation(t)
        * Mat4::from_rotation_z(r.z)
        * Mat4::from_rotation_y(r.y)
        * Mat4::from_rotation_x(r.x)
        * Mat4::from_scale(s))
}
