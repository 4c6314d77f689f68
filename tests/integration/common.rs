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

/// Graph text builder: a scene and a camera looking at the origin, then
/// nodes as (id, kind, inputs, params) TOML fragments.
pub struct G {
    pub text: String,
}

impl G {
    /// `extra_scene`: more `[scene]` lines (e.g. `opacity_unit = 1.0`).
    pub fn new(size: u32, projection: &str, eye: [f32; 3], up: [f32; 3], extra_scene: &str) -> G {
        G {
            text: format!(
                "[scene]\nsize = [{size}, {size}]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"mm\"\n{extra_scene}\n\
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
