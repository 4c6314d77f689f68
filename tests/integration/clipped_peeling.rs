//! Clipped skull peeling (Beyer §5.2, `composite.clipped_skull_peeling`) on
//! a small head phantom (a registered CT in HU and MR): GPU against the CPU
//! oracle, and each of the three pixel regions against an independent
//! render — outside the incision the plain unshaded MR, inside it the CT
//! from its first bone sample on, inside the bone removal
//! `composite.skull_peeling`'s image; a bone removal outside the incision
//! changes nothing (the stencil); editing a polygon builds no pipeline; bad
//! polygons and rgba inputs are typed errors naming the node.

use crate::common;
use common::*;
use volgraph::diag::Code;
use volgraph::phantom::{HeadFeatures, head};
use volgraph::value::Value;

/// MR table: brain (0.55–0.65) red, scalp (0.9) green, the rest clear.
const MR_TF: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.47, 0.0, 0.0, 0.0, 0.0], [0.5, 1.0, 0.2, 0.2, 0.5], [0.7, 1.0, 0.2, 0.2, 0.5], [0.73, 0.0, 0.0, 0.0, 0.0], [0.82, 0.0, 0.0, 0.0, 0.0], [0.85, 0.2, 1.0, 0.2, 0.6], [1.0, 0.2, 1.0, 0.2, 0.6]], window_center = 0.5, window_width = 1.0";

/// CT over [-1000, 2000] HU: soft tissue (scalp 30, CSF 10, brain 40 HU)
/// green and dense, nothing from 200 to 1000 HU, bone blue-white and opaque
/// from 1100 HU.
const CT_SKIN_TF: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.3, 0.0, 0.0, 0.0, 0.0], [0.33, 0.2, 1.0, 0.2, 0.8], [0.36, 0.2, 1.0, 0.2, 0.8], [0.4, 0.0, 0.0, 0.0, 0.0], [0.667, 0.0, 0.0, 0.0, 0.0], [0.7, 0.8, 0.85, 1.0, 1.0], [1.0, 0.8, 0.85, 1.0, 1.0]], window_center = 500.0, window_width = 3000.0";
/// The same table with the soft tissue clear: equal to it above 1000 HU.
const CT_BONE_TF: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.667, 0.0, 0.0, 0.0, 0.0], [0.7, 0.8, 0.85, 1.0, 1.0], [1.0, 0.8, 0.85, 1.0, 1.0]], window_center = 500.0, window_width = 3000.0";

/// Normalized image coordinates, y down; vertices off the pixel grid so no
/// pixel centre lies on an edge.
const INCISION: [[f64; 2]; 6] = [[0.23, 0.21], [0.71, 0.24], [0.81, 0.55], [0.66, 0.79], [0.31, 0.77], [0.19, 0.49]];
const BONE_REMOVAL: [[f64; 2]; 5] = [[0.38, 0.36], [0.61, 0.37], [0.64, 0.58], [0.47, 0.66], [0.36, 0.55]];
/// Over the head's lower left, outside the incision.
const ASIDE: [[f64; 2]; 3] = [[0.12, 0.62], [0.28, 0.84], [0.12, 0.84]];

fn write_head(dir: &std::path::Path) {
    let (ct, mr) = head(48, 1.0, HeadFeatures::default());
    ct.write_nifti(&dir.join("head_ct.nii")).unwrap();
    mr.write_nifti(&dir.join("head_mr.nii")).unwrap();
}

fn poly(pts: &[[f64; 2]]) -> String {
    format!("[{}]", pts.iter().map(|p| format!("[{:?}, {:?}]", p[0], p[1])).collect::<Vec<_>>().join(", "))
}

/// Scene, camera (orthographic, from the patient's left) and the volumes
/// (MR node 1, CT node 2; the CT's and MR's grids are one, so every graph
/// samples the same points).
fn head_graph(nodes: &str) -> String {
    let mut text = format!(
        "[scene]\nsize = [40, 40]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.5\nstep_unit = \"mm\"\n\
         [camera]\nprojection = \"orthographic\"\neye = [-80.0, 0.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\northo_height = 48.0\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"head_mr.nii\" }}\n\
         [[node]]\nid = 2\nkind = \"volume\"\nparams = {{ file = \"head_ct.nii\" }}\n{nodes}"
    );
    // A graph that does not read one of them leaves it out.
    for (id, file) in [(1, "head_mr.nii"), (2, "head_ct.nii")] {
        if !nodes.contains(&format!("in = {id}")) && !nodes.contains(&format!("bone = {id}")) {
            text = text.replace(&format!("[[node]]\nid = {id}\nkind = \"volume\"\nparams = {{ file = \"{file}\" }}\n"), "");
        }
    }
    text
}

