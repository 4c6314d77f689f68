//! Cameras beyond the orbit: stereo pairs (side by side, anaglyph), an eye
//! inside a volume (the endoscopic preset, the near plane) and fly-through
//! camera paths, each on the GPU against the CPU oracle or an analytic
//! expectation.

use crate::common::{G, gpu_and_reference, graph_in, keep, max_diff, registry, renderer, root};
use glam::Vec3;
use std::process::Command;
use volgraph::encoding::stereo;
use volgraph::graph::{Camera, SceneGraph, StereoMode, file as graph_file};
use volgraph::phantom::Phantom;

/// Two small bright balls in a dark 64³ volume (1 mm): "near" at
/// (0, −15, 12) and "far" at (0, 20, −12), radius 3 mm, seen from
/// (0, −80, 0) towards the origin: depths 65 mm and 100 mm from the eye.
fn two_balls(dir: &std::path::Path) {
    let mut p = Phantom::centred([64, 64, 64], [1.0; 3]);
    p.fill(|w, _| {
        let near = (w - glam::DVec3::new(0.0, -15.0, 12.0)).length();
        let far = (w - glam::DVec3::new(0.0, 20.0, -12.0)).length();
        if near < 3.0 || far < 3.0 { 1.0 } else { 0.0 }
    });
    p.write_nifti(&dir.join("balls.nii")).unwrap();
}

/// A maximum-intensity projection of `balls.nii` with stereo `mode`.
fn mip_case(dir: &std::path::Path, size: [u32; 2], stereo: &str) -> SceneGraph {
    let text = format!(
        "[scene]\nsize = [{}, {}]\nstep = 0.25\nstep_unit = \"mm\"\njitter = false\n{stereo}\n\
         [camera]\neye = [0.0, -80.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov_y = 40.0\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"balls.nii\" }}\n\
         [[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\nparams = {{ tf = \"gray\", window_center = 0.5, window_width = 1.0 }}\n\
         [[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = {{ in = [2] }}\n\
         [[node]]\nid = 4\nkind = \"composite.mip\"\ninputs = {{ in = 3 }}\n",
        size[0], size[1]
    );
    graph_in(dir, "stereo.toml", &text)
}

/// Intensity-weighted centroid x of the pixels of rows `rows` and columns
/// `cols` (red channel).
fn centroid_x(img: &image::RgbaImage, cols: std::ops::Range<u32>, rows: std::ops::Range<u32>) -> f32 {
    let (mut sum, mut weight) = (0.0f64, 0.0f64);
    for y in rows {
        for x in cols.clone() {
            let v = img.get_pixel(x, y).0[0] as f64;
            sum += v * (x as f64 + 0.5 - cols.start as f64);
            weight += v;
        }
    }
    assert!(weight > 0.0, "nothing bright in the region");
    (sum / weight) as f32
}

