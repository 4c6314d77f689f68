//! Segmented multi-volume rendering (Beyer §5.1, §5.4) and smooth
//! boundaries (§5.5, eq. 1): `classify.objects` and
//! `classify.smooth_boundaries` against the CPU oracle (every mode, clip
//! boxes, visibility, blending objects, a label ≥ 256, two-level MIP) and
//! against analytic expectations; typed errors for bad object lists.

use crate::common;
use common::*;
use std::path::Path;
use volgraph::diag::Code;
use volgraph::phantom::Phantom;

const N: usize = 40;

/// 40³ voxels of 1 mm centred on the origin: voxel centres at −19.5 + i,
/// which are the pixel centres of a 40² orthographic image 40 mm high.
fn grid() -> Phantom {
    Phantom::centred([N; 3], [1.0; 3])
}

/// Labels: 1 a sphere at (−9, 0, 0) r 7, 40000 a sphere at (9, 0, 0) r 7,
/// 7 a slab below them, 3 a cube at the top; 0 elsewhere. `a`: a smooth
/// blob pattern; `b`: a ramp with a ripple (varies along every axis).
fn write_scene(dir: &Path) {
    let mut labels = grid();
    labels.fill(|p, _| {
        if (p - glam::DVec3::new(-9.0, 0.0, 0.0)).length() < 7.0 {
            1.0
        } else if (p - glam::DVec3::new(9.0, 0.0, 0.0)).length() < 7.0 {
            40000.0
        } else if p.y < -10.0 && p.y > -16.0 && p.x.abs() < 15.0 && p.z.abs() < 12.0 {
            7.0
        } else if p.y > 10.0 && p.y < 17.0 && p.x.abs() < 6.0 && p.z.abs() < 6.0 {
            3.0
        } else {
            0.0
        }
    });
    labels.write_nifti(&dir.join("labels.nii")).unwrap();
    let mut a = grid();
    a.fill(|p, _| {
        let blob = |c: glam::DVec3, s: f64| (-(p - c).length_squared() / (2.0 * s * s)).exp();
        (0.9 * blob(glam::DVec3::new(-9.0, 0.0, 0.0), 4.0) + 0.6 * blob(glam::DVec3::new(0.0, -13.0, 2.0), 6.0) + 0.1) as f32
    });
    a.write_nifti(&dir.join("a.nii")).unwrap();
    let mut b = grid();
    b.fill(|p, _| (0.5 + 0.012 * p.x + 0.2 * (0.35 * p.z).sin() * (0.25 * p.y).cos()) as f32);
    b.write_nifti(&dir.join("b.nii")).unwrap();
}

/// A graph: labels (1) → objects node 4 with data volumes a (2) and b (3).
fn graph(kind: &str, objects: &str, eye: [f32; 3], up: [f32; 3], extra: &str) -> String {
    format!(
        "[scene]\nsize = [40, 40]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 1.0\nstep_unit = \"mm\"\njitter = false\n\
         [camera]\nprojection = \"orthographic\"\neye = {eye:?}\ntarget = [0.0, 0.0, 0.0]\nup = {up:?}\northo_height = 40.0\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"labels.nii\" }}\n\
         [[node]]\nid = 2\nkind = \"volume\"\nparams = {{ file = \"a.nii\" }}\n\
         [[node]]\nid = 3\nkind = \"volume\"\nparams = {{ file = \"b.nii\" }}\n\
         [[node]]\nid = 4\nkind = \"{kind}\"\ninputs = {{ in = 1, volume0 = 2, volume1 = 3 }}\n\
         [node.params]\n{extra}objects = [\n{objects}\n]\n\
         [[node]]\nid = 5\nkind = \"combine.linear\"\ninputs = {{ in = [4] }}\n\
         [[node]]\nid = 9\nkind = \"composite.front_to_back\"\ninputs = {{ in = 5 }}\n"
    )
}

const FRONT: ([f32; 3], [f32; 3]) = ([0.0, 0.0, 80.0], [0.0, 1.0, 0.0]);
const SIDE: ([f32; 3], [f32; 3]) = ([70.0, 30.0, 40.0], [0.0, 0.0, 1.0]);

