//! The AVM / neurosurgery node library (issue 4): every kind rendered on the
//! GPU and compared with the CPU reference, plus analytic checks — a clip
//! plane removes exactly its half-space, the cut face is lit with the plane
//! normal, the focus leaves its sphere unchanged and attenuates outside by the
//! falloff, opacity_color takes alpha from A and colour from B.

use crate::common;
use common::*;
use volgraph::phantom::Phantom;

fn blob(dir: &std::path::Path) {
    blob_and_tube(dir);
    // A mask: the half-space y > 0 of the blob grid.
    let mut m = Phantom::centred([16, 16, 16], [2.0; 3]);
    m.fill(|w, _| if w.y > 0.0 { 1.0 } else { 0.0 });
    m.write_nifti(&dir.join("mask.nii")).unwrap();
}

fn compare(name: &str, g: &volgraph::graph::SceneGraph) {
    let mut r = match renderer() {
        Some(r) => r,
        None => return,
    };
    let reg = registry();
    let (gpu, cpu) = gpu_and_reference(&mut r, g, &reg);
    keep(&gpu, &format!("avm_{name}_gpu.png"));
    keep(&cpu, &format!("avm_{name}_cpu.png"));
    let d = max_diff(&gpu, &cpu);
    assert!(d <= 2, "{name}: GPU and CPU reference differ by {d}/255");
    let lit = gpu.pixels().filter(|p| p.0[0] > 8 || p.0[1] > 8 || p.0[2] > 8).count();
    assert!(lit > 40, "{name}: the image is nearly blank ({lit} lit pixels)");
}

fn blob_chain(g: G, classify_inputs: &str) -> G {
    let _ = classify_inputs;
    g.node(1, "volume", "", "file = \"blob.nii\"")
}

#[test]
fn clip_plane_box_and_sphere_match_reference() {
    let dir = tempfile::tempdir().unwrap();
    blob(dir.path());
    let cases = [
        ("plane", "clip.plane", "in = 1, plane = 20", "offset = 2.0"),
        ("plane_flipped", "clip.plane", "in = 1, plane = 20", "offset = -3.0, flip = true"),
        ("box_inside", "clip.box", "in = 1", "center = [2.0, 0.0, 0.0], size = [14.0, 30.0, 18.0], rotate = [0.0, 0.0, 30.0]"),
        ("box_outside", "clip.box", "in = 1", "center = [4.0, -4.0, 4.0], size = [12.0, 12.0, 12.0], keep = \"outside\""),
        ("sphere_inside", "clip.sphere", "in = 1", "center = [2.0, -1.0, 3.0], radius = 9.0, keep = \"inside\""),
        ("sphere_outside", "clip.sphere", "in = 1", "center = [4.0, -4.0, 6.0], radius = 7.0"),
    ];
    for (name, kind, inputs, params) in cases {
        let g = blob_chain(G::new(48, "perspective", PERSP, UPZ, ""), "")
            .node(20, "control.plane", "", "normal = [1.0, -0.5, 0.3], point = [0.0, 0.0, 0.0]")
            .node(2, kind, inputs, params)
            .node(3, "classify.lut1d", "in = 2", "tf = \"hot\", window_center = 0.4, window_width = 0.8")
            .node(4, "shade.phong", "in = 3", "")
            .node(5, "combine.linear", "in = [4]", "")
            .node(6, "composite.front_to_back", "in = 5", "");
        let g = graph_in(dir.path(), "g.toml", &g.text);
        compare(name, &g);
    }
}

