//! Peeling composites (issue 7, Beyer §5.2 and opacity peeling): against the
//! CPU oracle, and on a head phantom (CT + MR of one head) whose brain must
//! show with no bone or skin in front of it from six directions; the T₁ and
//! T₂ extensions each have a phantom that fails without them.

use crate::common;
use common::*;
use volgraph::phantom::{HeadFeatures, head};

/// MR table: brain (0.55–0.65) red, scalp (0.9) green, the rest clear.
const MR_TF: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.47, 0.0, 0.0, 0.0, 0.0], [0.5, 1.0, 0.2, 0.2, 0.5], [0.7, 1.0, 0.2, 0.2, 0.5], [0.73, 0.0, 0.0, 0.0, 0.0], [0.82, 0.0, 0.0, 0.0, 0.0], [0.85, 0.2, 1.0, 0.2, 0.6], [1.0, 0.2, 1.0, 0.2, 0.6]], window_center = 0.5, window_width = 1.0";

fn write_head(dir: &std::path::Path, name: &str, features: HeadFeatures) {
    let (ct, mr) = head(48, 1.0, features);
    ct.write_nifti(&dir.join(format!("{name}_ct.nii"))).unwrap();
    mr.write_nifti(&dir.join(format!("{name}_mr.nii"))).unwrap();
}

/// Faint brain, clear scalp: rays cross the whole head, so the far bone matters.
const FAINT_TF: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.47, 0.0, 0.0, 0.0, 0.0], [0.5, 1.0, 0.2, 0.2, 0.03], [0.7, 1.0, 0.2, 0.2, 0.03], [0.73, 0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 0.0]], window_center = 0.5, window_width = 1.0";

fn graph(name: &str, eye: [f32; 3], up: [f32; 3], composite: &str, params: &str) -> String {
    graph_tf(name, eye, up, composite, params, MR_TF)
}

fn graph_tf(name: &str, eye: [f32; 3], up: [f32; 3], composite: &str, params: &str, tf: &str) -> String {
    let peel = composite == "composite.skull_peeling";
    let inputs = if peel { "in = 3, bone = 2" } else { "in = 3" };
    let ct = if peel { format!("[[node]]\nid = 2\nkind = \"volume\"\nparams = {{ file = \"{name}_ct.nii\" }}\n") } else { String::new() };
    format!(
        "[scene]\nsize = [40, 40]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"mm\"\njitter = false\n\
         [camera]\nprojection = \"orthographic\"\neye = {eye:?}\ntarget = [0.0, 0.0, 0.0]\nup = {up:?}\northo_height = 48.0\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"{name}_mr.nii\" }}\n\
         {ct}\
         [[node]]\nid = 4\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\nparams = {{ {tf} }}\n\
         [[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = {{ in = [4] }}\n\
         [[node]]\nid = 9\nkind = \"{composite}\"\ninputs = {{ {inputs} }}\nparams = {{ {params} }}\n"
    )
}

/// Red minus green at a pixel: > 0 where the brain shows, < 0 where skin does.
fn redness(img: &image::RgbaImage, x: u32, y: u32) -> i32 {
    let p = img.get_pixel(x, y).0;
    p[0] as i32 - p[1] as i32
}