/// Every mode at once: shaded (with a clip box), MIP (label 40000), iso,
/// a blending object, a visible background.
const ALL_MODES: &str = r#"  { name = "blob", labels = [1], volume = 0, tf = "hot", window_center = 0.5, window_width = 1.0, mode = "shaded", clip_min = [-30.0, -30.0, -3.0], clip_max = [30.0, 30.0, 30.0] },
  { name = "vessel", labels = [40000], volume = 1, tf = "gray_opaque", window_center = 0.5, window_width = 0.6, mode = "mip" },
  { name = "slab", labels = [7], blend = [ { volume = 0, tf = "red", weight = 1.0 }, { volume = 1, tf = "green", window_center = 0.5, window_width = 0.5, weight = 0.5 } ], opacity = 0.8 },
  { name = "cube", labels = [[2, 3]], volume = 1, tf = "winter", mode = "iso", iso = 0.55 },
  { background = true, volume = 0, tf = [[0.0, 0.2, 0.2, 0.3, 0.0], [1.0, 0.4, 0.4, 0.6, 0.05]] },"#;

#[test]
fn every_mode_matches_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path());
    for (i, (eye, up)) in [FRONT, SIDE].into_iter().enumerate() {
        for kind in ["classify.objects", "classify.smooth_boundaries"] {
            let g = graph_in(dir.path(), "g.toml", &graph(kind, ALL_MODES, eye, up, ""));
            let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
            keep(&gpu, &format!("objects_all_{kind}_{i}.png"));
            keep(&cpu, &format!("objects_all_{kind}_{i}_cpu.png"));
            let d = max_diff(&gpu, &cpu);
            assert!(d <= 2, "{kind}, view {i}: GPU and reference differ by {d}/255");
            // Each object shows somewhere (non-black pixels of several hues).
            let lit = gpu.pixels().filter(|p| p.0[0] as u32 + p.0[1] as u32 + p.0[2] as u32 > 60).count();
            assert!(lit > 200, "{kind}, view {i}: only {lit} lit pixels");
        }
    }
}

/// Pixel (x, y) of the front view looks down the voxel column at i = x, j = 39 − y.
fn column(x: u32, y: u32) -> (usize, usize) {
    (x as usize, N - 1 - y as usize)
}

#[test]
fn a_mip_object_shows_the_table_of_its_column_maximum_and_label_40000_works() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path());
    let objects = r#"  { labels = [40000], volume = 1, tf = "gray", window_center = 0.5, window_width = 0.6, mode = "mip" },"#;
    let g = graph_in(dir.path(), "g.toml", &graph("classify.objects", objects, FRONT.0, FRONT.1, ""));
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "objects_mip.png");
    assert!(max_diff(&gpu, &cpu) <= 2, "GPU and reference differ by {}/255", max_diff(&gpu, &cpu));
    // Samples sit on voxel centres (1 mm steps from the box face): the MIP is
    // the maximum over the column's voxels of label 40000.
    let labels = volgraph::volume::load(&dir.path().join("labels.nii")).unwrap();
    let b = volgraph::volume::load(&dir.path().join("b.nii")).unwrap();
    let mut checked = 0;
    for y in 0..40 {
        for x in 0..40 {
            let (i, j) = column(x, y);
            let max = (0..N)
                .filter(|&k| labels.value(i, j, k, 0) == 40000.0)
                .map(|k| b.value(i, j, k, 0))
                .fold(None, |m: Option<f32>, v| Some(m.map_or(v, |m| m.max(v))));
            let px = gpu.get_pixel(x, y).0;
            match max {
                None => assert_eq!(px[..3], [0, 0, 0], "({x}, {y}) lies outside the object"),
                Some(m) => {
                    let w = ((m - 0.5) / 0.6 + 0.5).clamp(0.0, 1.0);
                    // gray: rgb = a = w, premultiplied over black.
                    let want = (w * w * 255.0).round() as i32;
                    assert!((px[0] as i32 - want).abs() <= 2, "({x}, {y}): {} for a column maximum {m} (want {want})", px[0]);
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 100, "only {checked} pixels see the object");
}

#[test]
fn two_level_mip_composites_each_segment_once_in_depth_order() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path());
    // Looking along +x: the MIP sphere (x = 9) is in front of a translucent
    // blob sphere (x = −9); the MIP segment is composited over it once.
    let objects = r#"  { labels = [40000], volume = 1, tf = [[0.0, 0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 1.0, 0.0, 0.6]], window_center = 0.5, window_width = 0.6, mode = "mip" },
  { labels = [1], volume = 0, tf = [[0.0, 1.0, 0.0, 0.0, 0.3], [1.0, 1.0, 0.0, 0.0, 0.3]] },"#;
    let g = graph_in(dir.path(), "g.toml", &graph("classify.objects", objects, [80.0, 0.0, 0.0], [0.0, 0.0, 1.0], ""));
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "objects_two_level.png");
    assert!(max_diff(&gpu, &cpu) <= 2, "GPU and reference differ by {}/255", max_diff(&gpu, &cpu));
    // The centre pixel: green (MIP, a ≤ 0.6) over red behind it.
    let c = gpu.get_pixel(20, 20).0;
    assert!(c[1] > 60 && c[0] > 30 && c[2] < 10, "centre {c:?}");
    // A MIP segment contributes once: its alpha alone (no accumulation over
    // its ~14 samples), so green stays below 0.6 · 255 even in the centre.
    assert!(c[1] <= 155, "the MIP segment was accumulated, not composited once: {c:?}");
}

