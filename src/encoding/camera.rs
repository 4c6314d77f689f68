//! Camera matrices and camera rays: the CPU twin of the prelude's
//! `camera_ray`, which the oracle, picking and the viewer's overlays use.

use super::FrameData;
use crate::graph::{Camera, Projection};
use glam::{Mat4, Vec2, Vec3, Vec4};

/// A camera's matrices for an image of a given size.
pub struct CameraMatrices {
    /// The view-projection, clip ← world.
    pub clip_from_world: Mat4,
    /// The unit viewing direction.
    pub forward: Vec3,
    pub world_from_clip: Mat4,
    /// Eye-centred world offsets ← clip: the inverse of projection × the
    /// view's rotation (no translation), for rays as offsets from the eye.
    pub eye_from_clip: Mat4,
}

/// The matrices of `cam` for an image of `size`.
pub fn camera_matrices(cam: &Camera, size: [u32; 2]) -> CameraMatrices {
    let eye = Vec3::from(cam.eye);
    let target = Vec3::from(cam.target);
    let mut forward = (target - eye).normalize_or_zero();
    if forward == Vec3::ZERO {
        forward = Vec3::Y;
    }
    let mut up = Vec3::from(cam.up).normalize_or_zero();
    if up.cross(forward).length_squared() < 1e-8 {
        // Up parallel to the view: pick any perpendicular so the matrix exists.
        up = if forward.z.abs() < 0.9 { Vec3::Z } else { Vec3::Y };
    }
    let view = Mat4::look_to_rh(eye, forward, up);
    let aspect = size[0] as f32 / size[1].max(1) as f32;
    let proj = match cam.projection {
        Projection::Perspective => Mat4::perspective_rh(cam.fov_y.to_radians(), aspect, cam.near, 10_000.0),
        Projection::Orthographic => {
            let hh = cam.ortho_height * 0.5;
            let hw = cam.ortho_width.map_or(hh * aspect, |w| w * 0.5);
            Mat4::orthographic_rh(-hw, hw, -hh, hh, -1000.0, 10_000.0)
        }
    };
    // A lens shift moves the image window, not the eye: clip x' = x + s·w,
    // so every depth shifts by the same s in NDC (an off-axis frustum).
    let proj = if cam.shift == [0.0; 2] {
        proj
    } else {
        Mat4::from_cols(Vec4::X, Vec4::Y, Vec4::Z, Vec4::new(cam.shift[0], cam.shift[1], 0.0, 1.0)) * proj
    };
    let clip_from_world = proj * view;
    // Rays are unprojected as offsets from the eye (see `camera_ray`): the
    // inverse of projection × the view's rotation alone.
    let eye_from_clip = (proj * Mat4::look_to_rh(Vec3::ZERO, forward, up)).inverse();
    CameraMatrices { clip_from_world, forward, world_from_clip: clip_from_world.inverse(), eye_from_clip }
}

/// PCG's integer hash (Jarzynski & Olano 2020), the prelude's `pcg_hash`.
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277803737);
    (word >> 22) ^ word
}

/// Pixel `(x, y)`'s sample offset in [0, 1) (the prelude's `pixel_jitter`):
/// with `scene.jitter`, its ray samples at a + (k + offset)·step, which
/// turns the rings a binary shape shows at a fixed step into fine noise.
pub fn pixel_jitter(x: u32, y: u32) -> f32 {
    (pcg_hash(x.wrapping_add(pcg_hash(y))) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The sample offset of pixel `(x, y)` in `frame`: ½, or its jitter.
pub fn sample_offset(frame: &FrameData, x: u32, y: u32) -> f32 {
    if frame.jitter { pixel_jitter(x, y) } else { 0.5 }
}

/// The camera ray through the point `pixel` (pixel units, top-left origin) of
/// the frame's image: the CPU twin of the prelude's `camera_ray`, operation for
/// operation. It starts on the near plane; a perspective ray points away from
/// the eye, an orthographic one along the view.
///
/// Unprojecting the near and far points through the full inverse
/// view-projection (near 1 mm, far 10 m) loses about 1e-4 of the direction to
/// f32 cancellation (the far point's w is 1 − 0.9999), and a GPU rounds that
/// differently: up to 0.05 mm off the true ray at 0.5 m. A ray that grazes a
/// volume face moves its entry, and so every sample, by that over the grazing
/// angle (30× on a real head CT seen from just above the skull), which is
/// enough to change which samples catch a thin skin fold. Offsets from the eye
/// at the near plane have no such cancellation: the ray is good to a few ulp.
pub fn camera_ray(f: &FrameData, pixel: Vec2) -> (Vec3, Vec3) {
    let inv = Vec2::new(1.0 / f.size[0] as f32, 1.0 / f.size[1] as f32);
    let ndc = Vec2::new(pixel.x * inv.x * 2.0 - 1.0, 1.0 - pixel.y * inv.y * 2.0);
    let near = f.eye_from_clip * ndc.extend(0.0).extend(1.0);
    let p0 = near.truncate() / near.w;
    let dir = if f.orthographic { f.forward } else { p0.normalize() };
    (f.eye + p0, dir)
}
