//! View-independent skull peeling (Beyer §5.2, last paragraph): the
//! `pass.skull_mask` volume pass on the small head phantom (48³, 1 mm) —
//! the GPU mask against the CPU oracle's, the mask against the phantom's
//! anatomy from a lateral capture, the view-independent property (the mask
//! stays bit-identical when the scene camera turns, and the image from a new
//! view matches the oracle rendered with the oracle's mask), edits (the
//! scene camera recomputes nothing, the capture view recomputes without a
//! pipeline), the `file` save / load / stale paths, and bad input.

use crate::common;
use common::*;
use volgraph::diag::Code;
use volgraph::phantom::{HeadFeatures, head};
use volgraph::value::Value;
use volgraph::volume::Volume;

/// MR table: brain (0.55–0.65) red, scalp (0.9) green, the rest clear.
const MR_TF: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.47, 0.0, 0.0, 0.0, 0.0], [0.5, 1.0, 0.2, 0.2, 0.5], [0.7, 1.0, 0.2, 0.2, 0.5], [0.73, 0.0, 0.0, 0.0, 0.0], [0.82, 0.0, 0.0, 0.0, 0.0], [0.85, 0.2, 1.0, 0.2, 0.6], [1.0, 0.2, 1.0, 0.2, 0.6]], window_center = 0.5, window_width = 1.0";

/// A lateral capture from +x, orthographic, covering the whole head at 40² pixels.
const LATERAL: &str = "projection = \"orthographic\", eye = [80.0, 0.0, 0.0], center = [0.0, 0.0, 0.0], up = [0.0, 0.0, 1.0], ortho_height = 48.0, width = 40, height = 40";

fn write_head(dir: &std::path::Path) {
    let (ct, mr) = head(48, 1.0, HeadFeatures::default());
    ct.write_nifti(&dir.join("head_ct.nii")).unwrap();
    mr.write_nifti(&dir.join("head_mr.nii")).unwrap();
}

/// The MR with the mask's voxels clipped away, seen orthographically from `eye`.
fn graph(eye: [f32; 3], up: [f32; 3], capture: &str) -> String {
    format!(
        "[scene]\nsize = [40, 40]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"mm\"\njitter = false\n\
         [camera]\nprojection = \"orthographic\"\neye = {eye:?}\ntarget = [0.0, 0.0, 0.0]\nup = {up:?}\northo_height = 48.0\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"head_mr.nii\" }}\n\
         [[node]]\nid = 2\nkind = \"volume\"\nparams = {{ file = \"head_ct.nii\" }}\n\
         [[node]]\nid = 3\nkind = \"pass.skull_mask\"\ninputs = {{ bone = 2, mr = 1 }}\nparams = {{ {capture} }}\n\
         [[node]]\nid = 4\nkind = \"clip.mask\"\ninputs = {{ in = 1, mask = 3 }}\n\
         [[node]]\nid = 5\nkind = \"classify.lut1d\"\ninputs = {{ in = 4 }}\nparams = {{ {MR_TF} }}\n\
         [[node]]\nid = 6\nkind = \"combine.linear\"\ninputs = {{ in = [5] }}\n\
         [[node]]\nid = 7\nkind = \"composite.front_to_back\"\ninputs = {{ in = 6 }}\n"
    )
}

/// The mask the renderer holds for the graph's (only) pass.
fn gpu_mask(p: &volgraph::render::Prepared) -> Vec<f32> {
    p.volumes[p.plan().volume_passes[0].slot].frame_f32(0)
}

/// The oracle's mask for the graph's pass.
fn oracle_mask(p: &volgraph::render::Prepared, g: &volgraph::graph::SceneGraph, reg: &volgraph::registry::Registry) -> Volume {
    let vols: Vec<&Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    volgraph::reference::volume_pass(g, reg, p.plan(), &vols, p.plan().volume_passes[0].node).unwrap()
}

/// World position (mm) of voxel i of the 48³ phantom (centred, 1 mm).
fn world(i: usize) -> glam::Vec3 {
    glam::Vec3::new((i % 48) as f32 - 23.5, ((i / 48) % 48) as f32 - 23.5, (i / 2304) as f32 - 23.5)
}