/// Orthographic view along −z of a plane x = 3 (master plane at x = 1, offset
/// 2): every pixel whose world x exceeds 3 is background, every pixel of the
/// blob left of it is not; seen face-on (from +x), the cut face is lit as a
/// surface facing the viewer: ambient + diffuse + specular of a headlight.
#[test]
fn clip_plane_removes_exactly_its_half_space_and_lights_the_cut_face() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut p = Phantom::centred([32, 32, 32], [1.0; 3]);
    p.fill(|w, _| if w.length() < 14.0 { 0.8 } else { 0.0 });
    p.write_nifti(&dir.path().join("ball.nii")).unwrap();
    let make = |eye: [f32; 3], up: [f32; 3]| {
        G::new(32, "orthographic", eye, up, "")
            .node(1, "volume", "", "file = \"ball.nii\"")
            .node(20, "control.plane", "", "normal = [1.0, 0.0, 0.0], point = [1.0, 0.0, 0.0]")
            .node(2, "clip.plane", "in = 1, plane = 20", "offset = 2.0")
            .node(3, "classify.lut1d", "in = 2", "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 0.6, 0.4, 0.2, 1.0], [1.0, 0.6, 0.4, 0.2, 1.0]], window_center = 0.5, window_width = 1.0")
            .node(4, "shade.phong", "in = 3", "ambient = 0.2, diffuse = 0.6, specular = 0.1, shininess = 10.0")
            .node(5, "combine.linear", "in = [4]", "")
            .node(6, "composite.front_to_back", "in = 5", "")
    };
    // From above: 1 pixel = 1 mm, pixel column c covers world x in [c - 16, c - 15].
    let g = graph_in(dir.path(), "top.toml", &make([0.0, 0.0, 60.0], [0.0, 1.0, 0.0]).text);
    let prep = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&prep, &g, [32, 32]).unwrap();
    keep(&img, "avm_clip_halfspace.png");
    for row in 0..32u32 {
        for col in 0..32u32 {
            let x = col as f32 - 15.5; // pixel centre, world x
            let y = 15.5 - row as f32;
            let lit = img.get_pixel(col, row).0[..3].iter().any(|c| *c > 0);
            if x > 3.0 {
                assert!(!lit, "pixel ({col}, {row}) at x = {x} lies beyond the plane but is drawn");
            } else if x < 2.0 && (x * x + y * y).sqrt() < 12.0 {
                assert!(lit, "pixel ({col}, {row}) at x = {x} is inside the ball and before the plane but empty");
            }
        }
    }
    // Face-on from +x: the first sample is on the cut face; normal = +x = towards the eye.
    let g = graph_in(dir.path(), "side.toml", &make([60.0, 0.0, 0.0], [0.0, 0.0, 1.0]).text);
    let prep = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&prep, &g, [32, 32]).unwrap();
    keep(&img, "avm_clip_cut_face.png");
    let want = [0.6f32, 0.4, 0.2].map(|c| ((c * (0.2 + 0.6) + 0.1).min(1.0) * 255.0).round() as i32);
    let got = img.get_pixel(16, 16).0;
    for ch in 0..3 {
        assert!((got[ch] as i32 - want[ch]).abs() <= 2, "cut face colour {got:?}, expected {want:?} (lit with the plane normal)");
    }
}