/// Alpha > 0.5 of the front view, as a set of pixels.
fn opaque(img: &image::RgbaImage) -> Vec<bool> {
    img.pixels().map(|p| p.0[0] as u32 + p.0[1] as u32 + p.0[2] as u32 > 90).collect()
}

#[test]
fn an_invisible_object_renders_as_background_and_a_clip_box_cuts_its_silhouette() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path());
    let bg = r#"{ background = true, volume = 1, tf = [[0.0, 0.0, 0.3, 0.6, 0.02], [1.0, 0.0, 0.6, 1.0, 0.1]] }"#;
    let hidden = format!("  {{ labels = [1], volume = 0, tf = \"hot\", visible = false }},\n  {bg},");
    let absent = format!("  {bg},");
    let a = graph_in(dir.path(), "a.toml", &graph("classify.objects", &hidden, SIDE.0, SIDE.1, ""));
    let b = graph_in(dir.path(), "b.toml", &graph("classify.objects", &absent, SIDE.0, SIDE.1, ""));
    let (ga, ca) = gpu_and_reference(&mut r, &a, &reg);
    let (gb, _) = gpu_and_reference(&mut r, &b, &reg);
    keep(&ga, "objects_invisible.png");
    assert!(max_diff(&ga, &ca) <= 2);
    assert_eq!(max_diff(&ga, &gb), 0, "an invisible object does not render as background");

    // Clip box: label 1 is a sphere of radius 7 at (−9, 0, 0); keep x ≥ −10, y ≤ 3
    // (box faces between pixel centres).
    let objects = r#"  { labels = [1], volume = 0, tf = "gray_opaque", window_center = 0.0, window_width = 0.1, clip_min = [-10.0, -100.0, -100.0], clip_max = [100.0, 3.0, 100.0] },"#;
    let g = graph_in(dir.path(), "c.toml", &graph("classify.objects", objects, FRONT.0, FRONT.1, ""));
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "objects_clip.png");
    assert!(max_diff(&gpu, &cpu) <= 2);
    let labels = volgraph::volume::load(&dir.path().join("labels.nii")).unwrap();
    for (n, on) in opaque(&gpu).into_iter().enumerate() {
        let (x, y) = ((n % 40) as u32, (n / 40) as u32);
        let (i, j) = column(x, y);
        let (wx, wy) = (i as f32 - 19.5, j as f32 - 19.5);
        let in_object = (0..N).any(|k| labels.value(i, j, k, 0) == 1.0);
        let want = in_object && wx >= -10.0 && wy <= 3.0;
        assert_eq!(on, want, "pixel ({x}, {y}) at ({wx}, {wy}): the clip box silhouette is wrong");
    }
}