fn redness(img: &image::RgbaImage, x: u32, y: u32) -> i32 {
    let p = img.get_pixel(x, y).0;
    p[0] as i32 - p[1] as i32
}

/// (a) GPU vs oracle: identical but for voxels within rounding of the
/// shadow-map test (at most 0.5 %); and (b) the anatomy from a lateral
/// capture: scalp and skull on the capture side are peeled, the brain and
/// the far side's skull are not.
#[test]
fn the_mask_matches_the_oracle_and_the_anatomy() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let g = graph_in(dir.path(), "g.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], LATERAL));
    let p = r.prepare(&g, &reg).unwrap();
    let gpu = gpu_mask(&p);
    let cpu = oracle_mask(&p, &g, &reg).frame_f32(0);
    assert_eq!(gpu.len(), 48 * 48 * 48);
    let differ = gpu.iter().zip(&cpu).filter(|(a, b)| a != b).count();
    let peeled = gpu.iter().filter(|v| **v == 1.0).count();
    eprintln!("{peeled} voxels peeled, {differ} differ from the oracle");
    assert!(gpu.iter().all(|v| *v == 0.0 || *v == 1.0), "the mask is binary");
    assert!(differ * 200 <= gpu.len(), "{differ} voxels differ from the oracle (more than 0.5 %)");
    assert!(peeled > 5000, "only {peeled} voxels are peeled");
    // Brain: radius 16.4 mm; CSF to 17.3, bone to 19.4, scalp to 21.6.
    let (mut side, mut brain, mut far) = (0, 0, 0);
    for (i, m) in gpu.iter().enumerate() {
        let w = world(i);
        let (rad, rho) = (w.length(), (w.y * w.y + w.z * w.z).sqrt());
        if rho < 6.0 && w.x > 0.0 && (18.5..21.2).contains(&rad) {
            assert_eq!(*m, 1.0, "capture-side skull/scalp voxel at {w} is not peeled");
            side += 1;
        }
        if rad < 15.0 {
            assert_eq!(*m, 0.0, "brain voxel at {w} is peeled");
            brain += 1;
        }
        if rho < 6.0 && w.x < 0.0 && rad > 17.5 {
            assert_eq!(*m, 0.0, "far-side voxel at {w} is peeled");
            far += 1;
        }
    }
    assert!(side > 100 && brain > 10000 && far > 200, "{side} / {brain} / {far} voxels checked");
}

