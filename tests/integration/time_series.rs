//! Time-varying volumes (CBS §2.1): a `volume` node's `time` picks a
//! continuous frame of a 4D file, blending neighbouring frames voxel by
//! voxel. GPU images at fractional times against the CPU reference and
//! against closed forms; a time change is a texture rewrite, never a
//! pipeline build; out-of-range times clamp; a `time` on a 3D file is
//! harmless. Images land in target/test-images/.

use crate::common;
use common::*;
use volgraph::graph::SceneGraph;
use volgraph::phantom::Phantom;
use volgraph::registry::Registry;
use volgraph::render::{Prepared, Renderer};
use volgraph::value::Value;

fn header(size: u32, projection: &str, eye: [f32; 3], ortho_height: f32) -> String {
    format!(
        "[scene]\nsize = [{size}, {size}]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"voxel\"\n\n\
         [camera]\nprojection = \"{projection}\"\neye = [{}, {}, {}]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov_y = 40.0\northo_height = {ortho_height:?}\n",
        eye[0], eye[1], eye[2]
    )
}

/// A blob that moves along +x over three frames, with frame-dependent brightness.
fn moving_blob() -> Vec<Phantom> {
    (0..3)
        .map(|k| {
            let mut p = Phantom::centred([24, 20, 16], [1.0, 1.25, 1.5]);
            let cx = -5.0 + 5.0 * k as f64;
            p.fill(|w, _| {
                let d = (((w.x - cx) / 7.0).powi(2) + (w.y / 9.0).powi(2) + (w.z / 8.0).powi(2)).sqrt();
                ((1.0 - d).max(0.0) * (0.6 + 0.2 * k as f64)) as f32 + 0.1 * (w.y * 0.4).sin() as f32
            });
            p
        })
        .collect()
}

fn set_time(g: &mut SceneGraph, node: u32, t: f64) {
    g.node_mut(node).unwrap().params.insert("time".into(), Value::Float(t));
}

/// The GPU image of `p` and the reference's image of the same graph.
fn both(r: &Renderer, p: &Prepared, g: &SceneGraph, reg: &Registry) -> (image::RgbaImage, image::RgbaImage) {
    let gpu = r.render_image(p, g, g.scene.size).unwrap_or_else(|e| panic!("render: {e}"));
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    let px = volgraph::reference::render(g, reg, p.plan(), &vols, g.scene.size).unwrap_or_else(|e| panic!("reference: {e}"));
    (gpu, volgraph::reference::to_image(&px, g.scene.size))
}

/// `Volume::time_f32` is the documented blend, clamped, and exact at integer times.
#[test]
fn time_f32_blends_neighbouring_frames_and_clamps() {
    let dir = tempfile::tempdir().unwrap();
    let frames = moving_blob();
    let path = dir.path().join("blob4d.nii");
    Phantom::write_nifti_4d(&frames, &path).unwrap();
    let v = volgraph::volume::load(&path).unwrap();
    assert_eq!((v.dims, v.frames), ([24, 20, 16], 3));
    for (t, k) in [(0.0, 0), (1.0, 1), (2.0, 2), (-4.0, 0), (9.5, 2), (f32::NAN, 0)] {
        assert_eq!(v.time_f32(t), frames[k].values, "time {t} is frame {k}");
    }
    let mid = v.time_f32(1.25);
    for (i, x) in mid.iter().enumerate() {
        let want = 0.75 * frames[1].values[i] + 0.25 * frames[2].values[i];
        assert!((x - want).abs() <= 1e-6, "voxel {i}: {x} vs {want}");
    }
}

