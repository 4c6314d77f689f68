//! Camera interaction on the graph's own camera (eye, target, up in world
//! mm), so whatever the viewer shows is what a saved case reproduces.

use crate::graph::{Camera, Projection};
use glam::{Mat4, Quat, Vec3, Vec4};

/// The six standard views of 3D Slicer: seen from the named side of the patient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StdView {
    Anterior,
    Posterior,
    Left,
    Right,
    Superior,
    Inferior,
}

impl StdView {
    pub const ALL: [(StdView, &'static str); 6] = [
        (StdView::Anterior, "A"),
        (StdView::Posterior, "P"),
        (StdView::Left, "L"),
        (StdView::Right, "R"),
        (StdView::Superior, "S"),
        (StdView::Inferior, "I"),
    ];
}

fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from(a)
}

/// Rotates the eye about the target: horizontal drags turn about the
/// camera's up axis, vertical drags about its right axis (the up vector turns
/// with it, so dragging over the pole keeps going instead of flipping).
pub fn orbit(cam: &mut Camera, dx: f32, dy: f32) {
    let (eye, target) = (v3(cam.eye), v3(cam.target));
    let offset = eye - target;
    let forward = (-offset).normalize_or(Vec3::Y);
    let up = v3(cam.up).normalize_or(Vec3::Z);
    let right = forward.cross(up).normalize_or(Vec3::X);
    let up = right.cross(forward);
    let rot = Quat::from_axis_angle(up, -dx * 0.01) * Quat::from_axis_angle(right, -dy * 0.01);
    cam.eye = (target + rot * offset).to_array();
    cam.up = (rot * up).to_array();
}

/// Fly-through mouse-look: turns the view about the eye (the target moves,
/// keeping its distance), horizontal drags about the camera's up axis,
/// vertical ones about its right axis, as [`orbit`] does about the target.
pub fn look(cam: &mut Camera, dx: f32, dy: f32) {
    let (eye, target) = (v3(cam.eye), v3(cam.target));
    let offset = target - eye;
    let forward = offset.normalize_or(Vec3::Y);
    let up = v3(cam.up).normalize_or(Vec3::Z);
    let right = forward.cross(up).normalize_or(Vec3::X);
    let up = right.cross(forward);
    let rot = Quat::from_axis_angle(up, -dx * 0.005) * Quat::from_axis_angle(right, -dy * 0.005);
    cam.target = (eye + rot * offset).to_array();
    cam.up = (rot * up).to_array();
}

/// Fly-through motion: moves eye and target together by `amount` (mm)
/// along the camera's (right, up, forward) axes.
pub fn fly(cam: &mut Camera, amount: Vec3) {
    let (eye, target) = (v3(cam.eye), v3(cam.target));
    let forward = (target - eye).normalize_or(Vec3::Y);
    let right = forward.cross(v3(cam.up)).normalize_or(Vec3::X);
    let up = right.cross(forward);
    let d = right * amount.x + up * amount.y + forward * amount.z;
    cam.eye = (eye + d).to_array();
    cam.target = (target + d).to_array();
}

/// The (right, up, forward) direction the held keys ask for: W/S or ↑/↓
/// forward and back, A/D or ←/→ left and right, E/Q up and down.
pub fn fly_keys(down: &std::collections::HashSet<egui::Key>) -> Vec3 {
    use egui::Key;
    let axis =
        |plus: &[Key], minus: &[Key]| (plus.iter().any(|k| down.contains(k)) as i32 - minus.iter().any(|k| down.contains(k)) as i32) as f32;
    Vec3::new(
        axis(&[Key::D, Key::ArrowRight], &[Key::A, Key::ArrowLeft]),
        axis(&[Key::E], &[Key::Q]),
        axis(&[Key::W, Key::ArrowUp], &[Key::S, Key::ArrowDown]),
    )
}

/// Fly speed (mm/s): the camera's, else a tenth of the scene's diagonal per second.
pub fn fly_speed(cam: &Camera, scene_diagonal_mm: f32) -> f32 {
    cam.fly_speed.unwrap_or(0.1 * scene_diagonal_mm.max(10.0))
}

