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

#[test]
fn a_user_folder_adds_a_kind_without_rebuilding() {
    let dir = user_dir(&[
        ("classify/ramp.toml", GOOD_MANIFEST),
        ("classify/ramp.wgsl", "fn classify(s: Sample, p: Params) -> vec4f { return vec4f(vec3f(s.value * p.gain), 1.0); }\n"),
    ]);
    let reg = Registry::with_dirs(&[dir.path().to_path_buf()]).unwrap_or_else(|d| panic!("{d}"));
    let k = reg.kind("classify.ramp").expect("user kind loaded");
    assert_eq!(k.stage, Stage::Classify);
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