/// (c) The mask belongs to the head, not to the view: computed with the
/// scene camera at A, kept when it turns to B, and recomputed from scratch
/// at B, it is the same voxels; the image at B matches the oracle rendered
/// with the oracle's own mask. Seen along the capture direction the brain
/// shows (as skull peeling would); from the opposite side the head is whole.
#[test]
fn the_mask_stays_with_the_head_when_the_view_turns() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let views: [([f32; 3], [f32; 3]); 4] = [
        ([0.0, -80.0, 0.0], [0.0, 0.0, 1.0]),
        ([50.0, -45.0, 40.0], [0.0, 0.0, 1.0]),
        ([80.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([-80.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    ];
    let mut g = graph_in(dir.path(), "g.toml", &graph(views[0].0, views[0].1, LATERAL));
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let at_a = gpu_mask(prepared.as_ref().unwrap());
    let mut images = Vec::new();
    for (i, (eye, up)) in views.iter().enumerate() {
        g.camera.eye = *eye;
        g.camera.up = *up;
        r.sync(&mut prepared, &g, &reg).unwrap();
        let p = prepared.as_ref().unwrap();
        assert_eq!(gpu_mask(p), at_a, "view {i}: the mask changed with the camera");
        let fresh = graph_in(dir.path(), "b.toml", &graph(*eye, *up, LATERAL));
        let q = r.prepare(&fresh, &reg).unwrap();
        assert_eq!(gpu_mask(&q), at_a, "view {i}: a mask computed afresh there differs");
        let gpu = r.render_image(p, &g, [40, 40]).unwrap();
        let mut vols: Vec<Volume> = p.volumes.iter().map(|v| v.as_ref().clone()).collect();
        vols[p.plan().volume_passes[0].slot] = oracle_mask(p, &g, &reg);
        let refs: Vec<&Volume> = vols.iter().collect();
        let cpu = volgraph::reference::to_image(&volgraph::reference::render(&g, &reg, p.plan(), &refs, [40, 40]).unwrap(), [40, 40]);
        keep(&gpu, &format!("skull_mask_view{i}.png"));
        keep(&cpu, &format!("skull_mask_view{i}_cpu.png"));
        assert!(max_diff(&gpu, &cpu) <= 2, "view {i}: GPU and oracle differ by {}/255", max_diff(&gpu, &cpu));
        images.push(gpu);
    }
    // The unpeeled head: a clip threshold no mask value exceeds (a uniform).
    g.node_mut(4).unwrap().params.insert("threshold".into(), Value::Float(2.0));
    let mut whole = Vec::new();
    for (eye, up) in [views[2], views[3], views[0]] {
        g.camera.eye = eye;
        g.camera.up = up;
        r.sync(&mut prepared, &g, &reg).unwrap();
        whole.push(r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap());
    }
    for (x, y) in [(20, 20), (17, 22), (23, 18)] {
        assert!(redness(&images[2], x, y) > 60, "along the capture view the brain shows at ({x}, {y}): {:?}", images[2].get_pixel(x, y));
        assert!(
            redness(&images[2], x, y) > redness(&whole[0], x, y) + 60,
            "unpeeled, the skin shows at ({x}, {y}): {:?}",
            whole[0].get_pixel(x, y)
        );
        let far = images[3].get_pixel(x, y).0.iter().zip(whole[1].get_pixel(x, y).0).map(|(a, b)| a.abs_diff(b)).max().unwrap();
        assert!(far <= 2, "from the far side the head is as unpeeled at ({x}, {y}): {far}/255 apart");
    }
    // From the front, the window is the head's right half (+x is image
    // right); its left half is as unpeeled.
    assert!(
        redness(&images[0], 32, 20) > redness(&whole[2], 32, 20) + 60,
        "front view, right side: brain {:?}",
        images[0].get_pixel(32, 20)
    );
    let left = images[0].get_pixel(8, 20).0.iter().zip(whole[2].get_pixel(8, 20).0).map(|(a, b)| a.abs_diff(b)).max().unwrap();
    assert!(left <= 2, "front view, left side: {left}/255 from the unpeeled head");
}

/// (d) Turning the scene camera builds nothing and recomputes nothing;
/// editing the capture view (by hand, or "Capture mask from this view")
/// recomputes the mask on the GPU and builds no pipeline.
#[test]
fn camera_moves_recompute_nothing_capture_edits_recompute_the_mask() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let mut g = graph_in(dir.path(), "g.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], LATERAL));
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let computes = prepared.as_ref().unwrap().mask_computes();
    assert_eq!(computes, 1);
    // The mask slot is derived by its pass alone, never by the CPU's crop derivation.
    assert_eq!(prepared.as_ref().unwrap().derived_updates(), 0, "a CPU derivation ran on the mask slot");
    let first = gpu_mask(prepared.as_ref().unwrap());
    g.camera.eye = [60.0, -50.0, 20.0];
    r.sync(&mut prepared, &g, &reg).unwrap();
    r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    assert_eq!(prepared.as_ref().unwrap().mask_computes(), computes, "moving the camera recomputed the mask");
    assert_eq!(prepared.as_ref().unwrap().derived_updates(), 0, "moving the camera ran a CPU derivation on the mask slot");
    assert_eq!(r.pipeline_builds(), builds, "moving the camera built a pipeline");
    // The capture view from above instead of the side.
    g.node_mut(3).unwrap().params.insert("eye".into(), Value::List(vec![Value::Float(0.0), Value::Float(0.0), Value::Float(80.0)]));
    g.node_mut(3).unwrap().params.insert("up".into(), Value::List(vec![Value::Float(0.0), Value::Float(1.0), Value::Float(0.0)]));
    r.sync(&mut prepared, &g, &reg).unwrap();
    let p = prepared.as_ref().unwrap();
    assert_eq!(p.mask_computes(), computes + 1, "editing the capture view did not recompute the mask");
    assert_eq!(r.pipeline_builds(), builds, "editing the capture view built a pipeline");
    let from_top = gpu_mask(p);
    assert_ne!(from_top, first);
    // The top of the head is peeled now, the +x side is not.
    let at = |w: [f32; 3]| {
        let i = |c: f32| (c + 23.5).round() as usize;
        from_top[i(w[0]) + 48 * (i(w[1]) + 48 * i(w[2]))]
    };
    assert_eq!(at([0.5, 0.5, 19.5]), 1.0);
    assert_eq!(at([19.5, 0.5, 0.5]), 0.0);
    // "Capture mask from this view": the scene camera into the capture parameters.
    assert!(volgraph::mask::capture_view(&mut g, 3));
    r.sync(&mut prepared, &g, &reg).unwrap();
    let p = prepared.as_ref().unwrap();
    assert_eq!(p.mask_computes(), computes + 2);
    assert_eq!(r.pipeline_builds(), builds, "capturing the view built a pipeline");
    let q = r.prepare(&graph_in(dir.path(), "c.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], "projection = \"orthographic\", eye = [60.0, -50.0, 20.0], center = [0.0, 0.0, 0.0], up = [0.0, 0.0, 1.0], ortho_height = 48.0, width = 40, height = 40")), &reg).unwrap();
    assert_eq!(gpu_mask(p), gpu_mask(&q), "the captured view is the camera's");
    assert!(!volgraph::mask::capture_view(&mut g, 3), "capturing the same view again changes nothing");
}

/// (e) With `file` set the mask is written (NIfTI, its key in `descrip`),
/// loaded instead of recomputed while the key matches, and recomputed and
/// rewritten when it is stale.
#[test]
fn the_mask_file_is_saved_loaded_and_refreshed() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let capture = format!("{LATERAL}, file = \"masks/lateral.nii.gz\"");
    std::fs::create_dir(dir.path().join("masks")).unwrap();
    let file = dir.path().join("masks/lateral.nii.gz");
    let g = graph_in(dir.path(), "g.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], &capture));
    let p = r.prepare(&g, &reg).unwrap();
    assert_eq!((p.mask_computes(), p.mask_loads()), (1, 0));
    assert!(file.exists(), "the mask was not written");
    let saved = volgraph::volume::load(&file).unwrap();
    assert_eq!(saved.frame_f32(0), gpu_mask(&p), "the file holds another mask");
    assert_eq!(saved.dims, [48, 48, 48]);
    assert_eq!(std::fs::read_dir(dir.path().join("masks")).unwrap().count(), 1, "a temporary file was left behind");
    // A new session loads it.
    let mut r2 = renderer().unwrap();
    let q = r2.prepare(&g, &reg).unwrap();
    assert_eq!((q.mask_computes(), q.mask_loads()), (0, 1), "the saved mask was not loaded");
    assert_eq!(gpu_mask(&q), gpu_mask(&p));
    let img_loaded = r2.render_image(&q, &g, [40, 40]).unwrap();
    let img_computed = r.render_image(&p, &g, [40, 40]).unwrap();
    assert_eq!(max_diff(&img_loaded, &img_computed), 0);
    // Another tissue threshold: the file is stale, recomputed and rewritten.
    let stale_capture = format!("{capture}, tissue = 0.25");
    let g2 = graph_in(dir.path(), "g.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], &stale_capture));
    let before = std::fs::read(&file).unwrap();
    let s = r2.prepare(&g2, &reg).unwrap();
    assert_eq!((s.mask_computes(), s.mask_loads()), (1, 0), "a stale file was loaded");
    assert_ne!(std::fs::read(&file).unwrap(), before, "the stale file was not rewritten");
    assert_ne!(gpu_mask(&s), gpu_mask(&p), "the CSF counts as tissue now: less is peeled");
    assert_eq!(volgraph::volume::load(&file).unwrap().frame_f32(0), gpu_mask(&s));
    let t = renderer().unwrap().prepare(&g2, &reg).unwrap();
    assert_eq!((t.mask_computes(), t.mask_loads()), (0, 1));
}

/// (f) Bad input: a capture size of 0 is an out-of-range parameter on the
/// node; a mask file on another grid, or a file that is no volgraph mask
/// (left untouched), is an error naming the file and the node.
#[test]
fn bad_capture_sizes_and_mask_files_are_typed_errors() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let zero = graph_in(dir.path(), "z.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], "width = 0, height = 40"));
    let Err(volgraph::render::RenderError::Graph(d)) = r.prepare(&zero, &reg) else { panic!("a capture width of 0 was accepted") };
    assert!(d.0.iter().any(|x| x.code == Code::ParamOutOfRange && x.node == Some(3) && x.message.contains("width")), "{d}");

    // A volgraph mask of a 32³ grid where the 48³ MR's should be.
    let small = volgraph::phantom::Phantom::centred([32, 32, 32], [1.0; 3]);
    small.write_nifti(&dir.path().join("small.nii")).unwrap();
    let grid = volgraph::volume::load(&dir.path().join("small.nii")).unwrap();
    let g = graph_in(dir.path(), "g.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], &format!("{LATERAL}, file = \"wrong.nii\"")));
    volgraph::mask::write_stored(&g, 3, &dir.path().join("wrong.nii"), &grid, "0123").unwrap();
    let Err(volgraph::render::RenderError::Graph(d)) = r.prepare(&g, &reg) else { panic!("a mask of the wrong grid was accepted") };
    let e = &d.0[0];
    assert_eq!((e.code, e.node), (Code::MaskFileOtherGrid, Some(3)), "{d}");
    assert!(e.message.contains("wrong.nii") && e.message.contains("32×32×32") && e.message.contains("48×48×48"), "{}", e.message);

    // Not a volgraph mask: refused, and not overwritten.
    let g = graph_in(dir.path(), "h.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], &format!("{LATERAL}, file = \"head_ct.nii\"")));
    let before = std::fs::read(dir.path().join("head_ct.nii")).unwrap();
    let Err(volgraph::render::RenderError::Graph(d)) = r.prepare(&g, &reg) else { panic!("a CT was taken for a mask") };
    assert_eq!((d.0[0].code, d.0[0].node), (Code::MaskFileUnreadable, Some(3)), "{d}");
    assert!(d.0[0].message.contains("head_ct.nii"), "{}", d.0[0].message);
    assert_eq!(std::fs::read(dir.path().join("head_ct.nii")).unwrap(), before, "the CT was overwritten");

    // A pass's mask cannot be a chain's volume.
    let text = graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], LATERAL)
        .replace("kind = \"clip.mask\"\ninputs = { in = 1, mask = 3 }", "kind = \"clip.mask\"\ninputs = { in = 3, mask = 3 }");
    let bad = graph_in(dir.path(), "p.toml", &text);
    let Err(volgraph::render::RenderError::Graph(d)) = r.prepare(&bad, &reg) else { panic!("a mask as a chain volume was accepted") };
    assert!(d.0.iter().any(|x| x.code == Code::PassVolumeMisused), "{d}");
}