/// The committed graph (nibabel's 2-frame EPI series, MIP at time 0.5)
/// matches the reference, and so do t = 0.25 and the frames themselves.
#[test]
fn time_series_graph_matches_reference_at_fractional_times() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let mut g = volgraph::graph::file::load(&root().join("graphs/time_series.toml")).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    g.scene.size = [64, 52];
    let mut prepared = None;
    let mut images = Vec::new();
    for t in [0.5, 0.25, 0.0, 1.0] {
        set_time(&mut g, 1, t);
        r.sync(&mut prepared, &g, &reg).unwrap();
        let p = prepared.as_ref().unwrap();
        assert_eq!(p.volume_times(), &[Some(t as f32)]);
        let (gpu, cpu) = both(&r, p, &g, &reg);
        keep(&gpu, &format!("time_series_t{t}_gpu.png"));
        keep(&cpu, &format!("time_series_t{t}_cpu.png"));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "time {t}: GPU and CPU reference differ by {d}/255");
        images.push(gpu);
    }
    assert!(max_diff(&images[2], &images[3]) > 20, "the two frames should look different");
    assert!(images[0] != images[1], "t = 0.5 and t = 0.25 should differ");
}

/// Shaded DVR with precomputed gradients: the gradient texture follows
/// `time` too (rewritten in place), matching the reference's gradients of
/// the blended frame; switching back to central differences agrees as well.
#[test]
fn shaded_dvr_with_precomputed_gradients_follows_time() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    Phantom::write_nifti_4d(&moving_blob(), &dir.path().join("blob4d.nii")).unwrap();
    let text = header(48, "perspective", [40.0, -55.0, 30.0], 40.0)
        + "\n[[node]]\nid = 1\nkind = \"volume\"\nparams = { file = \"blob4d.nii\", time = 0.7 }\n\
           \n[[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = { in = 1 }\nparams = { tf = \"hot\", window_center = 0.35, window_width = 0.5 }\n\
           \n[[node]]\nid = 3\nkind = \"shade.phong\"\ninputs = { in = 2 }\nparams = { gradient = \"precomputed\" }\n\
           \n[[node]]\nid = 4\nkind = \"combine.linear\"\ninputs = { in = 3 }\n\
           \n[[node]]\nid = 5\nkind = \"composite.front_to_back\"\ninputs = { in = 4 }\n";
    let mut g = graph_in(dir.path(), "g.toml", &text);
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    assert_eq!(prepared.as_ref().unwrap().precomputed_gradients(), &[true]);
    let builds = r.pipeline_builds();
    let mut last: Option<(f64, image::RgbaImage)> = None;
    for (t, gradient) in [(0.7, "precomputed"), (1.6, "precomputed"), (1.6, "central"), (0.3, "precomputed")] {
        set_time(&mut g, 1, t);
        g.node_mut(3).unwrap().params.insert("gradient".into(), Value::Str(gradient.into()));
        r.sync(&mut prepared, &g, &reg).unwrap();
        let (gpu, cpu) = both(&r, prepared.as_ref().unwrap(), &g, &reg);
        keep(&gpu, &format!("time_dvr_t{t}_{gradient}_gpu.png"));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "time {t}, {gradient} gradients: GPU and CPU reference differ by {d}/255");
        if let Some((prev_t, prev)) = &last
            && *prev_t != t
        {
            assert!(*prev != gpu, "time {t}, {gradient}: the image did not change");
        }
        last = Some((t, gpu));
    }
    assert_eq!(r.pipeline_builds(), builds, "time edits built pipelines");
}

/// Closed form: an orthographic MIP of a 4D phantom whose frames are the
/// constants c0 and c1, classified by an opaque grey ramp, shows
/// (1 − t)·c0 + t·c1 at every pixel; times outside [0, 1] clamp.
#[test]
fn mip_of_constant_frames_is_the_linear_blend() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let (c0, c1) = (0.2f32, 0.8f32);
    let constant = |c: f32| {
        let mut p = Phantom::centred([8, 8, 8], [1.0, 1.0, 1.0]);
        p.fill(|_, _| c);
        p
    };
    Phantom::write_nifti_4d(&[constant(c0), constant(c1)], &dir.path().join("const4d.nii")).unwrap();
    let text = header(8, "orthographic", [0.0, -60.0, 0.0], 4.0)
        + "\n[[node]]\nid = 1\nkind = \"volume\"\nparams = { file = \"const4d.nii\" }\n\
           \n[[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = { in = 1 }\n\
           [node.params]\ntf = [[0.0, 0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0, 1.0]]\nwindow_center = 0.5\nwindow_width = 1.0\n\
           \n[[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = { in = 2 }\n\
           \n[[node]]\nid = 4\nkind = \"composite.mip\"\ninputs = { in = 3 }\n";
    let mut g = graph_in(dir.path(), "g.toml", &text);
    let mut prepared = None;
    for (t, f) in [(0.25, 0.25f32), (0.5, 0.5), (0.0, 0.0), (1.0, 1.0), (-2.0, 0.0), (7.5, 1.0)] {
        set_time(&mut g, 1, t);
        r.sync(&mut prepared, &g, &reg).unwrap();
        let img = r.render_image(prepared.as_ref().unwrap(), &g, [8, 8]).unwrap();
        let want = ((1.0 - f) * c0 + f * c1) * 255.0;
        for px in img.pixels() {
            let got = px.0[0] as f32;
            assert!((got - want).abs() <= 1.0, "time {t}: pixel {got}, closed form {want}");
        }
    }
}

