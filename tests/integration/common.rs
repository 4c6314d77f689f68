//! Shared helpers for the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use volgraph::graph::{SceneGraph, file as graph_file};
use volgraph::phantom::Phantom;
use volgraph::registry::Registry;
use volgraph::render::Renderer;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn registry() -> Registry {
    Registry::builtin().unwrap_or_else(|d| panic!("built-in registry: {d}"))
}

/// A renderer on whatever adapter wgpu finds (lavapipe in CI). Without one the
/// test fails with the install line, unless VOLGRAPH_SKIP_GPU=1 says to skip.
pub fn renderer() -> Option<Renderer> {
    match Renderer::new() {
        Ok(r) => Some(r),
        Err(e) if std::env::var_os("VOLGRAPH_SKIP_GPU").is_some() => {
            eprintln!("skipping GPU test (VOLGRAPH_SKIP_GPU is set): {e}");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// Parses graph text as if it were the file `dir/name`.
pub fn graph_in(dir: &Path, name: &str, text: &str) -> SceneGraph {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write graph");
    graph_file::load(&path).unwrap_or_else(|d| panic!("{}", d.render(&[])))
}

/// Largest per-channel difference between two images of the same size.
pub fn max_diff(a: &image::RgbaImage, b: &image::RgbaImage) -> u8 {
    assert_eq!(a.dimensions(), b.dimensions(), "image sizes differ");
    a.as_raw().iter().zip(b.as_raw()).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0)
}

/// Saves a PNG under target/test-images for people to look at.
pub fn keep(img: &image::RgbaImage, name: &str) {
    let dir = root().join("target/test-images");
    let _ = std::fs::create_dir_all(&dir);
    let _ = img.save(dir.join(name));
}

/// Renders on the GPU and on the CPU reference; returns both images.
pub fn gpu_and_reference(r: &mut Renderer, g: &SceneGraph, reg: &Registry) -> (image::RgbaImage, image::RgbaImage) {
    let p = r.prepare(g, reg).unwrap_or_else(|e| panic!("prepare: {e}"));
    let gpu = r.render_image(&p, g, g.scene.size).unwrap_or_else(|e| panic!("render: {e}"));
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    let px = volgraph::reference::render(g, reg, p.plan(), &vols, g.scene.size).unwrap_or_else(|e| panic!("reference: {e}"));
    (gpu, volgraph::reference::to_image(&px, g.scene.size))
}

/// Whether this run is CI: the environment variable `CI` is set (to anything
/// but "", "0" or "false"). The CI runner sets `CI=true`; `.ci/run` exports
/// `CI=1` as well.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !matches!(v.trim().to_ascii_lowercase().as_str(), "" | "0" | "false"))
}

/// A test (or one case of it) that cannot run here, and why. In CI this
/// fails the test with the reason: what did not run must not pass there.
/// Elsewhere it prints the reason, and the caller skips.
#[track_caller]
pub fn cannot_run(reason: impl std::fmt::Display) {
    if in_ci() {
        panic!("cannot run: {reason}\n(CI is set, so a test that cannot run fails instead of being skipped)");
    }
    eprintln!("skipped: {reason} (in CI, with CI set, this fails)");
}

/// The first volume file of `g` that lies in the git-ignored `data-extra/`
/// (real data fetched on demand, e.g. by scripts/fetch-real-ct.sh) and is
/// absent: tests skip such graphs through [`cannot_run`] (in CI they fail).
pub fn absent_extra_data(g: &SceneGraph) -> Option<PathBuf> {
    g.graph
        .node_weights()
        .filter_map(|n| match n.params.get("file") {
            Some(volgraph::value::Value::Str(f)) => Some(g.resolve_path(f)),
            _ => None,
        })
        .find(|f| f.components().any(|c| c.as_os_str() == "data-extra") && !f.exists())
}

/// `[scene]` line for tests that compare the GPU with the oracle at sharp
/// thresholds (clip planes, interval ends, peeling, label boundaries, iso
/// values): samples on the a + (k + ½)·step grid. At jittered (generic)
/// positions the GPU's and the CPU's f32 arithmetic differ in the last bit
/// (fused multiply-adds), which can flip such a threshold at an isolated
/// pixel; jittered rendering is held to the oracle by its own tests
/// (`ground_truth::jitter…`) and by every graph in `graphs/`.
pub const ON_THE_GRID: &str = "jitter = false";

/// Graph text builder: a scene and a camera looking at the origin, then
/// nodes as (id, kind, inputs, params) TOML fragments.
pub struct G {
    pub text: String,
}

impl G {
    /// `extra_scene`: more `[scene]` lines (e.g. `opacity_unit = 1.0`).
    /// Samples stay on the a + (k + ½)·step grid ([`ON_THE_GRID`]) unless
    /// `extra_scene` sets `jitter` itself.
    pub fn new(size: u32, projection: &str, eye: [f32; 3], up: [f32; 3], extra_scene: &str) -> G {
        let grid = if extra_scene.contains("jitter") { "" } else { ON_THE_GRID };
        G {
            text: format!(
                "[scene]\nsize = [{size}, {size}]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"mm\"\n{grid}\n{extra_scene}\n\
                 [camera]\nprojection = \"{projection}\"\neye = {eye:?}\ntarget = [0.0, 0.0, 0.0]\nup = {up:?}\nfov_y = 40.0\northo_height = 32.0\n"
            ),
        }
    }
    pub fn node(mut self, id: u32, kind: &str, inputs: &str, params: &str) -> G {
        self.text.push_str(&format!("\n[[node]]\nid = {id}\nkind = \"{kind}\"\n"));
        if !inputs.is_empty() {
            self.text.push_str(&format!("inputs = {{ {inputs} }}\n"));
        }
        if !params.is_empty() {
            self.text.push_str(&format!("params = {{ {params} }}\n"));
        }
        self
    }
}

/// An oblique perspective view of the origin, z up.
pub const PERSP: [f32; 3] = [38.0, -46.0, 30.0];
pub const UPZ: [f32; 3] = [0.0, 0.0, 1.0];

/// Writes `blob.nii` (32³ at 1 mm: a ball fading out by radius 13 mm, with
/// a ripple along x) and `tube.nii` (a 3 mm tube along z on another grid:
/// a vessel stand-in) into `dir`.
pub fn blob_and_tube(dir: &Path) {
    let mut p = Phantom::centred([32, 32, 32], [1.0; 3]);
    p.fill(|w, _| {
        let d = w.length() / 13.0;
        ((1.0 - d).max(0.0) + 0.2 * (w.x * 0.4).sin().abs() * (1.0 - d).max(0.0)) as f32
    });
    p.write_nifti(&dir.join("blob.nii")).unwrap();
    let mut v = Phantom::new([20, 20, 24], [1.5, 1.5, 1.25], [-14.25, -14.25, -14.375]);
    v.fill(|w, _| if ((w.x - 3.0).powi(2) + (w.y + 2.0).powi(2)).sqrt() < 3.0 { 1.0 } else { 0.0 });
    v.write_nifti(&dir.join("tube.nii")).unwrap();
}

/// A camera from first principles, for ground truth independent of the
/// library's glam matrices: the basis forward = normalize(target − eye),
/// right = normalize(forward × up), up′ = right × forward; a pixel centre's
/// normalized device coordinates; a perspective ray crosses the plane one mm
/// ahead of the eye at (ndc.x · tan(fov/2) · aspect, ndc.y · tan(fov/2)); an
/// orthographic ray is parallel to forward, offset by (ndc.x · w/2, ndc.y · h/2).
pub struct Pinhole {
    pub eye: glam::DVec3,
    pub forward: glam::DVec3,
    pub right: glam::DVec3,
    pub up: glam::DVec3,
    pub size: [u32; 2],
    /// Half extents of the image plane: at 1 mm for perspective, in mm for orthographic.
    pub half: (f64, f64),
    pub ortho: bool,
}

impl Pinhole {
    pub fn of(g: &SceneGraph, size: [u32; 2]) -> Pinhole {
        use glam::DVec3;
        let c = &g.camera;
        let eye = DVec3::from(c.eye.map(f64::from));
        let forward = (DVec3::from(c.target.map(f64::from)) - eye).normalize();
        let right = forward.cross(DVec3::from(c.up.map(f64::from))).normalize();
        let up = right.cross(forward);
        let aspect = size[0] as f64 / size[1] as f64;
        let ortho = c.projection == volgraph::graph::Projection::Orthographic;
        let half = if ortho {
            let hh = c.ortho_height as f64 / 2.0;
            (c.ortho_width.map_or(hh * aspect, |w| w as f64 / 2.0), hh)
        } else {
            let t = (c.fov_y as f64).to_radians().tan_half();
            (t * aspect, t)
        };
        Pinhole { eye, forward, right, up, size, half, ortho }
    }

    /// NDC of a pixel position (pixel units, top-left origin).
    pub fn ndc(&self, pixel: [f64; 2]) -> (f64, f64) {
        (2.0 * pixel[0] / self.size[0] as f64 - 1.0, 1.0 - 2.0 * pixel[1] / self.size[1] as f64)
    }

    /// The unit direction of the ray through a pixel position.
    pub fn dir(&self, pixel: [f64; 2]) -> glam::DVec3 {
        if self.ortho {
            return self.forward;
        }
        let (x, y) = self.ndc(pixel);
        (self.forward + x * self.half.0 * self.right + y * self.half.1 * self.up).normalize()
    }

    /// Where a world point projects, in pixel units (continuous; pixel (c, r)
    /// covers [c, c + 1) × [r, r + 1)); None behind a perspective eye.
    pub fn project(&self, p: glam::DVec3) -> Option<[f64; 2]> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        let (mut x, mut y) = (d.dot(self.right), d.dot(self.up));
        if !self.ortho {
            if z <= 0.0 {
                return None;
            }
            x /= z;
            y /= z;
        }
        let (nx, ny) = (x / self.half.0, y / self.half.1);
        Some([(nx + 1.0) / 2.0 * self.size[0] as f64, (1.0 - ny) / 2.0 * self.size[1] as f64])
    }
}

