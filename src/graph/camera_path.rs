//! Camera path files: key cameras a fly-through passes, and the cameras of
//! its frames (`volgraph render GRAPH --camera-path path.toml -o frames/`).
//!
//! ```toml
//! frames = 48                        # frames over the whole path (key 1 … key N)
//!
//! [[key]]
//! eye = [0.0, -60.0, 10.0]           # world mm (RAS)
//! target = [0.0, 40.0, 10.0]
//! up = [0.0, 0.0, 1.0]               # optional: the graph camera's
//! fov_y = 100.0                      # optional: the graph camera's
//!
//! [[key]]
//! eye = [0.0, -20.0, 12.0]
//! target = [0.0, 80.0, 12.0]
//! ```
//!
//! Eye and target follow a uniform Catmull–Rom spline through the keys (it
//! passes through every key, with a continuous tangent; the ends repeat
//! their key), `up` and `fov_y` are interpolated linearly; frame `i` of `n`
//! lies at key `i·(N − 1)/(n − 1)`. Everything else is the graph's camera.
//! Problems are [`Diagnostic`]s naming the file and line (E017).

use super::Camera;
use crate::diag::{Code, Diagnostic, Diagnostics};
use glam::Vec3;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// One key camera: what the file gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Key {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: Option<[f32; 3]>,
    pub fov_y: Option<f32>,
}