/// Side by side: each half is its eye's oracle image within 2/255, both
/// halves come from one pipeline, and the two balls' horizontal parallax is
/// what parallel-axis stereo predicts for their depths: s·(1 − C/Z) on the
/// convergence plane, whose half width is C·tan(fov/2)·aspect.
#[test]
fn side_by_side_parallax_matches_the_frusta() {
    let Some(mut r) = renderer() else { return };
    let dir = tempfile::tempdir().unwrap();
    two_balls(dir.path());
    let reg = registry();
    let (s, c) = (64.0f32, 80.0f32);
    let g = mip_case(dir.path(), [128, 64], &format!("stereo = \"side-by-side\"\neye_separation = {s}\nconvergence = {c}"));
    let p = r.prepare(&g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let img = r.render_view(&p, &g, g.scene.size).unwrap();
    assert_eq!(r.pipeline_builds(), builds, "the eyes are drawn by the graph's pipeline");
    assert_eq!(img.dimensions(), (128, 64));
    keep(&img, "stereo_side_by_side.png");
    // Each eye against the oracle of its own graph.
    let eyes = stereo::eye_graphs(&g, g.scene.size).unwrap().expect("stereo on");
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    let oracle: Vec<image::RgbaImage> = eyes
        .iter()
        .map(|e| volgraph::reference::to_image(&volgraph::reference::render(e, &reg, p.plan(), &vols, e.scene.size).unwrap(), e.scene.size))
        .collect();
    let composed = stereo::compose(StereoMode::SideBySide, &oracle[0], &oracle[1]);
    let d = max_diff(&img, &composed);
    assert!(d <= 2, "side by side vs the oracle's eyes: {d}/255");
    // Parallax: the near ball (upper half of the image) and the far one (lower half).
    let half_width = c * (20f32.to_radians()).tan() * 1.0;
    for (name, depth, rows) in [("near", 65.0f32, 0..32), ("far", 100.0, 32..64)] {
        let left = centroid_x(&img, 0..64, rows.clone());
        let right = centroid_x(&img, 64..128, rows);
        let expected = s * (1.0 - c / depth) / (2.0 * half_width) * 64.0;
        assert!(((right - left) - expected).abs() < 0.35, "{name} ball: parallax {} px, expected {expected} px", right - left);
    }
    // The near ball is nearer than the convergence plane: crossed (negative) parallax.
    assert!(centroid_x(&img, 64..128, 0..32) < centroid_x(&img, 0..64, 0..32));
}

/// Anaglyph: red is the left eye's, green and blue the right eye's (each a
/// full-size frame from the same pipeline), and the whole image matches the
/// oracle's eyes composed the same way.
#[test]
fn anaglyph_channels_come_from_their_eyes() {
    let Some(mut r) = renderer() else { return };
    let dir = tempfile::tempdir().unwrap();
    two_balls(dir.path());
    let reg = registry();
    let g = mip_case(dir.path(), [64, 64], "stereo = \"anaglyph\"\neye_separation = 40.0");
    let p = r.prepare(&g, &reg).unwrap();
    let img = r.render_view(&p, &g, g.scene.size).unwrap();
    keep(&img, "stereo_anaglyph.png");
    let [left, right] = stereo::eye_graphs(&g, g.scene.size).unwrap().expect("stereo on");
    let (l, rt) = (r.render_image(&p, &left, [64, 64]).unwrap(), r.render_image(&p, &right, [64, 64]).unwrap());
    assert_ne!(l, rt, "the eyes see different images");
    for (x, y, px) in img.enumerate_pixels() {
        assert_eq!(px.0[0], l.get_pixel(x, y).0[0], "red at ({x}, {y}) from the left eye");
        assert_eq!(px.0[1..3], rt.get_pixel(x, y).0[1..3], "green and blue at ({x}, {y}) from the right eye");
    }
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    let oracle =
        |e: &SceneGraph| volgraph::reference::to_image(&volgraph::reference::render(e, &reg, p.plan(), &vols, [64, 64]).unwrap(), [64, 64]);
    let d = max_diff(&img, &stereo::compose(StereoMode::Anaglyph, &oracle(&left), &oracle(&right)));
    assert!(d <= 2, "anaglyph vs the oracle: {d}/255");
}

/// Stereo needs a perspective camera and, side by side, an even width:
/// both refused by `check` on the setting's line.
#[test]
fn stereo_that_cannot_be_drawn_is_refused_on_its_line() {
    let dir = tempfile::tempdir().unwrap();
    two_balls(dir.path());
    let reg = registry();
    let mut g = mip_case(dir.path(), [128, 64], "stereo = \"anaglyph\"");
    g.camera.projection = volgraph::graph::Projection::Orthographic;
    let d = volgraph::check::check(&g, &reg).expect_err("orthographic stereo");
    let hit = d.iter().find(|x| x.message.contains("needs a perspective camera")).expect("the stereo diagnostic");
    assert_eq!(hit.code, volgraph::diag::Code::BadSetting);
    let text = std::fs::read_to_string(dir.path().join("stereo.toml")).unwrap();
    assert!(text[hit.span.clone().unwrap()].contains("anaglyph"));
    let g = mip_case(dir.path(), [127, 64], "stereo = \"side-by-side\"");
    let d = volgraph::check::check(&g, &reg).expect_err("odd width");
    assert!(d.iter().any(|x| x.message.contains("even image width")), "{}", d.render(&[]));
}

/// The endoscopic preset with the eye inside the MNI T1 head (between the
/// hemispheres, looking forward): rays start at the near plane, inside the
/// volume, and the GPU matches the oracle within 2/255.
#[test]
fn an_eye_inside_the_t1_volume_matches_the_oracle() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let mut g = graph_file::load(&root().join("graphs/demo.toml")).unwrap();
    g.scene.size = [48, 48];
    g.scene.jitter = false;
    g.camera = Camera { eye: [0.0, -30.0, 15.0], target: [0.0, 60.0, 15.0], up: [0.0, 0.0, 1.0], ..g.camera.endoscopic() };
    assert_eq!((g.camera.fov_y, g.camera.near), (volgraph::graph::ENDOSCOPIC_FOV_Y, 1.0));
    let p = r.prepare(&g, &reg).unwrap();
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    // The eye really is inside the T1's grid.
    let ijk = vols[0].world_to_voxel().transform_point3(glam::DVec3::new(0.0, -30.0, 15.0));
    assert!((0..3).all(|a| ijk[a] > 0.0 && ijk[a] < vols[0].dims[a] as f64 - 1.0), "eye at voxel {ijk}");
    let (gpu, oracle) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "endoscopic_inside_t1.png");
    let d = max_diff(&gpu, &oracle);
    assert!(d <= 2, "eye inside the T1: GPU vs oracle {d}/255");
    // Something is in view: the grey matter around the eye covers most of the image.
    let lit = gpu.pixels().filter(|p| p.0[..3].iter().any(|c| *c > 20)).count();
    assert!(lit > 48 * 48 / 2, "only {lit} pixels show anything");
}