/// A time change rewrites the slot's own texture in place: same texture, no
/// pipeline, a different image. `time` on a 3D file changes nothing.
#[test]
fn time_edits_rewrite_the_texture_and_build_no_pipeline() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let frames = moving_blob();
    Phantom::write_nifti_4d(&frames, &dir.path().join("blob4d.nii")).unwrap();
    frames[0].write_nifti(&dir.path().join("blob3d.nii")).unwrap();
    let graph = |file: &str| {
        header(32, "perspective", [40.0, -55.0, 30.0], 40.0)
            + &format!("\n[[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"{file}\" }}\n")
            + "\n[[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = { in = 1 }\nparams = { tf = \"hot\", window_center = 0.5, window_width = 1.0 }\n\
               \n[[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = { in = 2 }\n\
               \n[[node]]\nid = 4\nkind = \"composite.front_to_back\"\ninputs = { in = 3 }\n"
    };
    let mut g = graph_in(dir.path(), "g4.toml", &graph("blob4d.nii"));
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let texture = prepared.as_ref().unwrap().volume_texture(0).clone();
    let mut last = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
    let mut last_held = 0.0;
    for (t, held) in [(0.5, 0.5), (1.5, 1.5), (2.0, 2.0), (5.0, 2.0), (-1.0, 0.0)] {
        set_time(&mut g, 1, t);
        r.sync(&mut prepared, &g, &reg).unwrap();
        let p = prepared.as_ref().unwrap();
        assert_eq!(p.volume_times(), &[Some(held)], "time {t} holds frame index {held}");
        assert!(p.volume_texture(0) == &texture, "time {t}: a new texture was made");
        let img = r.render_image(p, &g, [32, 32]).unwrap();
        if held == last_held {
            assert_eq!(max_diff(&img, &last), 0, "time {t} clamps to {held}: the same picture");
        } else {
            assert_edit_matches_fresh_prepare(&mut r, &g, &reg, &img, &last, &format!("time {t}"));
        }
        (last, last_held) = (img, held);
    }
    assert_eq!(r.pipeline_builds(), builds, "time edits built pipelines");

    // A 3D file: `time` is accepted and ignored (always its only frame).
    let mut g3 = graph_in(dir.path(), "g3.toml", &graph("blob3d.nii"));
    let mut p3 = None;
    r.sync(&mut p3, &g3, &reg).unwrap();
    let base = r.render_image(p3.as_ref().unwrap(), &g3, [32, 32]).unwrap();
    for t in [0.5, 3.0, -2.0] {
        set_time(&mut g3, 1, t);
        r.sync(&mut p3, &g3, &reg).unwrap();
        assert_eq!(p3.as_ref().unwrap().volume_times(), &[None]);
        assert_eq!(max_diff(&r.render_image(p3.as_ref().unwrap(), &g3, [32, 32]).unwrap(), &base), 0, "time {t} on a 3D file");
    }
    // The 3D blob is frame 0 of the series: the same picture at time 0.
    set_time(&mut g, 1, 0.0);
    r.sync(&mut prepared, &g, &reg).unwrap();
    assert_eq!(max_diff(&r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap(), &base), 0);
}