#[test]
fn editing_objects_writes_uniforms_and_atlas_rows_only() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path());
    let mut g = graph_in(dir.path(), "g.toml", &graph("classify.smooth_boundaries", ALL_MODES, SIDE.0, SIDE.1, ""));
    let mut p = r.prepare(&g, &reg).unwrap();
    let before = r.render_image(&p, &g, [40, 40]).unwrap();
    let builds = r.pipeline_builds();
    let textures: Vec<_> = (0..p.volumes.len()).map(|k| p.volume_texture(k).clone()).collect();
    let derived = p.derived_updates();
    let edited =
        ALL_MODES.replace("\"shaded\"", "\"mip\"").replace("tf = \"hot\"", "tf = \"winter\"").replace("[[2, 3]]", "[[2, 3], 1000]");
    let text = graph("classify.smooth_boundaries", &edited, SIDE.0, SIDE.1, "enabled = false\n");
    let g2 = graph_in(dir.path(), "g2.toml", &text);
    for (k, v) in &g2.node(4).unwrap().params {
        g.node_mut(4).unwrap().params.insert(k.clone(), v.clone());
    }
    let mut prepared = Some(p);
    r.sync(&mut prepared, &g, &reg).unwrap();
    p = prepared.unwrap();
    let after = r.render_image(&p, &g, [40, 40]).unwrap();
    assert_eq!(r.pipeline_builds(), builds, "an object edit built a pipeline");
    // Nor any volume texture or derived volume: the edit is uniforms and atlas rows.
    assert!((0..textures.len()).all(|k| p.volume_texture(k) == &textures[k]), "an object edit made a new volume texture");
    assert_eq!(p.derived_updates(), derived, "an object edit recomputed a derived volume");
    assert!(max_diff(&before, &after) > 40, "the edit changed nothing");
    assert_edit_matches_fresh_prepare(&mut r, &g, &reg, &after, &before, "the object edit");
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    let cpu = volgraph::reference::to_image(&volgraph::reference::render(&g, &reg, p.plan(), &vols, [40, 40]).unwrap(), [40, 40]);
    assert!(max_diff(&after, &cpu) <= 2);
}

/// A ball of data (value 1 − r/20: iso 0.5 at r = 10 mm) whose mask is a
/// voxel staircase of radius `mask_r`.
fn write_ball(dir: &Path, mask_r: f64) {
    let mut labels = grid();
    labels.fill(|p, _| if p.length() < mask_r { 1.0 } else { 0.0 });
    labels.write_nifti(&dir.join("labels.nii")).unwrap();
    let mut a = grid();
    a.fill(|p, _| (1.0 - p.length() / 20.0).max(0.0) as f32);
    a.write_nifti(&dir.join("a.nii")).unwrap();
    let mut b = grid();
    b.fill(|_, _| 0.0);
    b.write_nifti(&dir.join("b.nii")).unwrap();
}

const BALL: &str = r#"  { labels = [1], volume = 0, tf = [[0.0, 1.0, 0.6, 0.2, 1.0], [1.0, 1.0, 0.6, 0.2, 1.0]], boundary_iso = 0.5, steps = 3, step = 1.0 },
  { background = true, visible = false, volume = 0, boundary_iso = 0.0 },"#;

/// Silhouette radius (mm) from the opaque area of a 1 mm-pixel image.
fn silhouette_radius(img: &image::RgbaImage) -> f64 {
    let n = img.pixels().filter(|p| p.0[0] > 128).count() as f64;
    (n / std::f64::consts::PI).sqrt()
}

#[test]
fn smooth_boundaries_follow_the_iso_sphere_for_too_small_and_too_large_masks() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    for mask_r in [8.0, 12.0] {
        // A folder per mask: the renderer caches volumes by path.
        let dir = tempfile::tempdir().unwrap();
        write_ball(dir.path(), mask_r);
        let render = |r: &mut volgraph::render::Renderer, kind: &str, extra: &str| {
            let g = graph_in(dir.path(), "g.toml", &graph(kind, BALL, FRONT.0, FRONT.1, extra));
            let (gpu, cpu) = gpu_and_reference(r, &g, &reg);
            assert!(max_diff(&gpu, &cpu) <= 2, "{kind} {extra}, mask {mask_r}: GPU and reference differ by {}/255", max_diff(&gpu, &cpu));
            gpu
        };
        let plain = render(&mut r, "classify.objects", "");
        let smooth = render(&mut r, "classify.smooth_boundaries", "");
        let off = render(&mut r, "classify.smooth_boundaries", "enabled = false\n");
        keep(&plain, &format!("objects_ball_{mask_r}_plain.png"));
        keep(&smooth, &format!("objects_ball_{mask_r}_smooth.png"));
        assert_eq!(max_diff(&off, &plain), 0, "enabled = false differs from classify.objects");
        let (e_plain, e_smooth) = ((silhouette_radius(&plain) - 10.0).abs(), (silhouette_radius(&smooth) - 10.0).abs());
        eprintln!("mask radius {mask_r} mm: silhouette radius error {e_plain:.2} mm without smoothing, {e_smooth:.2} mm with");
        assert!(e_plain > 1.2, "the staircase mask should miss the iso-sphere ({e_plain:.2} mm)");
        assert!(e_smooth < 0.5 && e_smooth < 0.3 * e_plain, "smoothing should follow the iso-sphere: {e_smooth:.2} vs {e_plain:.2} mm");
    }
}