/// `clip.sphere`, seen from above (orthographic, 1 pixel = 1 mm) on a solid
/// ball of radius 14: keeping the inside of a radius-9 sphere leaves exactly
/// its disc; keeping the outside of a radius-6 sphere about (0, 0, 10) cuts a
/// bowl through the top, whose floor (z = 4, the sphere's bottom) faces the
/// eye and is lit with the sphere's inward normal like a surface facing the
/// viewer: ambient + diffuse + specular of a headlight.
#[test]
fn clip_sphere_keeps_exactly_its_ball_and_lights_the_bowl_it_cuts() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut p = Phantom::centred([32, 32, 32], [1.0; 3]);
    p.fill(|w, _| if w.length() < 14.0 { 0.8 } else { 0.0 });
    p.write_nifti(&dir.path().join("ball.nii")).unwrap();
    let make = |clip: &str| {
        G::new(32, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], "")
            .node(1, "volume", "", "file = \"ball.nii\"")
            .node(2, "clip.sphere", "in = 1", clip)
            .node(3, "classify.lut1d", "in = 2", "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 0.6, 0.4, 0.2, 1.0], [1.0, 0.6, 0.4, 0.2, 1.0]], window_center = 0.5, window_width = 1.0")
            .node(4, "shade.phong", "in = 3", "ambient = 0.2, diffuse = 0.6, specular = 0.1, shininess = 10.0")
            .node(5, "combine.linear", "in = [4]", "")
            .node(6, "composite.front_to_back", "in = 5", "")
    };
    let g = graph_in(dir.path(), "inside.toml", &make("center = [0.0, 0.0, 0.0], radius = 9.0, keep = \"inside\"").text);
    let prep = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&prep, &g, [32, 32]).unwrap();
    keep(&img, "avm_clip_sphere_inside.png");
    for row in 0..32u32 {
        for col in 0..32u32 {
            let (x, y) = (col as f32 - 15.5, 15.5 - row as f32);
            let lit = img.get_pixel(col, row).0[..3].iter().any(|c| *c > 0);
            let rho = (x * x + y * y).sqrt();
            if rho > 9.5 {
                assert!(!lit, "pixel ({col}, {row}), {rho:.2} mm from the axis, lies outside the kept sphere but is drawn");
            } else if rho < 8.5 {
                assert!(lit, "pixel ({col}, {row}), {rho:.2} mm from the axis, lies inside the kept sphere but is empty");
            }
        }
    }
    let g = graph_in(dir.path(), "outside.toml", &make("center = [0.0, 0.0, 10.0], radius = 6.0").text);
    let prep = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&prep, &g, [32, 32]).unwrap();
    keep(&img, "avm_clip_sphere_bowl.png");
    let want = [0.6f32, 0.4, 0.2].map(|c| ((c * (0.2 + 0.6) + 0.1).min(1.0) * 255.0).round() as i32);
    for (col, row) in [(15, 15), (16, 16), (15, 16), (16, 15)] {
        let got = img.get_pixel(col, row).0;
        for ch in 0..3 {
            assert!(
                (got[ch] as i32 - want[ch]).abs() <= 2,
                "bowl floor colour {got:?}, expected {want:?} (lit with the inward sphere normal)"
            );
        }
    }
    // Outside the cut-out's rim (radius √(6² − (14 − 10)²) ≈ 4.5 mm at the ball's top) the ball is intact:
    // its top faces the eye too, so a pixel 8 mm out is lit but not cut (the same colour within shading).
    let rim = img.get_pixel(15 + 8, 15).0;
    assert!(rim[0] > 0, "the ball outside the cut-out is missing: {rim:?}");
}

/// A master plane with per-volume offsets: both volumes are cut parallel to
/// it, each at its own offset, and moving the master moves both (no rebuild).
#[test]
fn master_plane_cuts_every_volume_at_its_offset() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut slab = Phantom::centred([32, 32, 4], [1.0; 3]);
    slab.fill(|_, _| 1.0);
    slab.write_nifti(&dir.path().join("a.nii")).unwrap();
    let mut b = Phantom::new([16, 16, 2], [2.0, 2.0, 2.0], [-15.0, -15.0, 6.0]);
    b.fill(|_, _| 1.0);
    b.write_nifti(&dir.path().join("b.nii")).unwrap();
    let text = G::new(32, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], "")
        .node(1, "volume", "", "file = \"a.nii\"")
        .node(11, "volume", "", "file = \"b.nii\"")
        .node(20, "control.plane", "", "normal = [1.0, 0.0, 0.0], point = [0.0, 0.0, 0.0]")
        .node(2, "clip.plane", "in = 1, plane = 20", "offset = -6.0")
        .node(12, "clip.plane", "in = 11, plane = 20", "offset = 5.0")
        .node(3, "classify.lut1d", "in = 2", "tf = [[0.0, 0.0, 1.0, 0.0, 1.0], [1.0, 0.0, 1.0, 0.0, 1.0]]")
        .node(13, "classify.lut1d", "in = 12", "tf = [[0.0, 1.0, 0.0, 0.0, 1.0], [1.0, 1.0, 0.0, 0.0, 1.0]]")
        .node(5, "combine.max", "in = [3, 13]", "")
        .node(6, "composite.mip", "in = 5", "")
        .text;
    let mut g = graph_in(dir.path(), "g.toml", &text);
    let mut prepared = None;
    let check = |img: &image::RgbaImage, master_x: f32| {
        for col in 0..32u32 {
            let x = col as f32 - 15.5;
            let px = img.get_pixel(col, 16).0;
            // Red (volume B) reaches to master + 5, green (A) to master - 6.
            assert_eq!(px[0] > 128, x < master_x + 5.0, "column {col} (x = {x}): red {px:?}, master at {master_x}");
            assert_eq!(px[1] > 128, x < master_x - 6.0, "column {col} (x = {x}): green {px:?}, master at {master_x}");
        }
    };
    r.sync(&mut prepared, &g, &reg).unwrap();
    let img = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
    keep(&img, "avm_master_plane.png");
    check(&img, 0.0);
    let builds = r.pipeline_builds();
    g.node_mut(20).unwrap().params.insert(
        "point".into(),
        volgraph::value::Value::List(vec![
            volgraph::value::Value::Float(4.0),
            volgraph::value::Value::Float(0.0),
            volgraph::value::Value::Float(0.0),
        ]),
    );
    r.sync(&mut prepared, &g, &reg).unwrap();
    let img = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
    check(&img, 4.0);
    assert_eq!(r.pipeline_builds(), builds, "moving the master plane rebuilt a pipeline");
}