const VIEWS: [([f32; 3], [f32; 3]); 6] = [
    ([80.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    ([-80.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    ([0.0, 80.0, 0.0], [0.0, 0.0, 1.0]),
    ([0.0, -80.0, 0.0], [0.0, 0.0, 1.0]),
    ([0.0, 0.0, 80.0], [0.0, 1.0, 0.0]),
    ([0.0, 0.0, -80.0], [0.0, 1.0, 0.0]),
];

#[test]
fn skull_peeling_shows_the_brain_from_six_directions_and_matches_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path(), "head", HeadFeatures::default());
    for (i, (eye, up)) in VIEWS.iter().enumerate() {
        let peeled = graph_in(dir.path(), "p.toml", &graph("head", *eye, *up, "composite.skull_peeling", ""));
        let (gpu, cpu) = gpu_and_reference(&mut r, &peeled, &reg);
        keep(&gpu, &format!("peel_skull_view{i}.png"));
        assert!(max_diff(&gpu, &cpu) <= 2, "view {i}: GPU and reference differ by {}/255", max_diff(&gpu, &cpu));
        let plain = graph_in(dir.path(), "f.toml", &graph("head", *eye, *up, "composite.front_to_back", ""));
        let p = r.prepare(&plain, &reg).unwrap();
        let dvr = r.render_image(&p, &plain, [40, 40]).unwrap();
        keep(&dvr, &format!("peel_plain_view{i}.png"));
        // 40 px over 48 mm: pixel centres within 12 mm of the axis look at the brain (radius 16.4 mm).
        let mut brain_pixels = 0;
        for y in 0..40 {
            for x in 0..40 {
                let (u, v) = ((x as f32 + 0.5) * 1.2 - 24.0, (y as f32 + 0.5) * 1.2 - 24.0);
                if (u * u + v * v).sqrt() < 12.0 {
                    assert!(redness(&gpu, x, y) > 60, "view {i}: pixel ({x}, {y}) is not brain: {:?}", gpu.get_pixel(x, y));
                    assert!(
                        dvr.get_pixel(x, y).0[1] > 100,
                        "view {i}: without peeling the skin shows at ({x}, {y}): {:?}",
                        dvr.get_pixel(x, y)
                    );
                    brain_pixels += 1;
                }
            }
        }
        assert!(brain_pixels > 250);
    }
}

#[test]
fn t1_keeps_the_brain_where_no_bone_covers_it() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path(), "crani", HeadFeatures { craniotomy: true, ..Default::default() });
    let eye = [80.0, 0.0, 0.0];
    let up = [0.0, 0.0, 1.0];
    let with = graph_in(dir.path(), "with.toml", &graph_tf("crani", eye, up, "composite.skull_peeling", "t1 = 20.0", FAINT_TF));
    let (gpu, cpu) = gpu_and_reference(&mut r, &with, &reg);
    keep(&gpu, "peel_t1_on.png");
    assert!(max_diff(&gpu, &cpu) <= 2);
    let without = graph_in(dir.path(), "without.toml", &graph_tf("crani", eye, up, "composite.skull_peeling", "t1 = 0.0", FAINT_TF));
    let (off, off_cpu) = gpu_and_reference(&mut r, &without, &reg);
    keep(&off, "peel_t1_off.png");
    assert!(max_diff(&off, &off_cpu) <= 2);
    // The hole is a 30° cone around +x: seen from +x, the centre pixels look through it.
    for (x, y) in [(19, 19), (20, 20), (19, 21), (21, 19)] {
        assert!(gpu.get_pixel(x, y).0[0] > 80, "T1 on: the brain shows through the craniotomy at ({x}, {y}): {:?}", gpu.get_pixel(x, y));
        assert!(off.get_pixel(x, y).0[0] < 30, "T1 off: the far bone resets the brain away at ({x}, {y}): {:?}", off.get_pixel(x, y));
    }
}

#[test]
fn t2_merges_the_skull_base_pieces() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path(), "base", HeadFeatures { skull_base: true, ..Default::default() });
    let eye = [0.0, 0.0, -80.0];
    let up = [0.0, 1.0, 0.0];
    let with = graph_in(dir.path(), "with.toml", &graph("base", eye, up, "composite.skull_peeling", "t2 = 8.0"));
    let (gpu, cpu) = gpu_and_reference(&mut r, &with, &reg);
    keep(&gpu, "peel_t2_on.png");
    assert!(max_diff(&gpu, &cpu) <= 2);
    let without = graph_in(dir.path(), "without.toml", &graph("base", eye, up, "composite.skull_peeling", "t2 = 0.0"));
    let (off, off_cpu) = gpu_and_reference(&mut r, &without, &reg);
    keep(&off, "peel_t2_off.png");
    assert!(max_diff(&off, &off_cpu) <= 2);
    for (x, y) in [(20, 20), (18, 22), (22, 18)] {
        assert!(redness(&gpu, x, y) > 60, "T2 on: brain under the skull base at ({x}, {y}): {:?}", gpu.get_pixel(x, y));
        assert!(redness(&off, x, y) < 0, "T2 off: the tissue between the bone pieces hides it at ({x}, {y}): {:?}", off.get_pixel(x, y));
    }
}

#[test]
fn opacity_peeling_layers_match_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path(), "head", HeadFeatures::default());
    let mut images = Vec::new();
    for layer in 0..3 {
        let g = graph_in(
            dir.path(),
            "op.toml",
            &graph(
                "head",
                [50.0, -60.0, 40.0],
                [0.0, 0.0, 1.0],
                "composite.opacity_peeling",
                &format!("layer = {layer}, high = 0.5, low = 0.05"),
            ),
        );
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        keep(&gpu, &format!("peel_opacity_layer{layer}.png"));
        assert!(max_diff(&gpu, &cpu) <= 2, "layer {layer}: GPU and reference differ by {}/255", max_diff(&gpu, &cpu));
        images.push(gpu);
    }
    // Layer 0 is the skin (green); layer 1 peels it and shows the brain (red).
    assert!(redness(&images[0], 20, 20) < 0, "layer 0 is skin: {:?}", images[0].get_pixel(20, 20));
    assert!(redness(&images[1], 20, 20) > 60, "layer 1 is brain: {:?}", images[1].get_pixel(20, 20));
    assert!(max_diff(&images[1], &images[2]) > 30, "layer 2 differs from layer 1");
}

/// Whitish (bone) pixels: green close to red, and bright. Tissue is red.
fn bone_pixels(img: &image::RgbaImage) -> usize {
    img.pixels().filter(|p| p.0[0] > 60 && p.0[1] as u32 * 10 > p.0[0] as u32 * 8).count()
}