trait TanHalf {
    fn tan_half(self) -> f64;
}

impl TanHalf for f64 {
    fn tan_half(self) -> f64 {
        (self / 2.0).tan()
    }
}

/// After an edit was applied by `Renderer::sync` (a uniform or table write),
/// the image must be exactly what preparing the edited graph afresh draws, and
/// differ from the image before the edit: an edit written to the wrong place
/// (a wrong uniform offset, a stale table row) fails the first check, an edit
/// that is lost fails both.
pub fn assert_edit_matches_fresh_prepare(
    r: &mut Renderer,
    g: &SceneGraph,
    reg: &Registry,
    edited: &image::RgbaImage,
    before: &image::RgbaImage,
    what: &str,
) {
    let fresh = r.prepare(g, reg).unwrap_or_else(|e| panic!("{what}: prepare: {e}"));
    let want = r.render_image(&fresh, g, [edited.width(), edited.height()]).unwrap_or_else(|e| panic!("{what}: render: {e}"));
    let d = max_diff(edited, &want);
    assert_eq!(d, 0, "{what}: the synced image differs by {d}/255 from a fresh prepare of the edited graph");
    assert!(edited != before, "{what}: the edit changed nothing");
}

/// Where a cutting object lies, for checking what its cut may change.
pub enum Object {
    Sphere {
        c: [f64; 3],
        r: f64,
    },
    /// Centre, edge lengths, rotation (degrees about x, then y, then z).
    Cuboid {
        c: [f64; 3],
        size: [f64; 3],
        rotate: [f64; 3],
    },
    /// Half-spaces n·x ≤ d.
    Convex(Vec<[f64; 4]>),
    Union(Vec<Object>),
}

