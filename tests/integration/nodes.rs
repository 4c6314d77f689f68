//! Node files: every built-in kind validates alone against its stage
//! contract; broken node files are refused with an error naming the file;
//! a user folder adds kinds and presets with no rebuild.

use crate::common;
use common::*;
use volgraph::registry::{Registry, Stage, contract};

#[test]
fn every_builtin_kind_matches_its_contract() {
    let reg = registry();
    let mut stages = std::collections::BTreeSet::new();
    for kind in reg.kinds() {
        contract::check_body(kind).unwrap_or_else(|d| panic!("{}: {d}", kind.name));
        assert!(!kind.doc.is_empty(), "{} has no doc", kind.name);
        for p in &kind.params {
            assert!(!p.doc.is_empty(), "{}.{} has no doc", kind.name, p.name);
        }
        stages.insert(kind.stage);
    }
    for s in [Stage::Volume, Stage::Transform, Stage::Classify, Stage::Shade, Stage::Combine, Stage::Composite] {
        assert!(stages.contains(&s), "no built-in kind of stage {}", s.name());
    }
    assert!(reg.preset("ct").is_some() && reg.preset("mr-t1").is_some() && reg.preset("pet").is_some());
}

fn user_dir(files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in files {
        let p = dir.path().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    dir
}

const GOOD_MANIFEST: &str = "kind = \"classify.ramp\"\nstage = \"classify\"\ndoc = \"A grey ramp.\"\nbody = \"ramp.wgsl\"\n[params.gain]\ntype = \"f32\"\ndefault = 1.0\ndoc = \"Gain.\"\n";

/// A kind from a user folder is data: loaded with no rebuild of volgraph, it
/// compiles into the shader as its own instance function (the user's body,
/// namespaced) and draws what its body says — on a constant volume of 0.5
/// seen from above, every pixel is the grey `value × gain` of the first
/// (opaque) sample, and editing `gain` is a uniform write.
#[test]
fn a_user_folder_adds_a_kind_without_rebuilding() {
    let dir = user_dir(&[
        ("classify/ramp.toml", GOOD_MANIFEST),
        ("classify/ramp.wgsl", "fn classify(s: Sample, p: Params) -> vec4f { return vec4f(vec3f(s.value * p.gain), 1.0); }\n"),
    ]);
    let reg = Registry::with_dirs(&[dir.path().to_path_buf()]).unwrap_or_else(|d| panic!("{d}"));
    let k = reg.kind("classify.ramp").expect("user kind loaded");
    assert_eq!(k.stage, Stage::Classify);

    let data = tempfile::tempdir().unwrap();
    let mut half = volgraph::phantom::Phantom::centred([32, 32, 32], [1.0; 3]);
    half.fill(|_, _| 0.5);
    half.write_nifti(&data.path().join("half.nii")).unwrap();
    let text = G::new(32, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], "")
        .node(1, "volume", "", "file = \"half.nii\"")
        .node(2, "classify.ramp", "in = 1", "gain = 1.0")
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "composite.front_to_back", "in = 3", "")
        .text;
    let mut g = graph_in(data.path(), "ramp.toml", &text);
    let c = volgraph::compile::compile(&g, &reg).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    assert!(c.wgsl.contains("fn n2_classify(s: Sample, p: n2_Params) -> vec4f"), "no instance function of node 2 in the shader");
    assert!(c.wgsl.contains("return vec4f(vec3f(s.value * p.gain), 1.0);"), "the user's body is not in the shader");
    assert!(c.plan.instances.iter().any(|i| i.node == 2 && i.kind == "classify.ramp"), "node 2 is no classify.ramp instance in the plan");

    let Some(mut r) = renderer() else { return };
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap_or_else(|e| panic!("{e}"));
    let builds = r.pipeline_builds();
    for gain in [1.0f32, 0.5] {
        g.node_mut(2).unwrap().params.insert("gain".into(), volgraph::value::Value::Float(gain as f64));
        r.sync(&mut prepared, &g, &reg).unwrap();
        let img = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
        keep(&img, &format!("user_kind_ramp_gain{gain}.png"));
        let want = (0.5 * gain * 255.0).round() as i32;
        for (x, y, px) in img.enumerate_pixels() {
            assert!(
                px.0[..3].iter().all(|c| (*c as i32 - want).abs() <= 1),
                "gain {gain}: pixel ({x}, {y}) is {px:?}, the ramp gives grey {want}"
            );
        }
    }
    assert_eq!(r.pipeline_builds(), builds, "editing the user kind's gain built a pipeline");
}