/// On a GPU memory budget the head is drawn a level coarser: the pass's
/// mask is computed on the coarse grid (its slot's), matches the oracle's
/// mask of the coarse volumes, and the image matches the oracle's.
#[test]
fn on_a_small_budget_the_mask_is_computed_on_the_coarser_level() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let g = graph_in(dir.path(), "g.toml", &graph([0.0, -80.0, 0.0], [0.0, 0.0, 1.0], LATERAL));
    // Full: two float volumes and a float mask, 3 × 4 × 48³ bytes; room for a quarter of it.
    r.budget = Some(3 * 4 * 48 * 48 * 48 / 4);
    let p = r.prepare(&g, &reg).unwrap();
    assert!(p.levels().iter().all(|f| *f == [2, 2, 2]), "{:?}", p.levels());
    let gpu = gpu_mask(&p);
    let cpu = oracle_mask(&p, &g, &reg);
    assert_eq!(cpu.dims, [24, 24, 24]);
    assert_eq!(gpu.len(), 24 * 24 * 24);
    let differ = gpu.iter().zip(&cpu.frame_f32(0)).filter(|(a, b)| a != b).count();
    assert!(differ * 100 <= gpu.len(), "{differ} voxels differ from the oracle");
    assert!(gpu.iter().filter(|v| **v == 1.0).count() > 500, "hardly anything is peeled");
    drop(p);
    let (img, reference) = gpu_and_reference(&mut r, &g, &reg);
    keep(&img, "skull_mask_coarse_gpu.png");
    let d = max_diff(&img, &reference);
    assert!(d <= 2, "GPU and CPU reference differ by {d}/255 at the coarse level");
}