/// A parsed camera path.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPath {
    pub path: PathBuf,
    pub frames: u32,
    pub keys: Vec<Key>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPath {
    frames: Spanned<i64>,
    #[serde(default)]
    key: Vec<Spanned<RawKey>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKey {
    eye: Spanned<Vec<f64>>,
    target: Spanned<Vec<f64>>,
    up: Option<Spanned<Vec<f64>>>,
    fov_y: Option<Spanned<f64>>,
}

fn bad(path: &Path, span: std::ops::Range<usize>, message: String, label: &str) -> Diagnostic {
    Diagnostic::new(Code::BadSetting, path, message).at(Some(span), label)
}

fn vec3(path: &Path, v: &Spanned<Vec<f64>>, name: &str, d: &mut Vec<Diagnostic>) -> [f32; 3] {
    match v.get_ref().as_slice() {
        [x, y, z] if [x, y, z].iter().all(|c| c.is_finite() && c.abs() <= 1e6) => [*x as f32, *y as f32, *z as f32],
        _ => {
            d.push(bad(path, v.span(), format!("`{name}` must be three finite numbers (mm, at most 10⁶)"), "bad vector"));
            [0.0; 3]
        }
    }
}

/// Parses camera-path text as the file `path`.
pub fn parse(path: &Path, text: &str) -> Result<CameraPath, Diagnostics> {
    let raw: RawPath = toml::from_str(text).map_err(|e| {
        Diagnostics(vec![Diagnostic::new(Code::BadSetting, path, format!("not a camera path: {}", e.message())).at(e.span(), "here")])
    })?;
    let mut d = Vec::new();
    let frames = *raw.frames.get_ref();
    if !(1..=crate::limits::MAX_PATH_FRAMES as i64).contains(&frames) {
        d.push(bad(
            path,
            raw.frames.span(),
            format!("`frames` must be a whole number from 1 to {}", crate::limits::MAX_PATH_FRAMES),
            "frame count",
        ));
    }
    if raw.key.is_empty() {
        d.push(Diagnostic::new(Code::BadSetting, path, "a camera path needs at least one `[[key]]`".to_string()).at(Some(0..0), "no keys"));
    }
    if raw.key.len() > crate::limits::MAX_PATH_KEYS {
        d.push(bad(
            path,
            raw.key[crate::limits::MAX_PATH_KEYS].span(),
            format!("a camera path holds at most {} keys", crate::limits::MAX_PATH_KEYS),
            "past the limit",
        ));
    }
    let mut keys = Vec::new();
    for k in &raw.key {
        let k = k.get_ref();
        let eye = vec3(path, &k.eye, "eye", &mut d);
        let target = vec3(path, &k.target, "target", &mut d);
        if Vec3::from(eye).distance(Vec3::from(target)) < 1e-3 && eye != [0.0; 3] {
            d.push(bad(path, k.target.span(), "`target` must differ from `eye`".into(), "no view direction"));
        }
        let up = k.up.as_ref().map(|u| vec3(path, u, "up", &mut d));
        if let (Some(u), Some(span)) = (up, k.up.as_ref().map(|u| u.span()))
            && u == [0.0; 3]
        {
            d.push(bad(path, span, "`up` cannot be zero".into(), "no up direction"));
        }
        let fov_y = k.fov_y.as_ref().map(|f| {
            let v = *f.get_ref();
            if !(v > 0.0 && v < 179.0) {
                d.push(bad(path, f.span(), "`fov_y` must lie between 0 and 179 degrees".into(), "bad field of view"));
            }
            v as f32
        });
        keys.push(Key { eye, target, up, fov_y });
    }
    if !d.is_empty() {
        return Err(Diagnostics(d));
    }
    Ok(CameraPath { path: path.to_path_buf(), frames: frames as u32, keys })
}

/// Reads and parses the camera path at `path`.
pub fn load(path: &Path) -> Result<CameraPath, Diagnostics> {
    let text = super::file::read_limited(path).map_err(|d| Diagnostics(vec![d]))?;
    parse(path, &text)
}

/// Uniform Catmull–Rom between `p1` and `p2` at `t` ∈ [0, 1].
fn catmull_rom(p0: Vec3, p1: Vec3, p2: Vec3, p3: Vec3, t: f32) -> Vec3 {
    let (t2, t3) = (t * t, t * t * t);
    0.5 * (2.0 * p1 + (p2 - p0) * t + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2 + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3)
}

impl CameraPath {
    /// The camera of every frame, from `base` (the graph's camera) with the
    /// path's eye, target, up and field of view.
    pub fn cameras(&self, base: &Camera) -> Vec<Camera> {
        let n = self.keys.len();
        let at = |i: isize| &self.keys[i.clamp(0, n as isize - 1) as usize];
        let up = |k: &Key| Vec3::from(k.up.unwrap_or(base.up));
        let fov = |k: &Key| k.fov_y.unwrap_or(base.fov_y);
        (0..self.frames)
            .map(|f| {
                let u = if self.frames > 1 { f as f32 * (n - 1) as f32 / (self.frames - 1) as f32 } else { 0.0 };
                let seg = (u.floor() as isize).min(n as isize - 2).max(0);
                let t = if n > 1 { u - seg as f32 } else { 0.0 };
                let [k0, k1, k2, k3] = [at(seg - 1), at(seg), at(seg + 1), at(seg + 2)];
                let curve = |get: fn(&Key) -> [f32; 3]| {
                    catmull_rom(Vec3::from(get(k0)), Vec3::from(get(k1)), Vec3::from(get(k2)), Vec3::from(get(k3)), t).to_array()
                };
                Camera {
                    eye: curve(|k| k.eye),
                    target: curve(|k| k.target),
                    up: up(k1).lerp(up(k2), t).normalize_or(up(k1)).to_array(),
                    fov_y: fov(k1) + (fov(k2) - fov(k1)) * t,
                    ..base.clone()
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(text: &str) -> Result<CameraPath, Diagnostics> {
        parse(Path::new("path.toml"), text)
    }

    #[test]
    fn frames_pass_through_every_key_and_ends_hold_still() {
        let p = path(
            "frames = 5\n[[key]]\neye = [0.0, 0.0, 0.0]\ntarget = [0.0, 1.0, 0.0]\n\
             [[key]]\neye = [10.0, 0.0, 0.0]\ntarget = [10.0, 1.0, 0.0]\nfov_y = 90.0\n\
             [[key]]\neye = [20.0, 10.0, 0.0]\ntarget = [20.0, 11.0, 0.0]\n",
        )
        .unwrap();
        let base = Camera { fov_y: 30.0, ..Camera::default() };
        let c = p.cameras(&base);
        assert_eq!(c.len(), 5);
        // Frames 0, 2 and 4 lie on keys 1, 2 and 3.
        assert_eq!(c[0].eye, [0.0, 0.0, 0.0]);
        assert_eq!(c[2].eye, [10.0, 0.0, 0.0]);
        assert_eq!(c[4].eye, [20.0, 10.0, 0.0]);
        assert_eq!((c[0].fov_y, c[2].fov_y, c[4].fov_y), (30.0, 90.0, 30.0));
        assert_eq!(c[1].fov_y, 60.0);
        // Between keys 1 and 2 (ends repeated): the tangent at key 2 is
        // (key 3 − key 1)/2 = (10, 5, 0), so the midpoint is
        // (p1 + p2)/2 − (m2 − m1)/8 with m1 = (p2 − p1)/2 = (5, 0, 0).
        let expected = Vec3::new(5.0, 0.0, 0.0) - (Vec3::new(10.0, 5.0, 0.0) - Vec3::new(5.0, 0.0, 0.0)) / 8.0;
        assert!((Vec3::from(c[1].eye) - expected).length() < 1e-5, "{:?}", c[1].eye);
        // The rest of the camera is the graph's.
        assert_eq!(c[3].projection, base.projection);
        // One key: every frame is that camera.
        let one = path("frames = 3\n[[key]]\neye = [1.0, 2.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n").unwrap();
        assert!(one.cameras(&base).iter().all(|c| c.eye == [1.0, 2.0, 3.0]));
    }

    #[test]
    fn bad_paths_name_the_line() {
        for (text, says, line) in [
            ("frames = 0\n[[key]]\neye = [0.0, 0.0, 0.0]\ntarget = [0.0, 1.0, 0.0]\n", "`frames` must be", 1),
            ("frames = 2\n[[key]]\neye = [0.0, 0.0]\ntarget = [0.0, 1.0, 0.0]\n", "`eye` must be three", 3),
            ("frames = 2\n[[key]]\neye = [0.0, 0.0, 0.0]\ntarget = [0.0, 1.0, 0.0]\nfov_y = 200.0\n", "`fov_y` must lie", 5),
            ("frames = 2\n", "at least one", 1),
            ("frames = 2\n[[key]]\neye = [0.0, 0.0, 0.0]\ntarget = [0.0, 1.0, 0.0]\nzoom = 2\n", "not a camera path", 5),
        ] {
            let d = path(text).expect_err(text);
            let hit = d.iter().find(|x| x.message.contains(says)).unwrap_or_else(|| panic!("{text}: {}", d.render(&[])));
            assert_eq!(hit.code, Code::BadSetting);
            let span = hit.span.clone().expect("a span");
            assert_eq!(text[..span.start].matches('\n').count() + 1, line, "{says}");
        }
    }
}
