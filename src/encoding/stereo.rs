//! Stereo pairs: each eye's camera and image size, and the two eye images
//! composed into one (side by side, red–cyan anaglyph).
//!
//! The eyes sit `eye_separation` apart along the camera's right axis and
//! look parallel to its view (parallel axes, no toe-in, so no vertical
//! parallax); each eye's frustum is shifted (a lens shift, see
//! [`crate::graph::Camera::shift`]) so that both see the same window on the
//! convergence plane: a point at the convergence distance falls on the same
//! pixel in both eyes, a nearer one is shifted towards the nose (crossed
//! parallax), a farther one away from it. The renderer and the oracle both
//! draw each eye as an ordinary frame of the eye's graph, so one compiled
//! pipeline draws both eyes; the geometry here has analytic tests of its own.

use crate::diag::Diagnostic;
use crate::graph::{Camera, SceneGraph, StereoMode};
use glam::Vec3;

/// One eye's image size for an output of `size`: half the width side by side.
pub fn eye_size(mode: StereoMode, size: [u32; 2]) -> [u32; 2] {
    match mode {
        StereoMode::SideBySide => [(size[0] / 2).max(1), size[1]],
        StereoMode::Off | StereoMode::Anaglyph => size,
    }
}

/// The eye's offset along the camera's right axis (mm): left negative.
fn offset(left: bool, separation: f32) -> f32 {
    if left { -0.5 * separation } else { 0.5 * separation }
}

/// The distance to the zero-parallax plane: the setting, else eye to target.
pub fn convergence(cam: &Camera, convergence: Option<f32>) -> f32 {
    convergence.unwrap_or_else(|| (Vec3::from(cam.target) - Vec3::from(cam.eye)).length()).max(1e-3)
}

/// The left and right eye cameras of `cam` for eye images of `eye_size`.
/// Perspective only ([`crate::check::stereo_problem`] refuses the rest).
pub fn eye_cameras(cam: &Camera, separation: f32, convergence_mm: f32, eye_size: [u32; 2]) -> [Camera; 2] {
    let eye = Vec3::from(cam.eye);
    let forward = (Vec3::from(cam.target) - eye).normalize_or(Vec3::Y);
    let mut up = Vec3::from(cam.up).normalize_or_zero();
    if up.cross(forward).length_squared() < 1e-8 {
        // As `camera_matrices` does for an up along the view.
        up = if forward.z.abs() < 0.9 { Vec3::Z } else { Vec3::Y };
    }
    // Screen right, as `Mat4::look_to_rh` builds it.
    let right = forward.cross(up).normalize();
    let aspect = eye_size[0] as f32 / eye_size[1].max(1) as f32;
    // Half the window's width at the convergence distance (mm).
    let half_width = convergence_mm * (cam.fov_y.to_radians() * 0.5).tan() * aspect;
    [true, false].map(|left| {
        let e = offset(left, separation);
        let mut c = cam.clone();
        c.eye = (eye + right * e).to_array();
        c.target = (Vec3::from(cam.target) + right * e).to_array();
        // The eye sees the centre eye's window: a point at the convergence
        // distance straight ahead of the centre lies −e off this eye's
        // axis, −e / half_width in NDC; shifting by +e / half_width puts it
        // back on the centre of the image.
        c.shift[0] = cam.shift[0] + e / half_width;
        c
    })
}

/// The two eye graphs of a stereo graph seen at `size` (its camera replaced
/// by each eye's, its size by the eye's, stereo off), or `None` when stereo
/// is off. The renderer draws them with the graph's own pipeline; derived
/// volumes (a curvilinear crop's screen region) stay those of the centre
/// camera. An odd width side by side loses its last column (the viewer's
/// sizes; `check` asks `render` for an even one).
pub fn eye_graphs(g: &SceneGraph, size: [u32; 2]) -> Result<Option<[SceneGraph; 2]>, Diagnostic> {
    let st = g.scene.stereo;
    if st.mode == StereoMode::Off {
        return Ok(None);
    }
    let mut at_size = g.clone();
    at_size.scene.size = [size[0] & !1, size[1]];
    if let Some(d) = crate::check::stereo_problem(&at_size) {
        return Err(d);
    }
    let size = eye_size(st.mode, size);
    let cams = eye_cameras(&g.camera, st.eye_separation, convergence(&g.camera, st.convergence), size);
    Ok(Some(cams.map(|cam| {
        let mut e = g.clone();
        e.camera = cam;
        e.scene.size = size;
        e.scene.stereo.mode = StereoMode::Off;
        e
    })))
}

/// The frame that drew `pixel` of an output of `size`, for casting a pick
/// ray through it: side by side, the eye whose half holds the pixel (its
/// graph, the eye's size and the pixel within that half); anaglyph, whose
/// eyes overlap on every pixel, and stereo off, the graph itself (the
/// centre camera sees halfway between the eyes, where a fused point is).
pub fn frame_at(g: &SceneGraph, size: [u32; 2], pixel: [u32; 2]) -> Result<(SceneGraph, [u32; 2], [u32; 2]), Diagnostic> {
    if g.scene.stereo.mode != StereoMode::SideBySide {
        return Ok((g.clone(), size, pixel));
    }
    let Some([left, right]) = eye_graphs(g, size)? else { return Ok((g.clone(), size, pixel)) };
    let eye = eye_size(StereoMode::SideBySide, size);
    Ok(if pixel[0] < eye[0] { (left, eye, pixel) } else { (right, eye, [(pixel[0] - eye[0]).min(eye[0] - 1), pixel[1]]) })
}

