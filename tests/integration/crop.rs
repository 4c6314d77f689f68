//! Curvilinear crop (issue 6, Query tools §I-A, §III): the depth-from-surface
//! volume against a closed form (a ball's depth is R − |x|), the GPU against
//! the CPU oracle within 2/255 (whole surface and a screen rectangle), the
//! silhouette of a cropped ball (the inner ball of radius R − c), and edits:
//! `crop_depth` is a uniform, the region and threshold recompute the depth
//! volume — neither builds a pipeline.

use crate::common;
use common::*;
use volgraph::phantom::Phantom;
use volgraph::value::Value;

/// Opaque above 0.5: a solid surface wherever the value is 1.
const SOLID: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 0.8, 0.6, 0.4, 1.0], [1.0, 0.8, 0.6, 0.4, 1.0]], window_center = 0.5, window_width = 1.0";

/// A head-like phantom: a ball of radius 12 mm whose value steps through
/// shells (scalp, skull, cortex, white matter), and a solid ball.
fn phantoms(dir: &std::path::Path) {
    let mut p = Phantom::centred([32, 32, 32], [1.0; 3]);
    // Every shell has a gentle ramp: a sample that a crop exposes never
    // sits on a plateau, whose zero gradient makes an undefined normal.
    p.fill(|w, _| {
        let r = w.length();
        let shell = if r > 12.0 {
            return 0.0;
        } else if r > 10.0 {
            0.5
        } else if r > 8.0 {
            0.9
        } else if r > 5.0 {
            0.6
        } else {
            0.4
        };
        shell + 0.004 * w.z as f32
    });
    p.write_nifti(&dir.join("head.nii")).unwrap();
    let mut b = Phantom::centred([32, 32, 32], [1.0; 3]);
    b.fill(|w, _| if w.length() <= 12.0 { 1.0 } else { 0.0 });
    b.write_nifti(&dir.join("ball.nii")).unwrap();
}

fn graph(file: &str, eye: [f32; 3], up: [f32; 3], size: u32, tf: &str, crop: &str) -> String {
    format!(
        "[scene]\nsize = [{size}, {size}]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"mm\"\n\
         [camera]\nprojection = \"orthographic\"\neye = {eye:?}\ntarget = [0.0, 0.0, 0.0]\nup = {up:?}\northo_height = 32.0\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"{file}\" }}\n\
         [[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\nparams = {{ {tf} }}\n\
         [[node]]\nid = 3\nkind = \"shade.phong\"\ninputs = {{ in = 2 }}\n\
         [[node]]\nid = 4\nkind = \"combine.linear\"\ninputs = {{ in = [3] }}\n\
         [[node]]\nid = 5\nkind = \"interval.curvilinear_crop\"\ninputs = {{ volume = 1 }}\nparams = {{ {crop} }}\n\
         [[node]]\nid = 6\nkind = \"composite.front_to_back\"\ninputs = {{ in = 4, intervals = [5] }}\n"
    )
}

const TOP: [f32; 3] = [0.0, 0.0, 60.0];
const UPY: [f32; 3] = [0.0, 1.0, 0.0];
const SIDE: [f32; 3] = [40.0, -45.0, 30.0];
const UPZ: [f32; 3] = [0.0, 0.0, 1.0];
const LAYERS: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.3, 0.2, 0.4, 0.9, 0.05], [0.55, 0.9, 0.8, 0.6, 0.3], [0.95, 1.0, 0.3, 0.2, 0.9]], window_center = 0.5, window_width = 1.0";

/// The depth volume of a ball is its depth below the sphere: R − |x| within
/// one voxel (the surface voxels' centres lie between R − 1 and R).
#[test]
fn depth_of_a_ball_is_r_minus_its_radius() {
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    let v = volgraph::volume::load(&dir.path().join("ball.nii")).unwrap();
    let key = volgraph::crop::Key { threshold: 0.5, region: 0, rect: [0.0; 4], view: [0.0; 16], time: 0.0 };
    let d = volgraph::crop::surface_depth(&v, &v.frame_f32(0), &key);
    let mut worst = 0.0f32;
    for k in 0..32 {
        for j in 0..32 {
            for i in 0..32 {
                let w = glam::Vec3::new(i as f32 - 15.5, j as f32 - 15.5, k as f32 - 15.5);
                let x = d[i + 32 * (j + 32 * k)];
                if w.length() <= 12.0 {
                    worst = worst.max((x - (12.0 - w.length())).abs());
                } else {
                    assert_eq!(x, 0.0, "outside voxel {i},{j},{k} has a depth");
                }
            }
        }
    }
    assert!(worst <= 1.0, "depth differs from 12 − |x| by {worst} mm");
}

