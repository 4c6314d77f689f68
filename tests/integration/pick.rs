//! Picking (`reference::pick`, what a double-click in the viewer does):
//! the point a pixel's ray makes its colour at, against closed forms — the
//! top of a ball, the cut face a clip plane leaves, the maximum a MIP keeps
//! — and nothing where the pixel shows nothing.

use crate::common;
use common::*;
use glam::Vec3;
use volgraph::phantom::Phantom;

/// Opaque above 0.5: a solid surface wherever the value is 1.
const SOLID: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 0.8, 0.6, 0.4, 1.0], [1.0, 0.8, 0.6, 0.4, 1.0]], window_center = 0.5, window_width = 1.0";
/// 32 px over 32 mm, seen from above: pixel (16, 16)'s ray runs down x = 0.5, y = −0.5.
const TOP: [f32; 3] = [0.0, 0.0, 60.0];
const UPY: [f32; 3] = [0.0, 1.0, 0.0];
const CENTRE: [u32; 2] = [16, 16];

/// A ball of value 1 and radius 10 mm (32³ at 1 mm) in `dir`.
fn ball(dir: &std::path::Path) {
    let mut p = Phantom::centred([32, 32, 32], [1.0; 3]);
    p.fill(|w, _| if w.length() < 10.0 { 1.0 } else { 0.0 });
    p.write_nifti(&dir.join("ball.nii")).unwrap();
}

/// The point `pixel` picks in `g`, or none; the test is skipped (None, None)
/// where no GPU adapter prepares the graph.
fn pick(g: &volgraph::graph::SceneGraph, pixel: [u32; 2]) -> Option<Option<Vec3>> {
    let mut r = renderer()?;
    let reg = registry();
    let p = r.prepare(g, &reg).unwrap_or_else(|e| panic!("prepare: {e}"));
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    Some(volgraph::reference::pick(g, &reg, p.plan(), &vols, g.scene.size, pixel).unwrap_or_else(|e| panic!("pick: {e}")))
}

#[test]
fn picks_the_top_of_a_ball_and_the_cut_face_a_clip_plane_leaves() {
    let dir = tempfile::tempdir().unwrap();
    ball(dir.path());
    let whole = G::new(32, "orthographic", TOP, UPY, "")
        .node(1, "volume", "", "file = \"ball.nii\"")
        .node(2, "classify.lut1d", "in = 1", SOLID)
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "composite.front_to_back", "in = 3", "");
    let Some(top) = pick(&graph_in(dir.path(), "whole.toml", &whole.text), CENTRE) else { return };
    let top = top.expect("the ball is under the centre pixel");
    let expected = (100.0f32 - 0.5).sqrt();
    assert!((top.z - expected).abs() < 1.0 && (top.x - 0.5).abs() < 1e-3, "picked {top:?}, the ball's top is at z = {expected}");
    // The plane removes z > 3: the ray passes the ball's cap and meets the cut face.
    let clipped = G::new(32, "orthographic", TOP, UPY, "")
        .node(1, "volume", "", "file = \"ball.nii\"")
        .node(9, "control.plane", "", "normal = [0.0, 0.0, 1.0], point = [0.0, 0.0, 3.0]")
        .node(5, "clip.plane", "in = 1, plane = 9", "")
        .node(2, "classify.lut1d", "in = 5", SOLID)
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "composite.front_to_back", "in = 3", "");
    let cut = pick(&graph_in(dir.path(), "clipped.toml", &clipped.text), CENTRE).flatten().expect("the cut face shows");
    assert!(cut.z <= 3.0 && cut.z > 2.4, "picked {cut:?}: the cut face is z = 3 (samples 0.5 mm apart)");
    // Off the ball: the pixel shows the background, and nothing is picked.
    assert_eq!(pick(&graph_in(dir.path(), "whole.toml", &whole.text), [0, 0]).flatten(), None, "a corner pixel shows nothing");
    assert_eq!(pick(&graph_in(dir.path(), "whole.toml", &whole.text), [32, 5]).flatten(), None, "outside the image");
}

#[test]
fn a_mip_picks_the_brightest_sample_along_the_ray() {
    let dir = tempfile::tempdir().unwrap();
    blob_and_tube(dir.path());
    // Opacity = value through the window (never saturated: the blob peaks below 1.1).
    let mip = G::new(32, "orthographic", TOP, UPY, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(
            2,
            "classify.lut1d",
            "in = 1",
            "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0]], window_center = 0.5, window_width = 1.2",
        )
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "composite.mip", "in = 3", "");
    let Some(p) = pick(&graph_in(dir.path(), "mip.toml", &mip.text), CENTRE) else { return };
    let p = p.expect("the blob is under the centre pixel");
    // The blob falls off with the distance from the centre: along this ray it
    // peaks where the ray passes closest, z = 0 (samples 0.5 mm apart).
    assert!(p.z.abs() <= 0.5 && (p.x - 0.5).abs() < 1e-3 && (p.y + 0.5).abs() < 1e-3, "picked {p:?}");
}