/// MR → lut1d (4) → phong (5) → combine (3) → the composite; CT → lut1d (6) → phong (7).
fn clipped(incision: &[[f64; 2]], bone_removal: &[[f64; 2]]) -> String {
    head_graph(&format!(
        "[[node]]\nid = 4\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\nparams = {{ {MR_TF} }}\n\
         [[node]]\nid = 5\nkind = \"shade.phong\"\ninputs = {{ in = 4 }}\n\
         [[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = {{ in = [5] }}\n\
         [[node]]\nid = 6\nkind = \"classify.lut1d\"\ninputs = {{ in = 2 }}\nparams = {{ {CT_SKIN_TF} }}\n\
         [[node]]\nid = 7\nkind = \"shade.phong\"\ninputs = {{ in = 6 }}\n\
         [[node]]\nid = 9\nkind = \"composite.clipped_skull_peeling\"\ninputs = {{ in = 3, bone = 2, outside = 4, skull = 7 }}\n\
         params = {{ incision = {}, bone_removal = {} }}\n",
        poly(incision),
        poly(bone_removal)
    ))
}

/// One chain into `combine.linear` and `composite`.
fn single(volume: u32, tf: &str, shaded: bool, composite: &str) -> String {
    let (end, phong) = if shaded { (5, "[[node]]\nid = 5\nkind = \"shade.phong\"\ninputs = { in = 4 }\n") } else { (4, "") };
    let bone = if composite == "composite.skull_peeling" { ", bone = 2" } else { "" };
    head_graph(&format!(
        "[[node]]\nid = 4\nkind = \"classify.lut1d\"\ninputs = {{ in = {volume} }}\nparams = {{ {tf} }}\n{phong}\
         [[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = {{ in = [{end}] }}\n\
         [[node]]\nid = 9\nkind = \"{composite}\"\ninputs = {{ in = 3{bone} }}\n"
    ))
}

/// Even-odd rule in f64 with the textbook division; `None` for a pixel
/// centre within 0.05 px of an edge (left to rounding).
fn inside(pts: &[[f64; 2]], x: u32, y: u32) -> Option<bool> {
    let (px, py) = ((x as f64 + 0.5) / 40.0, (y as f64 + 0.5) / 40.0);
    let mut c = false;
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + pts.len() - 1) % pts.len()]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let t = (((px - a[0]) * ex + (py - a[1]) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
        if ((a[0] + t * ex - px).powi(2) + (a[1] + t * ey - py).powi(2)).sqrt() * 40.0 < 0.05 {
            return None;
        }
        if (a[1] > py) != (b[1] > py) && px < a[0] + (py - a[1]) * ex / ey {
            c = !c;
        }
    }
    Some(c)
}

fn pixel_diff(a: &image::RgbaImage, b: &image::RgbaImage, x: u32, y: u32) -> u8 {
    a.get_pixel(x, y).0.iter().zip(b.get_pixel(x, y).0).map(|(p, q)| p.abs_diff(q)).max().unwrap()
}

#[test]
fn each_region_renders_its_own_mode_and_matches_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let g = graph_in(dir.path(), "clipped.toml", &clipped(&INCISION, &BONE_REMOVAL));
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "clipped_peeling.png");
    keep(&cpu, "clipped_peeling_reference.png");
    assert!(max_diff(&gpu, &cpu) <= 2, "GPU and reference differ by {}/255", max_diff(&gpu, &cpu));

    let render = |r: &mut volgraph::render::Renderer, name: &str, text: &str| {
        let g = graph_in(dir.path(), name, text);
        let p = r.prepare(&g, &reg).unwrap();
        let img = r.render_image(&p, &g, [40, 40]).unwrap();
        keep(&img, &format!("clipped_peeling_{}.png", name.trim_end_matches(".toml")));
        img
    };
    let mr = render(&mut r, "mr.toml", &single(1, MR_TF, false, "composite.front_to_back"));
    let bone = render(&mut r, "bone.toml", &single(2, CT_BONE_TF, true, "composite.front_to_back"));
    let skin = render(&mut r, "skin.toml", &single(2, CT_SKIN_TF, true, "composite.front_to_back"));
    let peeled = render(&mut r, "peeled.toml", &single(1, MR_TF, true, "composite.skull_peeling"));
    let mut counts = [0; 3];
    for y in 0..40 {
        for x in 0..40 {
            let (Some(i), Some(b)) = (inside(&INCISION, x, y), inside(&BONE_REMOVAL, x, y)) else { continue };
            let (want, region) = match (i, b) {
                (false, _) => (&mr, 0),
                (true, false) => (&bone, 1),
                (true, true) => (&peeled, 2),
            };
            counts[region] += 1;
            let d = pixel_diff(&gpu, want, x, y);
            assert!(d <= 2, "region {region} at ({x}, {y}): {:?}, its own mode gives {:?}", gpu.get_pixel(x, y), want.get_pixel(x, y));
            if region == 1 {
                // The CT from the skin on shows the green scalp; from the first bone on, none of it.
                let s = skin.get_pixel(x, y).0;
                assert!(s[1] as i32 - s[2] as i32 > 40, "the scalp shows without the bone start at ({x}, {y}): {s:?}");
                let p = gpu.get_pixel(x, y).0;
                assert!(p[2] as i32 - p[1] as i32 >= 0 && p[2] > 40, "no scalp in front of the skull at ({x}, {y}): {p:?}");
            }
            if region == 2 {
                // Skull peeling shows the brain (red), not the scalp (green).
                let p = gpu.get_pixel(x, y).0;
                assert!(p[0] as i32 - p[1] as i32 > 60, "brain inside the bone removal at ({x}, {y}): {p:?}");
            }
        }
    }
    assert!(counts.iter().all(|n| *n > 80), "every region covers pixels: {counts:?}");
}