#[test]
fn masked_classify_focus_and_combines_match_reference() {
    let dir = tempfile::tempdir().unwrap();
    blob(dir.path());
    let masked = G::new(48, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(7, "volume", "", "file = \"mask.nii\", interpolation = \"nearest\"")
        .node(
            3,
            "classify.masked",
            "in = 1, mask = 7",
            "tf_inside = \"hot\", tf_outside = \"winter\", window_center = 0.4, window_width = 0.8, opacity_outside = 0.5",
        )
        .node(4, "shade.phong", "in = 3", "")
        .node(5, "combine.linear", "in = [4]", "")
        .node(6, "composite.front_to_back", "in = 5", "");
    compare("masked", &graph_in(dir.path(), "masked.toml", &masked.text));
    for falloff in ["linear", "smoothstep", "gaussian"] {
        let g = G::new(48, "perspective", PERSP, UPZ, "")
            .node(1, "volume", "", "file = \"blob.nii\"")
            .node(30, "control.point", "", "pos = [5.0, -4.0, 3.0]")
            .node(3, "classify.lut1d", "in = 1", "tf = \"hot\", window_center = 0.4, window_width = 0.8")
            .node(4, "shade.phong", "in = 3", "")
            .node(
                8,
                "modulate.focus",
                "in = 4, focus = 30",
                &format!("radius = 5.0, width = 6.0, falloff = \"{falloff}\", min_opacity = 0.1, min_saturation = 0.2"),
            )
            .node(5, "combine.linear", "in = [8]", "")
            .node(6, "composite.front_to_back", "in = 5", "");
        compare(&format!("focus_{falloff}"), &graph_in(dir.path(), "focus.toml", &g.text));
    }
    for (name, combine, params) in [
        ("opacity_color", "combine.opacity_color", ""),
        ("opacity_color_follow", "combine.opacity_color", "follow_color_opacity = true, color_weight = 0.8"),
        ("threshold_override", "combine.threshold_override", "level = 0.3"),
    ] {
        let g = G::new(48, "perspective", PERSP, UPZ, "")
            .node(1, "volume", "", "file = \"blob.nii\"")
            .node(11, "volume", "", "file = \"tube.nii\"")
            .node(3, "classify.lut1d", "in = 1", "tf = \"gray\", window_center = 0.4, window_width = 0.8")
            .node(4, "shade.phong", "in = 3", "")
            .node(13, "classify.lut1d", "in = 11", "tf = \"red\", window_center = 0.5, window_width = 1.0")
            .node(5, combine, "in = [4, 13]", params)
            .node(6, "composite.front_to_back", "in = 5", "");
        compare(name, &graph_in(dir.path(), "combine.toml", &g.text));
    }
    // 2D transfer function: boundaries (high gradient) orange, interiors faint blue.
    let g = G::new(48, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(3, "classify.lut2d", "in = 1", "tf = [[0.2, 1.0, 0.0, 0.25, 0.2, 0.4, 1.0, 0.05], [0.2, 1.0, 0.25, 1.0, 1.0, 0.6, 0.1, 0.7]], window_center = 0.5, window_width = 1.0, gradient_max = 0.15")
        .node(4, "shade.phong", "in = 3", "")
        .node(5, "combine.linear", "in = [4]", "")
        .node(6, "composite.front_to_back", "in = 5", "");
    compare("lut2d", &graph_in(dir.path(), "lut2d.toml", &g.text));
    let g = G::new(48, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(11, "volume", "", "file = \"tube.nii\"")
        .node(3, "classify.lut1d", "in = 1", "tf = \"gray\", window_center = 0.4, window_width = 0.8, opacity = 0.2")
        .node(13, "classify.lut1d", "in = 11", "tf = \"red\", window_center = 0.5, window_width = 1.0")
        .node(14, "shade.phong", "in = 13", "")
        .node(5, "combine.max", "in = [3, 14]", "")
        .node(6, "composite.first_hit", "in = 5", "threshold = 0.5");
    compare("first_hit", &graph_in(dir.path(), "first_hit.toml", &g.text));
}

/// The focus sphere leaves samples inside it unchanged and attenuates
/// outside by the falloff: a one-voxel slab seen face-on through a MIP, so
/// each pixel is one sample at a known distance from the focus.
#[test]
fn focus_attenuates_by_its_falloff_outside_the_sphere() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut slab = Phantom::centred([32, 32, 1], [1.0; 3]);
    slab.fill(|_, _| 0.75);
    slab.write_nifti(&dir.path().join("slab.nii")).unwrap();
    for (falloff, fo) in [("linear", 0usize), ("smoothstep", 1), ("gaussian", 2)] {
        let text = G::new(32, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], "")
            .node(1, "volume", "", "file = \"slab.nii\"")
            .node(30, "control.point", "", "pos = [0.0, 0.0, 0.0]")
            .node(3, "classify.lut1d", "in = 1", "tf = \"gray_opaque\", window_center = 0.5, window_width = 1.0")
            .node(
                8,
                "modulate.focus",
                "in = 3, focus = 30",
                &format!("radius = 6.0, width = 8.0, falloff = \"{falloff}\", min_opacity = 0.2"),
            )
            .node(5, "combine.max", "in = [8]", "")
            .node(6, "composite.mip", "in = 5", "")
            .text;
        let g = graph_in(dir.path(), "g.toml", &text);
        let prep = r.prepare(&g, &reg).unwrap();
        let img = r.render_image(&prep, &g, [32, 32]).unwrap();
        keep(&img, &format!("avm_focus_{falloff}_slab.png"));
        let mut worst = 0i32;
        for row in 0..32u32 {
            for col in 0..32u32 {
                let (x, y) = (col as f32 - 15.5, 15.5 - row as f32);
                let d = ((x * x + y * y).sqrt() - 6.0).max(0.0) / 8.0;
                let f = match fo {
                    0 => (1.0 - d).clamp(0.0, 1.0),
                    1 => {
                        let t = d.clamp(0.0, 1.0);
                        1.0 - t * t * (3.0 - 2.0 * t)
                    }
                    _ => (-0.5 * d * d).exp(),
                };
                let alpha = 0.2 + 0.8 * f;
                let want = (0.75 * alpha * 255.0).round() as i32; // premultiplied grey 0.75
                worst = worst.max((img.get_pixel(col, row).0[0] as i32 - want).abs());
            }
        }
        assert!(worst <= 2, "{falloff}: differs from the closed-form falloff by {worst}/255");
    }
}

/// opacity_color: alpha from A (a constant slab), colour from B (red): the
/// pixel is red with A's accumulated opacity, 1 − (1 − α)ⁿ.
#[test]
fn opacity_color_takes_alpha_from_a_and_colour_from_b() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut a = Phantom::centred([8, 8, 10], [1.0; 3]);
    a.fill(|_, _| 1.0);
    a.write_nifti(&dir.path().join("a.nii")).unwrap();
    a.write_nifti(&dir.path().join("b.nii")).unwrap();
    let text = G::new(8, "orthographic", [0.0, 0.0, 50.0], [0.0, 1.0, 0.0], "opacity_unit = 1.0")
        .node(1, "volume", "", "file = \"a.nii\"")
        .node(11, "volume", "", "file = \"b.nii\"")
        .node(3, "classify.lut1d", "in = 1", "tf = [[0.0, 1.0, 1.0, 1.0, 0.2], [1.0, 1.0, 1.0, 1.0, 0.2]]")
        .node(13, "classify.lut1d", "in = 11", "tf = [[0.0, 1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0, 0.0]]")
        .node(5, "combine.opacity_color", "in = [3, 13]", "")
        .node(6, "composite.front_to_back", "in = 5", "ert = 1.0")
        .text
        .replace("step = 0.5", "step = 1.0")
        .replace("ortho_height = 32.0", "ortho_height = 6.0");
    let g = graph_in(dir.path(), "g.toml", &text);
    let prep = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&prep, &g, [8, 8]).unwrap();
    let want = ((1.0 - 0.8f32.powi(10)) * 255.0).round() as i32;
    for px in img.pixels() {
        assert!(
            (px.0[0] as i32 - want).abs() <= 1 && px.0[1] == 0 && px.0[2] == 0,
            "pixel {:?}, expected red {want} with no green/blue",
            px.0
        );
    }
}