/// Red (soft tissue) pixels.
fn tissue_pixels(img: &image::RgbaImage) -> usize {
    img.pixels().filter(|p| p.0[0] > 60 && (p.0[1] as u32 * 10) < p.0[0] as u32 * 7).count()
}

#[test]
fn real_ct_skull_peeling_removes_the_skull_in_front_of_the_brain() {
    // The real CT is fetched on demand into the git-ignored data-extra/.
    let ct = root().join("data-extra/invesalius/cranium.nhdr");
    if !ct.exists() {
        cannot_run(format!("{} is absent (scripts/fetch-real-ct.sh fetches it)", ct.display()));
        return;
    }
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let text = std::fs::read_to_string(root().join("graphs/skull_peeling_ct.toml")).unwrap();
    let text =
        text.replace("../data-extra/invesalius/cranium.nhdr", &ct.display().to_string()).replace("size = [320, 320]", "size = [48, 48]");
    let plain_text = text
        .replace("composite.skull_peeling", "composite.front_to_back")
        .replace(", bone = 1", "")
        .replace("params = { bone_threshold = 400.0, skin_threshold = -400.0, t1 = 20.0, t2 = 8.0 }", "");
    let dir = tempfile::tempdir().unwrap();
    let peeled = graph_in(dir.path(), "peeled.toml", &text);
    let (gpu, cpu) = gpu_and_reference(&mut r, &peeled, &reg);
    keep(&gpu, "peel_real_ct.png");
    let plain = graph_in(dir.path(), "plain.toml", &plain_text);
    let (dvr, dvr_cpu) = gpu_and_reference(&mut r, &plain, &reg);
    keep(&dvr, "peel_real_ct_plain.png");
    // The tolerance of graphs_render: at most 0.5 % of the pixels over 2/255, none over 8/255.
    for (name, gpu, cpu) in [("peeled", &gpu, &cpu), ("plain", &dvr, &dvr_cpu)] {
        let outliers = gpu
            .as_raw()
            .chunks(4)
            .zip(cpu.as_raw().chunks(4))
            .filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.abs_diff(*y) > 2))
            .count();
        eprintln!("{name}: {outliers} pixels over 2/255, max {}", max_diff(gpu, cpu));
        assert!(
            max_diff(gpu, cpu) <= 8 && outliers * 200 <= 48 * 48,
            "{name}: GPU vs reference: {outliers} pixels over 2/255, max {}",
            max_diff(gpu, cpu)
        );
    }
    let (bone_plain, bone_peeled) = (bone_pixels(&dvr), bone_pixels(&gpu));
    let (tissue_plain, tissue_peeled) = (tissue_pixels(&dvr), tissue_pixels(&gpu));
    eprintln!("bone pixels: plain {bone_plain}, peeled {bone_peeled}; tissue pixels: plain {tissue_plain}, peeled {tissue_peeled}");
    // Plain DVR shows the skull over much of the head; peeled, the brain.
    assert!(bone_plain > 300, "plain DVR should show the skull: {bone_plain} bone pixels");
    assert!(bone_peeled * 4 < bone_plain, "peeling should remove most of the skull: {bone_peeled} of {bone_plain} bone pixels left");
    assert!(tissue_peeled > tissue_plain + 200, "peeling should reveal tissue: {tissue_peeled} vs {tissue_plain}");
}

/// A click picks what the pixel shows: with the skull peeled, the brain's
/// surface (radius 16.4 mm; the pick is where the pixel becomes half as
/// opaque as it ends, a sample or three into the half-transparent brain); in
/// plain front-to-back rendering, the scalp (21.6 mm). The bone between
/// (17.3–19.4 mm) is never picked.
#[test]
fn picking_through_skull_peeling_lands_on_the_brain() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path(), "head", HeadFeatures::default());
    let eye = [80.0, 0.0, 0.0];
    let up = [0.0, 0.0, 1.0];
    let mut picked = Vec::new();
    for composite in ["composite.skull_peeling", "composite.front_to_back"] {
        let g = graph_in(dir.path(), "g.toml", &graph("head", eye, up, composite, ""));
        let p = r.prepare(&g, &reg).unwrap();
        let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
        // Pixel (20, 20) of 40 over 48 mm: the ray 0.6 mm off the axis.
        let at = volgraph::reference::pick(&g, &reg, p.plan(), &vols, g.scene.size, [20, 20]).unwrap();
        picked.push(at.unwrap_or_else(|| panic!("{composite}: nothing picked")));
    }
    let (peeled, plain) = (picked[0], picked[1]);
    assert!((14.4..=16.9).contains(&peeled.x), "peeled: picked {peeled:?}, the brain starts at x = 16.4");
    assert!((20.5..=22.0).contains(&plain.x), "plain: picked {plain:?}, the scalp starts at x = 21.6");
}