/// Millimetres per pixel at the target's depth, for a view `height_px` tall.
fn mm_per_px(cam: &Camera, height_px: f32) -> f32 {
    let h = match cam.projection {
        Projection::Perspective => 2.0 * (v3(cam.eye) - v3(cam.target)).length() * (cam.fov_y.to_radians() * 0.5).tan(),
        Projection::Orthographic => cam.ortho_height,
    };
    h / height_px.max(1.0)
}

/// Moves eye and target together so the point under the mouse follows it.
pub fn pan(cam: &mut Camera, dx: f32, dy: f32, height_px: f32) {
    let (eye, target) = (v3(cam.eye), v3(cam.target));
    let forward = (target - eye).normalize_or(Vec3::Y);
    let right = forward.cross(v3(cam.up)).normalize_or(Vec3::X);
    let up = right.cross(forward);
    let s = mm_per_px(cam, height_px);
    let d = (-right * dx + up * dy) * s;
    cam.eye = (eye + d).to_array();
    cam.target = (target + d).to_array();
}

/// `factor` < 1 zooms in (dolly for perspective, smaller height for orthographic).
pub fn zoom(cam: &mut Camera, factor: f32) {
    let factor = factor.clamp(0.2, 5.0);
    match cam.projection {
        Projection::Perspective => {
            let (eye, target) = (v3(cam.eye), v3(cam.target));
            let offset = (eye - target) * factor;
            if offset.length() > 1.0 {
                cam.eye = (target + offset).to_array();
            }
        }
        Projection::Orthographic => cam.ortho_height = (cam.ortho_height * factor).max(1.0),
    }
}

/// Looks at `center` from the named side at the camera's current distance.
pub fn standard(cam: &mut Camera, view: StdView, center: Vec3) {
    let dist = (v3(cam.eye) - v3(cam.target)).length().max(10.0);
    let (dir, up) = match view {
        StdView::Anterior => (Vec3::Y, Vec3::Z),
        StdView::Posterior => (-Vec3::Y, Vec3::Z),
        StdView::Left => (-Vec3::X, Vec3::Z),
        StdView::Right => (Vec3::X, Vec3::Z),
        StdView::Superior => (Vec3::Z, Vec3::Y),
        StdView::Inferior => (-Vec3::Z, Vec3::Y),
    };
    cam.target = center.to_array();
    cam.eye = (center + dir * dist).to_array();
    cam.up = up.to_array();
}

/// The ray through pixel `px` (top-left origin, pixel units) of an image of
/// `size` pixels: the same matrices the renderer uses
/// ([`crate::encoding::frame_data`]), unprojected at depth 0 and 1.
pub fn pixel_ray(world_from_clip: Mat4, px: [f32; 2], size: [f32; 2]) -> (Vec3, Vec3) {
    let x = px[0] / size[0] * 2.0 - 1.0;
    let y = 1.0 - px[1] / size[1] * 2.0;
    let a = world_from_clip * Vec4::new(x, y, 0.0, 1.0);
    let b = world_from_clip * Vec4::new(x, y, 1.0, 1.0);
    let (a, b) = (a.truncate() / a.w, b.truncate() / b.w);
    (a, (b - a).normalize_or(Vec3::Y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbit_keeps_distance_and_zoom_scales_it() {
        let mut c = Camera::default();
        let d0 = (v3(c.eye) - v3(c.target)).length();
        orbit(&mut c, 40.0, -25.0);
        assert!(((v3(c.eye) - v3(c.target)).length() - d0).abs() < 1e-2);
        zoom(&mut c, 0.5);
        assert!(((v3(c.eye) - v3(c.target)).length() - d0 * 0.5).abs() < 1e-2);
        standard(&mut c, StdView::Left, Vec3::ZERO);
        assert!(c.eye[0] < -100.0 && c.eye[1].abs() < 1e-3);
    }
}