/// Seen from the top (orthographic, 1 px = 1 mm), a solid ball cropped
/// c mm deep shows the inner ball of radius 12 − c (within a pixel).
#[test]
fn cropping_a_ball_leaves_the_inner_ball() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    for c in [0.0f32, 3.0, 6.0] {
        let g = graph_in(dir.path(), "g.toml", &graph("ball.nii", TOP, UPY, 32, SOLID, &format!("threshold = 0.5, crop_depth = {c:?}")));
        let p = r.prepare(&g, &reg).unwrap();
        let img = r.render_image(&p, &g, [32, 32]).unwrap();
        keep(&img, &format!("crop_ball_{c}.png"));
        let drawn = img.pixels().filter(|p| p.0[0] > 0 || p.0[1] > 0 || p.0[2] > 0).count();
        let radius = (drawn as f32 / std::f32::consts::PI).sqrt();
        assert!((radius - (12.0 - c)).abs() <= 1.0, "crop {c}: silhouette radius {radius}, expected {}", 12.0 - c);
    }
}

/// A screen rectangle over the left half of the image crops only there:
/// from the top, the ball's left half changes (its visible surface is
/// peeled 6 mm deep: what shows is the solid below it), its right half —
/// past the rim's rounding, `crop_depth` wide — is the uncropped image.
/// (The ball's lower surface is not in the region, so nothing is peeled
/// from below: the peel follows the visible surface only.)
#[test]
fn a_rect_region_crops_only_under_it() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    let mut imgs = Vec::new();
    for c in [0.0f32, 6.0] {
        let crop = format!("threshold = 0.5, crop_depth = {c:?}, region = \"rect\", rect = [0.0, 0.0, 0.5, 1.0]");
        let g = graph_in(dir.path(), "g.toml", &graph("ball.nii", TOP, UPY, 32, SOLID, &crop));
        let p = r.prepare(&g, &reg).unwrap();
        let img = r.render_image(&p, &g, [32, 32]).unwrap();
        keep(&img, &format!("crop_rect_ball_{c}.png"));
        imgs.push(img);
    }
    let drawn = |img: &image::RgbaImage, x: u32, y: u32| img.get_pixel(x, y).0[..3].iter().any(|v| *v > 0);
    let mut left_changed = 0;
    for y in 0..32 {
        for x in 0..32 {
            let d = imgs[0].get_pixel(x, y).0.iter().zip(imgs[1].get_pixel(x, y).0).map(|(a, b)| a.abs_diff(b)).max().unwrap();
            if x < 16 && drawn(&imgs[0], x, y) && d > 10 {
                left_changed += 1;
            }
            if x >= 16 + 6 + 2 {
                assert!(d <= 2, "pixel ({x}, {y}) right of the region changed by {d}/255");
            }
        }
    }
    // The left half of the disc holds about π·12²/2 ≈ 226 pixels.
    assert!(left_changed > 150, "only {left_changed} pixels under the region changed");
}

/// GPU against the CPU oracle on the layered phantom, whole surface and a
/// screen rectangle, at several depths. The depths are not integers: on a
/// 1 mm grid many voxel-centre distances are (√16 = 4), and a sample at
/// exactly `crop_depth` may fall either way on GPU and CPU.
#[test]
fn curvilinear_crop_matches_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    for (name, crop) in [
        ("whole_2.3", "threshold = 0.3, crop_depth = 2.3"),
        ("whole_5.3", "threshold = 0.3, crop_depth = 5.3"),
        ("rect_4.3", "threshold = 0.3, crop_depth = 4.3, region = \"rect\", rect = [0.2, 0.3, 0.6, 0.7]"),
    ] {
        let g = graph_in(dir.path(), "g.toml", &graph("head.nii", SIDE, UPZ, 40, LAYERS, crop));
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        keep(&gpu, &format!("crop_{name}_gpu.png"));
        keep(&cpu, &format!("crop_{name}_cpu.png"));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "{name}: GPU and CPU reference differ by {d}/255");
    }
}

/// `crop_depth` is a uniform; the region and the threshold recompute the
/// depth volume and rewrite its texture. None builds a pipeline; each changes the image.
#[test]
fn crop_edits_build_no_pipeline() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    let mut g = graph_in(dir.path(), "g.toml", &graph("head.nii", SIDE, UPZ, 32, LAYERS, "threshold = 0.3, crop_depth = 1.0"));
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let mut last = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
    let edits: [(&str, Value, u64); 3] =
        [("crop_depth", Value::Float(5.0), 0), ("region", Value::Str("rect".into()), 1), ("threshold", Value::Float(0.55), 1)];
    for (name, v, recomputes) in edits {
        let before = prepared.as_ref().unwrap().derived_updates();
        g.node_mut(5).unwrap().params.insert(name.into(), v);
        r.sync(&mut prepared, &g, &reg).unwrap();
        let p = prepared.as_ref().unwrap();
        assert_eq!(p.derived_updates() - before, recomputes, "{name}: depth volume recomputed {} times", p.derived_updates() - before);
        let img = r.render_image(p, &g, [32, 32]).unwrap();
        assert_eq!(r.pipeline_builds(), builds, "editing {name} built a pipeline");
        assert!(max_diff(&img, &last) > 10, "editing {name} changed nothing");
        assert_edit_matches_fresh_prepare(&mut r, &g, &reg, &img, &last, &format!("editing {name}"));
        last = img;
    }
}