/// A new modality is a preset file plus a graph: no rebuild. The folder also
/// carries a new node kind; `volgraph render --nodes DIR` uses both.
#[test]
fn a_new_modality_is_a_preset_file_and_a_graph() {
    if renderer().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let nodes = dir.path().join("mynodes");
    std::fs::create_dir_all(nodes.join("modalities")).unwrap();
    std::fs::create_dir_all(nodes.join("colormaps")).unwrap();
    std::fs::create_dir_all(nodes.join("classify")).unwrap();
    std::fs::write(
        nodes.join("colormaps/lime.toml"),
        "name = \"lime\"\ndoc = \"Lime.\"\npoints = [[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 0.2, 1.0, 0.0, 1.0]]\n",
    )
    .unwrap();
    std::fs::write(
        nodes.join("modalities/spect.toml"),
        "name = \"spect\"\ndoc = \"SPECT perfusion (counts).\"\nunits = \"counts\"\nwindow = [0.5, 1.0]\ntf = \"lime\"\n",
    )
    .unwrap();
    std::fs::write(
        nodes.join("classify/ramp.toml"),
        "kind = \"classify.ramp\"\nstage = \"classify\"\ndoc = \"Opacity = value × gain, in a fixed colour.\"\nbody = \"ramp.wgsl\"\n[params.gain]\ntype = \"f32\"\ndefault = 1.0\ndoc = \"Gain.\"\n",
    )
    .unwrap();
    std::fs::write(
        nodes.join("classify/ramp.wgsl"),
        "fn classify(s: Sample, p: Params) -> vec4f { return vec4f(0.2, 0.4, 1.0, clamp(s.value * p.gain, 0.0, 1.0)); }\n",
    )
    .unwrap();
    blob(dir.path());
    let text = G::new(48, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\", modality = \"spect\"")
        .node(3, "classify.lut1d", "in = 1", "tf = \"spect\", window_center = 0.5, window_width = 1.0")
        .node(5, "combine.linear", "in = [3]", "")
        .node(6, "composite.front_to_back", "in = 5", "")
        .text;
    std::fs::write(dir.path().join("spect.toml"), &text).unwrap();
    let png = dir.path().join("spect.png");
    let run = |args: &[&str]| std::process::Command::new(env!("CARGO_BIN_EXE_volgraph")).args(args).output().unwrap();
    // Without the folder the preset is unknown …
    let out = run(&["check", dir.path().join("spect.toml").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("spect"));
    // … with it, the graph renders in the preset's colours.
    let out =
        run(&["--nodes", nodes.to_str().unwrap(), "render", dir.path().join("spect.toml").to_str().unwrap(), "-o", png.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&png).unwrap().to_rgba8();
    let lit: Vec<_> = img.pixels().filter(|p| p.0[1] > 20).collect();
    assert!(lit.len() > 100, "nothing drawn");
    assert!(lit.iter().all(|p| p.0[1] >= p.0[0] && p.0[2] == 0), "not the preset's lime colour map");
    // The new kind from the same folder works too.
    let ramp = text
        .replace("kind = \"classify.lut1d\"", "kind = \"classify.ramp\"")
        .replace("tf = \"spect\", window_center = 0.5, window_width = 1.0", "gain = 2.0");
    std::fs::write(dir.path().join("ramp.toml"), &ramp).unwrap();
    let out =
        run(&["--nodes", nodes.to_str().unwrap(), "render", dir.path().join("ramp.toml").to_str().unwrap(), "-o", png.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&png).unwrap().to_rgba8();
    assert!(img.pixels().filter(|p| p.0[2] > 60 && p.0[2] > p.0[0]).count() > 100, "the user kind's blue is missing");
}

/// shade.phong's gradient source is a parameter: precomputed gradients match
/// the reference too, and switching builds no pipeline.
#[test]
fn precomputed_gradients_match_reference_and_switch_without_rebuild() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob(dir.path());
    let text = G::new(48, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(3, "classify.lut1d", "in = 1", "tf = \"hot\", window_center = 0.4, window_width = 0.8")
        .node(4, "shade.phong", "in = 3", "gradient = \"precomputed\", specular = 0.6")
        .node(5, "combine.linear", "in = [4]", "")
        .node(6, "composite.front_to_back", "in = 5", "")
        .text;
    let mut g = graph_in(dir.path(), "g.toml", &text);
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "avm_gradient_precomputed_gpu.png");
    let d = max_diff(&gpu, &cpu);
    assert!(d <= 2, "precomputed gradients: GPU and CPU reference differ by {d}/255");
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let pre = r.render_image(prepared.as_ref().unwrap(), &g, [48, 48]).unwrap();
    assert_eq!(prepared.as_ref().unwrap().precomputed_gradients(), &[true], "precomputed gradients are not bound");
    g.node_mut(4).unwrap().params.insert("gradient".into(), volgraph::value::Value::Str("central".into()));
    r.sync(&mut prepared, &g, &reg).unwrap();
    let central = r.render_image(prepared.as_ref().unwrap(), &g, [48, 48]).unwrap();
    assert_eq!(r.pipeline_builds(), builds, "switching the gradient source rebuilt a pipeline");
    // Interpolated central differences at the voxel centres equal central
    // differences of the trilinear field (away from the clamped border), so
    // the two sources agree; the texture is bound only while asked for.
    let d = max_diff(&pre, &central);
    assert!(d <= 2, "precomputed and central gradients differ by {d}/255");
    assert_eq!(prepared.as_ref().unwrap().precomputed_gradients(), &[false], "the gradient texture is still bound");
}

/// The parameter sweep of the AVM case: moving the master plane, the focus
/// centre and a TF point each changes the image, with zero pipeline builds;
/// adding a clip node changes the structure hash and removing it restores
/// the old one (a cache hit).
#[test]
fn avm_case_parameter_sweep_and_structure_edits() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    use volgraph::value::Value;
    let f3 = |x: f64, y: f64, z: f64| Value::List(vec![Value::Float(x), Value::Float(y), Value::Float(z)]);
    let mut g = volgraph::graph::file::load(std::path::Path::new("graphs/avm_case.toml")).unwrap();
    g.scene.size = [40, 40];
    g.scene.step = 1.5;
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let mut last = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    let edits: Vec<(u32, &str, Value)> = vec![
        (5, "point", f3(20.0, -25.0, 28.0)),
        (6, "pos", f3(-30.0, 10.0, 20.0)),
        (
            21,
            "tf",
            Value::List(vec![
                Value::List([0.0, 0.0, 0.3, 0.0, 0.0].map(Value::Float).to_vec()),
                Value::List([1.0, 0.2, 1.0, 0.2, 1.0].map(Value::Float).to_vec()),
            ]),
        ),
    ];
    for (id, name, v) in edits {
        g.node_mut(id).unwrap().params.insert(name.into(), v);
        r.sync(&mut prepared, &g, &reg).unwrap();
        let img = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
        assert!(img != last, "editing {id}.{name} changed nothing");
        last = img;
    }
    assert_eq!(r.pipeline_builds(), builds, "parameter edits built pipelines");
    let hash = prepared.as_ref().unwrap().structure_hash().to_string();
    // Add a clip box to the veins' chain (between clip.plane 30 and classify 31).
    let mut edited = g.clone();
    let _ = edited.add_node(volgraph::graph::Node {
        id: 60,
        kind: "clip.box".into(),
        label: None,
        params: Default::default(),
        spans: Default::default(),
    });
    edited.disconnect(31, "in");
    edited.connect(30, 60, "in");
    edited.connect(60, 31, "in");
    r.sync(&mut prepared, &edited, &reg).unwrap();
    assert_ne!(prepared.as_ref().unwrap().structure_hash(), hash);
    assert_eq!(r.pipeline_builds(), builds + 1);
    r.sync(&mut prepared, &g, &reg).unwrap();
    assert_eq!(prepared.as_ref().unwrap().structure_hash(), hash, "removing the clip restores the hash");
    assert_eq!(r.pipeline_builds(), builds + 1, "and hits the pipeline cache");
}