/// Rays start at the near plane: an opaque ball 10 mm in front of the eye
/// (radius 4) fills the centre with `near` = 1 mm and vanishes with `near`
/// = 20 mm (past its far side), on the GPU and in the oracle.
#[test]
fn the_near_plane_is_where_rays_start() {
    let Some(mut r) = renderer() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut p = Phantom::centred([48, 48, 48], [1.0; 3]);
    p.fill(|w, _| if (w - glam::DVec3::new(0.0, -10.0, 0.0)).length() < 4.0 { 1.0 } else { 0.0 });
    p.write_nifti(&dir.path().join("ball.nii")).unwrap();
    let reg = registry();
    for (near, centre_lit) in [(1.0f32, true), (20.0, false)] {
        let g = G::new(32, "perspective", [0.0, -20.0, 0.0], [0.0, 0.0, 1.0], "")
            .node(1, "volume", "", "file = \"ball.nii\"")
            .node(2, "classify.lut1d", "in = 1", "tf = \"gray\", window_center = 0.5, window_width = 0.2")
            .node(3, "combine.linear", "in = [2]", "")
            .node(4, "composite.front_to_back", "in = 3", "");
        let mut g = graph_in(dir.path(), "near.toml", &g.text);
        g.camera.near = near;
        let (gpu, oracle) = gpu_and_reference(&mut r, &g, &reg);
        assert!(max_diff(&gpu, &oracle) <= 2, "near {near}: GPU vs oracle");
        let centre = gpu.get_pixel(16, 16).0[0];
        assert_eq!(centre > 200, centre_lit, "near {near}: centre pixel {centre}");
    }
}

/// `volgraph render GRAPH --camera-path P -o DIR` writes one PNG per frame;
/// the first and last are the key cameras' images and the middle one (of 3
/// frames over 2 keys) the camera halfway between them, each identical to
/// a `render` of that camera.
#[test]
fn a_camera_path_renders_numbered_frames() {
    if renderer().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    two_balls(dir.path());
    let g = mip_case(dir.path(), [32, 32], "");
    let path = dir.path().join("path.toml");
    std::fs::write(
        &path,
        "frames = 3\n[[key]]\neye = [0.0, -80.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [[key]]\neye = [-40.0, -70.0, 10.0]\ntarget = [0.0, 10.0, 0.0]\n",
    )
    .unwrap();
    let frames = dir.path().join("frames");
    let run = |args: &[&std::ffi::OsStr]| {
        let out = Command::new(env!("CARGO_BIN_EXE_volgraph")).args(args).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    let graph = g.path.clone();
    run(&["render".as_ref(), graph.as_os_str(), "--camera-path".as_ref(), path.as_os_str(), "-o".as_ref(), frames.as_os_str()]);
    let mut names: Vec<String> = std::fs::read_dir(&frames).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    assert_eq!(names, ["frame_0000.png", "frame_0001.png", "frame_0002.png"]);
    let mid_eye = (Vec3::new(0.0, -80.0, 0.0) + Vec3::new(-40.0, -70.0, 10.0)) * 0.5;
    let mid_target = Vec3::new(0.0, 5.0, 0.0);
    for (name, eye, target) in [
        ("frame_0000.png", Vec3::new(0.0, -80.0, 0.0), Vec3::ZERO),
        ("frame_0001.png", mid_eye, mid_target),
        ("frame_0002.png", Vec3::new(-40.0, -70.0, 10.0), Vec3::new(0.0, 10.0, 0.0)),
    ] {
        let single = dir.path().join(format!("single_{name}"));
        let set_eye = format!("camera.eye=[{}, {}, {}]", eye.x, eye.y, eye.z);
        let set_target = format!("camera.target=[{}, {}, {}]", target.x, target.y, target.z);
        run(&[
            "render".as_ref(),
            graph.as_os_str(),
            "--set".as_ref(),
            set_eye.as_ref(),
            "--set".as_ref(),
            set_target.as_ref(),
            "-o".as_ref(),
            single.as_os_str(),
        ]);
        let a = image::open(frames.join(name)).unwrap().to_rgba8();
        let b = image::open(&single).unwrap().to_rgba8();
        assert_eq!(max_diff(&a, &b), 0, "{name} is the render of its camera");
    }
    // A broken path names its file and line, and writes nothing.
    std::fs::write(&path, "frames = 3\n[[key]]\neye = [0.0, -80.0]\ntarget = [0.0, 0.0, 0.0]\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_volgraph"))
        .args([
            "render".as_ref(),
            graph.as_os_str(),
            "--camera-path".as_ref(),
            path.as_os_str(),
            "-o".as_ref(),
            dir.path().join("none").as_os_str(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("path.toml:3") && err.contains("E017"), "{err}");
    assert!(!dir.path().join("none").exists());
}