/// The output image of `mode` from the two eye images (each of
/// [`eye_size`]): side by side, left eye on the left; anaglyph, red from
/// the left eye and green and blue from the right.
pub fn compose(mode: StereoMode, left: &image::RgbaImage, right: &image::RgbaImage) -> image::RgbaImage {
    let (w, h) = left.dimensions();
    match mode {
        StereoMode::Off => left.clone(),
        StereoMode::SideBySide => {
            let mut out = image::RgbaImage::new(2 * w, h);
            for (x, y, p) in left.enumerate_pixels() {
                out.put_pixel(x, y, *p);
            }
            for (x, y, p) in right.enumerate_pixels() {
                out.put_pixel(w + x, y, *p);
            }
            out
        }
        StereoMode::Anaglyph => image::RgbaImage::from_fn(w, h, |x, y| {
            let (l, r) = (left.get_pixel(x, y).0, right.get_pixel(x, y).0);
            image::Rgba([l[0], r[1], r[2], l[3].max(r[3])])
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoding::camera_matrices;
    use glam::Vec4;

    /// Where a world point lands in an eye's image (pixels from the left).
    fn pixel_x(cam: &Camera, size: [u32; 2], p: Vec3) -> f32 {
        let c = camera_matrices(cam, size).clip_from_world * Vec4::new(p.x, p.y, p.z, 1.0);
        (c.x / c.w * 0.5 + 0.5) * size[0] as f32
    }

    /// Parallax against the textbook formula for parallel-axis stereo: a
    /// point at depth Z shifts by s·(1 − C/Z) on the convergence plane
    /// between the eyes, which is s·(1 − C/Z) / (2·half_width) of the image.
    #[test]
    fn parallax_follows_depth_and_vanishes_on_the_convergence_plane() {
        let cam = Camera { eye: [0.0, -500.0, 0.0], target: [0.0; 3], fov_y: 30.0, ..Camera::default() };
        let size = [64, 96];
        let (s, c) = (60.0, 500.0);
        let [l, r] = eye_cameras(&cam, s, c, size);
        let half_width = c * (15f32.to_radians()).tan() * (64.0 / 96.0);
        for (depth, lateral) in [(500.0, 0.0), (500.0, 30.0), (400.0, -20.0), (700.0, 10.0), (2000.0, 0.0)] {
            // Depth along the view (+y here), lateral along screen right (+x).
            let p = Vec3::new(lateral, -500.0 + depth, 5.0);
            let parallax = pixel_x(&r, size, p) - pixel_x(&l, size, p);
            let expected = s * (1.0 - c / depth) / (2.0 * half_width) * size[0] as f32;
            assert!((parallax - expected).abs() < 1e-3, "depth {depth}: parallax {parallax} px, expected {expected}");
        }
        // Both eyes look along the camera's axis: no vertical parallax.
        for cam in [&l, &r] {
            let d = Vec3::from(cam.target) - Vec3::from(cam.eye);
            assert!((d.normalize() - Vec3::Y).length() < 1e-6);
        }
        assert_eq!(l.eye[0], -30.0);
        assert_eq!(r.eye[0], 30.0);
    }

    /// A pixel of a side-by-side output belongs to the eye whose half holds
    /// it: a point projected by the right eye is found again at that pixel
    /// plus the left half's width.
    #[test]
    fn a_side_by_side_pixel_maps_to_its_eye() {
        let mut g = SceneGraph::new("stereo.toml");
        g.camera = Camera { eye: [0.0, -300.0, 0.0], target: [0.0; 3], fov_y: 30.0, ..Camera::default() };
        g.scene.stereo.mode = StereoMode::SideBySide;
        g.scene.stereo.eye_separation = 40.0;
        let size = [128, 64];
        let p = Vec3::new(12.0, 60.0, -4.0);
        let [_, r] = eye_cameras(&g.camera, 40.0, convergence(&g.camera, None), [64, 64]);
        let x = pixel_x(&r, [64, 64], p);
        let (eye, eye_size, pixel) = frame_at(&g, size, [64 + x as u32, 30]).unwrap();
        assert_eq!(eye_size, [64, 64]);
        assert_eq!(pixel, [x as u32, 30]);
        assert_eq!(eye.camera.eye, r.eye);
        assert_eq!(eye.camera.shift, r.shift);
        assert_eq!(eye.scene.stereo.mode, StereoMode::Off);
        let (eye, _, pixel) = frame_at(&g, size, [10, 3]).unwrap();
        assert!(eye.camera.eye[0] < 0.0, "the left half is the left eye");
        assert_eq!(pixel, [10, 3]);
        g.scene.stereo.mode = StereoMode::Anaglyph;
        let (centre, s, pixel) = frame_at(&g, size, [100, 3]).unwrap();
        assert_eq!((centre.camera.eye, s, pixel), (g.camera.eye, size, [100, 3]));
    }

    #[test]
    fn side_by_side_halves_the_width_and_anaglyph_takes_red_from_the_left() {
        assert_eq!(eye_size(StereoMode::SideBySide, [128, 64]), [64, 64]);
        assert_eq!(eye_size(StereoMode::Anaglyph, [128, 64]), [128, 64]);
        let left = image::RgbaImage::from_pixel(2, 1, image::Rgba([10, 20, 30, 40]));
        let right = image::RgbaImage::from_pixel(2, 1, image::Rgba([50, 60, 70, 80]));
        let sbs = compose(StereoMode::SideBySide, &left, &right);
        assert_eq!(sbs.dimensions(), (4, 1));
        assert_eq!(sbs.get_pixel(1, 0).0, [10, 20, 30, 40]);
        assert_eq!(sbs.get_pixel(2, 0).0, [50, 60, 70, 80]);
        assert_eq!(compose(StereoMode::Anaglyph, &left, &right).get_pixel(0, 0).0, [10, 60, 70, 80]);
    }
}