#[test]
fn the_bone_removal_counts_only_inside_the_incision_and_edits_build_no_pipeline() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let mut g = graph_in(dir.path(), "clipped.toml", &clipped(&INCISION, &[]));
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let without = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    let builds = r.pipeline_builds();
    let set = |g: &mut volgraph::graph::SceneGraph, name: &str, pts: &[[f64; 2]]| {
        let v = Value::List(pts.iter().map(|p| Value::List(vec![Value::Float(p[0]), Value::Float(p[1])])).collect());
        g.node_mut(9).unwrap().params.insert(name.into(), v);
    };
    // A bone removal outside the incision: nothing changes.
    set(&mut g, "bone_removal", &ASIDE);
    r.sync(&mut prepared, &g, &reg).unwrap();
    let aside = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    keep(&aside, "clipped_peeling_aside.png");
    assert_eq!(max_diff(&aside, &without), 0, "a bone removal outside the incision changed the image");
    // The same polygon as the incision too: now it peels there.
    set(&mut g, "incision", &ASIDE);
    r.sync(&mut prepared, &g, &reg).unwrap();
    let both = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    keep(&both, "clipped_peeling_aside_both.png");
    let changed = (0..40u32).flat_map(|y| (0..40u32).map(move |x| (x, y))).filter(|(x, y)| pixel_diff(&both, &without, *x, *y) > 30);
    let in_aside = changed.filter(|(x, y)| inside(&ASIDE, *x, *y) == Some(true)).count();
    assert!(in_aside > 10, "the polygon as incision and bone removal peels its pixels ({in_aside} changed)");
    // Clearing the incision leaves the plain MR everywhere.
    set(&mut g, "incision", &[]);
    r.sync(&mut prepared, &g, &reg).unwrap();
    let none = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    assert_eq!(r.pipeline_builds(), builds, "polygon edits built pipelines");
    let mr = {
        let g = graph_in(dir.path(), "mr.toml", &single(1, MR_TF, false, "composite.front_to_back"));
        let p = r.prepare(&g, &reg).unwrap();
        r.render_image(&p, &g, [40, 40]).unwrap()
    };
    assert!(max_diff(&none, &mr) <= 2, "no incision: the unshaded MR everywhere ({}/255 off)", max_diff(&none, &mr));
}

#[test]
fn bad_polygons_and_colour_inputs_are_typed_errors_naming_the_node() {
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    write_head(dir.path());
    let check = |text: &str| -> volgraph::diag::Diagnostics {
        let g = graph_in(dir.path(), "bad.toml", text);
        match volgraph::check::check(&g, &reg).and_then(|_| volgraph::compile::compile(&g, &reg).map(|_| ())) {
            Ok(()) => panic!("accepted: {text}"),
            Err(d) => d,
        }
    };
    let many: Vec<[f64; 2]> = (0..33).map(|i| [0.5 + 0.3 * (i as f64 * 0.19).cos(), 0.5 + 0.3 * (i as f64 * 0.19).sin()]).collect();
    for (pts, code, words) in [
        (poly(&many), Code::BadParamValue, "at most 32 vertices, found 33"),
        (poly(&INCISION[..2]), Code::BadParamValue, "at least 3 vertices"),
        ("[[0.1, 0.2], [0.3, \"x\"], [0.5, 0.5]]".to_string(), Code::BadParamValue, "vertex 1 must be [x, y]"),
        ("[[0.1, 0.2, 0.3], [0.3, 0.1], [0.5, 0.5]]".to_string(), Code::BadParamValue, "vertex 0 must be [x, y]"),
        ("0.5".to_string(), Code::BadParamValue, "expected a polygon"),
    ] {
        let text = clipped(&INCISION, &[]).replace(&format!("incision = {}", poly(&INCISION)), &format!("incision = {pts}"));
        let d = check(&text);
        let e = d.iter().find(|e| e.code == code).unwrap_or_else(|| panic!("{pts}: {d:?}"));
        assert!(e.message.contains(words) && e.message.contains("incision"), "{pts}: {}", e.message);
        assert_eq!(e.node, Some(9));
    }
    // An rgba input must be a chain's end, not a combine.
    let text = clipped(&INCISION, &[]).replace("outside = 4", "outside = 3");
    let d = check(&text);
    let e = d.iter().find(|e| e.code == Code::RgbaNotChainEnd).unwrap_or_else(|| panic!("{d:?}"));
    assert!(e.message.contains("`outside`") && e.message.contains("node 3 is `combine.linear`"), "{}", e.message);
    assert_eq!(e.node, Some(9));
    // A field is not a colour.
    let d = check(&clipped(&INCISION, &[]).replace("skull = 7", "skull = 2"));
    assert!(d.iter().any(|e| e.code == Code::PortTypeMismatch && e.node == Some(9)), "{d:?}");
}