#[test]
fn broken_node_files_name_the_file() {
    let bad_stage = GOOD_MANIFEST.replace("stage = \"classify\"", "stage = \"glow\"");
    let bad_type = GOOD_MANIFEST.replace("type = \"f32\"", "type = \"f16\"");
    let bad_default = GOOD_MANIFEST.replace("default = 1.0", "default = 5.0\nrange = [0.0, 1.0]");
    let dup = GOOD_MANIFEST.replace("classify.ramp", "classify.lut1d");
    // Only composites take a chain's colour as an extra input.
    let rgba_input = format!("{GOOD_MANIFEST}\n[inputs.tint]\ntype = \"rgba\"\ndoc = \"a colour\"\n");
    type Case<'a> = (&'a str, Vec<(&'a str, &'a str)>, &'a str);
    let cases: Vec<Case> = vec![
        (
            "wrong return type",
            vec![
                ("classify/ramp.toml", GOOD_MANIFEST),
                ("classify/ramp.wgsl", "fn classify(s: Sample, p: Params) -> vec3f { return vec3f(s.value); }\n"),
            ],
            "ramp.wgsl",
        ),
        (
            "missing entry point",
            vec![("classify/ramp.toml", GOOD_MANIFEST), ("classify/ramp.wgsl", "fn helper(x: f32) -> f32 { return x; }\n")],
            "does not define `classify`",
        ),
        (
            "syntax error in body",
            vec![
                ("classify/ramp.toml", GOOD_MANIFEST),
                ("classify/ramp.wgsl", "fn classify(s: Sample, p: Params) -> vec4f { return vec4f(; }\n"),
            ],
            "does not parse",
        ),
        (
            "unknown param of the body",
            vec![
                ("classify/ramp.toml", GOOD_MANIFEST),
                ("classify/ramp.wgsl", "fn classify(s: Sample, p: Params) -> vec4f { return vec4f(p.missing); }\n"),
            ],
            "ramp.wgsl",
        ),
        ("missing body file", vec![("classify/ramp.toml", GOOD_MANIFEST)], "not found next to the manifest"),
        ("bad manifest", vec![("classify/ramp.toml", "kind = 3\n")], "ramp.toml"),
        ("unknown stage", vec![("classify/ramp.toml", &bad_stage)], "unknown stage"),
        ("unknown param type", vec![("classify/ramp.toml", &bad_type)], "unknown parameter type"),
        ("default out of range", vec![("classify/ramp.toml", &bad_default)], "outside the allowed range"),
        (
            "reserved name",
            vec![
                ("classify/ramp.toml", GOOD_MANIFEST),
                ("classify/ramp.wgsl", "fn n3_x() {}\nfn classify(s: Sample, p: Params) -> vec4f { return vec4f(1.0); }\n"),
            ],
            "reserved",
        ),
        (
            "declares a binding",
            vec![
                ("classify/ramp.toml", GOOD_MANIFEST),
                (
                    "classify/ramp.wgsl",
                    "@group(3) @binding(0) var t: texture_2d<f32>;\nfn classify(s: Sample, p: Params) -> vec4f { return vec4f(1.0); }\n",
                ),
            ],
            "binding",
        ),
        (
            "preset with bad window",
            vec![("modalities/x.toml", "name = \"x\"\ndoc = \"X.\"\nunits = \"u\"\nwindow = [0.0, -1.0]\ntf = \"gray\"\n")],
            "positive width",
        ),
        (
            "preset naming a missing colour map",
            vec![("modalities/x.toml", "name = \"x\"\ndoc = \"X.\"\nunits = \"u\"\nwindow = [0.0, 1.0]\ntf = \"plasma9\"\n")],
            "plasma9",
        ),
        (
            "rgba input on a classify kind",
            vec![
                ("classify/ramp.toml", &rgba_input),
                ("classify/ramp.wgsl", "fn classify(s: Sample, p: Params, tint: vec4f) -> vec4f { return tint; }\n"),
            ],
            "rgba for composite kinds",
        ),
        (
            "duplicate kind",
            vec![
                ("classify/lut.toml", &dup),
                ("classify/ramp.wgsl", "fn classify(s: Sample, p: Params) -> vec4f { return vec4f(1.0); }\n"),
            ],
            "defined twice",
        ),
    ];
    for (what, files, needle) in cases {
        let dir = user_dir(&files);
        let err = match Registry::with_dirs(&[dir.path().to_path_buf()]) {
            Ok(_) => panic!("{what}: loaded, but the node folder is broken"),
            Err(d) => d,
        };
        let text = err.render(&[]);
        assert!(text.contains(needle), "{what}: expected `{needle}` in\n{text}");
        assert!(text.contains(&dir.path().display().to_string()), "{what}: the error does not name the file:\n{text}");
    }
}