#[test]
fn bad_objects_give_typed_errors_with_file_line_and_node() {
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path());
    let cases = [
        (
            r#"  { labels = [1] },
  { name = "lesion", labels = [5], volume = 2 },"#,
            Code::ObjectVolumeNotConnected,
            "object 2 (\"lesion\") names volume2, which is not connected",
        ),
        (
            r#"  { labels = [1] },
  { labels = [5], mode = "glow" },"#,
            Code::BadParamValue,
            "object 2: `mode` = \"glow\"",
        ),
        (
            r#"  { labels = [[1, 9]] },
  { labels = [40000, 4] },"#,
            Code::BadParamValue,
            "object 2: label 4 is also listed by object 1",
        ),
        (
            r#"  { labels = [1] },
  { labels = [2], tf = "no_such_map" },"#,
            Code::BadParamValue,
            "no colour map or modality preset is called \"no_such_map\"",
        ),
    ];
    for (objects, code, text) in cases {
        let g = graph_in(dir.path(), "bad.toml", &graph("classify.objects", objects, FRONT.0, FRONT.1, ""));
        let d = volgraph::check::check(&g, &reg).expect_err("a bad object list must not check");
        let hit = d.iter().find(|x| x.code == code).unwrap_or_else(|| panic!("no {code} in {d}"));
        assert!(hit.message.contains(text), "{code}: {}", hit.message);
        assert_eq!(hit.node, Some(4));
        // The span points at the second object's line (the objects list opens on line 18).
        let src = g.source.as_deref().unwrap();
        let (line, _) = volgraph::diag::line_col(src, hit.span.clone().expect("a span").start);
        let want = src.lines().position(|l| l.starts_with("  { ")).unwrap() + 2;
        assert_eq!(line, want, "{code} points at line {line}");
        let rendered = d.render(&[(g.path.clone(), src.to_string())]);
        assert!(rendered.contains("bad.toml") && rendered.contains(&format!(":{want}:")), "{rendered}");
    }
    // Values that are not objects at all.
    let g = graph_in(dir.path(), "bad.toml", &graph("classify.objects", "  3,", FRONT.0, FRONT.1, ""));
    let d = volgraph::check::check(&g, &reg).unwrap_err();
    assert!(d.iter().any(|x| x.code == Code::BadParamValue && x.message.contains("object 1 must be a table")), "{d}");
}

#[test]
fn while_interacting_switches_smooth_boundaries_off_without_a_pipeline() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_ball(dir.path(), 8.0);
    let g = graph_in(dir.path(), "g.toml", &graph("classify.smooth_boundaries", BALL, FRONT.0, FRONT.1, ""));
    let plain = graph_in(dir.path(), "p.toml", &graph("classify.objects", BALL, FRONT.0, FRONT.1, ""));
    let mut prepared = Some(r.prepare(&g, &reg).unwrap());
    let smooth = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    let builds = r.pipeline_builds();
    let fast = volgraph::viewer::scene::while_interacting(&g).expect("the graph has a smooth-boundaries node");
    r.sync(&mut prepared, &fast, &reg).unwrap();
    let dragging = r.render_image(prepared.as_ref().unwrap(), &fast, [40, 40]).unwrap();
    assert_eq!(r.pipeline_builds(), builds, "switching smoothing off built a pipeline");
    let p = r.prepare(&plain, &reg).unwrap();
    assert_eq!(max_diff(&dragging, &r.render_image(&p, &plain, [40, 40]).unwrap()), 0, "while interacting the view is classify.objects'");
    assert!(max_diff(&dragging, &smooth) > 100, "smoothing changes the image");
    assert!(volgraph::viewer::scene::while_interacting(&plain).is_none());
}