impl Object {
    /// Whether the ray from `o` along unit `d` passes within `pad` mm of the object.
    pub fn hit(&self, o: glam::DVec3, d: glam::DVec3, pad: f64) -> bool {
        use glam::{DMat3, DVec3};
        match self {
            Object::Sphere { c, r } => {
                let oc = DVec3::from(*c) - o;
                let t = oc.dot(d).max(0.0);
                (oc - t * d).length() <= r + pad
            }
            Object::Cuboid { c, size, rotate } => {
                let [rx, ry, rz] = rotate.map(f64::to_radians);
                let rot = DMat3::from_rotation_z(rz) * DMat3::from_rotation_y(ry) * DMat3::from_rotation_x(rx);
                let (lo, ld) = (rot.transpose() * (o - DVec3::from(*c)), rot.transpose() * d);
                let h = DVec3::from(*size) / 2.0 + DVec3::splat(pad);
                let (ta, tb) = ((-h - lo) / ld, (h - lo) / ld);
                let (t0, t1) = (ta.min(tb).max_element(), ta.max(tb).min_element());
                t0 <= t1 && t1 >= 0.0
            }
            Object::Convex(planes) => {
                let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                for p in planes {
                    let n = DVec3::new(p[0], p[1], p[2]);
                    let (e, fd) = (n.dot(o) - p[3] - pad * n.length(), n.dot(d));
                    if fd.abs() < 1e-12 {
                        if e > 0.0 {
                            return false;
                        }
                    } else if fd > 0.0 {
                        t1 = t1.min(-e / fd);
                    } else {
                        t0 = t0.max(-e / fd);
                    }
                }
                t0 <= t1
            }
            Object::Union(parts) => parts.iter().any(|p| p.hit(o, d, pad)),
        }
    }
}

/// How many pixels of `cut` differ by more than 2/255 from `uncut`; panics
/// when a changed pixel's first-principles ray misses `removed` (the object
/// a cut takes away), when given.
pub fn changed_by_cut(name: &str, cut: &image::RgbaImage, uncut: &image::RgbaImage, pin: &Pinhole, removed: Option<&Object>) -> usize {
    let mut changed = 0;
    for (x, y, px) in cut.enumerate_pixels() {
        let d = px.0.iter().zip(uncut.get_pixel(x, y).0).map(|(a, b)| a.abs_diff(b)).max().unwrap_or(0);
        if d > 2 {
            changed += 1;
            if let Some(object) = removed {
                let pixel = [x as f64 + 0.5, y as f64 + 0.5];
                assert!(
                    object.hit(pin.eye, pin.dir(pixel), 1.0),
                    "{name}: pixel ({x}, {y}) changed by {d}/255, but its ray misses the cut-away object"
                );
            }
        }
    }
    changed
}

/// A case drawing `blob.nii` (see [`blob_and_tube`]) with the hot table at
/// half opacity, 48² from [`PERSP`].
pub fn blob_case_text() -> String {
    G::new(48, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(2, "classify.lut1d", "in = 1", "tf = \"hot\", window_center = 0.5, window_width = 1.0, opacity = 0.5")
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "composite.front_to_back", "in = 3", "")
        .text
}