/// A user composite may take a control input: `composite.planar` is
/// front-to-back compositing that skips samples in front of a plane
/// (`composite(st, c, ctx, p, plane)`). The plane reaches it with its
/// values, and moving it is a uniform write: beyond the data it renders
/// exactly as `composite.front_to_back`; before the data, nothing; through
/// the middle, half.
#[test]
fn a_user_composite_receives_its_control_plane() {
    let Some(mut r) = renderer() else { return };
    let body = std::fs::read_to_string(root().join("nodes/composite/front_to_back.wgsl")).unwrap();
    let head = "fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {";
    assert!(body.contains(head), "front_to_back.wgsl's composite() changed: update this test");
    let body = body.replace(
        head,
        "fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params, plane: Plane) -> bool {\n    if (dot(ctx.pos - plane.point, plane.normal) > 0.0) { return true; }",
    );
    let manifest = std::fs::read_to_string(root().join("nodes/composite/front_to_back.toml"))
        .unwrap()
        .replace("composite.front_to_back", "composite.planar")
        .replace("front_to_back.wgsl", "planar.wgsl")
        + "\n[inputs.plane]\ntype = \"plane\"\ndoc = \"Samples on its normal's side are skipped.\"\n";
    let nodes = user_dir(&[("composite/planar.toml", &manifest), ("composite/planar.wgsl", &body)]);
    let reg = Registry::with_dirs(&[nodes.path().to_path_buf()]).unwrap_or_else(|d| panic!("{d}"));
    let dir = tempfile::tempdir().unwrap();
    blob_and_tube(dir.path());
    let graph = |composite: &str, inputs: &str| {
        G::new(32, "perspective", PERSP, UPZ, "")
            .node(1, "volume", "", "file = \"blob.nii\"")
            .node(2, "classify.lut1d", "in = 1", "tf = \"hot\", window_center = 0.4, window_width = 0.8, opacity = 0.6")
            .node(3, "combine.linear", "in = [2]", "")
            .node(9, "control.plane", "", "normal = [0.0, 0.0, 1.0], point = [0.0, 0.0, 100.0]")
            .node(4, composite, inputs, "")
            .text
    };
    let plain = graph_in(dir.path(), "plain.toml", &graph("composite.front_to_back", "in = 3"));
    let mut planar = graph_in(dir.path(), "planar.toml", &graph("composite.planar", "in = 3, plane = 9"));
    let mut prepared = None;
    r.sync(&mut prepared, &plain, &reg).unwrap();
    let expected = r.render_image(prepared.as_ref().unwrap(), &plain, [32, 32]).unwrap();
    let mut prepared = None;
    r.sync(&mut prepared, &planar, &reg).unwrap_or_else(|d| panic!("{d}"));
    let builds = r.pipeline_builds();
    let mut render_with_plane_at = |z: f64| {
        let point = volgraph::value::Value::List(vec![0.0, 0.0, z].into_iter().map(volgraph::value::Value::Float).collect());
        planar.node_mut(9).unwrap().params.insert("point".into(), point);
        r.sync(&mut prepared, &planar, &reg).unwrap();
        r.render_image(prepared.as_ref().unwrap(), &planar, [32, 32]).unwrap()
    };
    let beyond = render_with_plane_at(100.0);
    assert_eq!(max_diff(&beyond, &expected), 0, "with the plane beyond the data, planar is front_to_back");
    let before = render_with_plane_at(-100.0);
    let bg = before.get_pixel(0, 0).0;
    assert!(before.pixels().all(|p| p.0 == bg), "with the plane before the data, every sample is skipped");
    let half = render_with_plane_at(0.0);
    keep(&half, "user_composite_planar_half.png");
    let changed = half.pixels().zip(expected.pixels()).filter(|(a, b)| a != b).count();
    let drawn = half.pixels().filter(|p| p.0 != bg).count();
    assert!(changed > 50 && drawn > 50, "through the middle: {changed} pixels changed, {drawn} drawn");
    assert_eq!(r.pipeline_builds(), builds, "moving the plane built a pipeline");
}
