//! The `volgraph` binary: exit codes (0 ok, 1 bad input, 2 usage), the
//! diagnostics it prints, and the render / quick-look paths end to end.

use crate::common;
use common::*;
use std::process::Command;

fn volgraph(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_volgraph")).args(args).current_dir(root()).output().expect("run volgraph");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn gpu_available() -> bool {
    renderer().is_some()
}

#[test]
fn check_and_compile_succeed_on_the_demo() {
    let (code, _, err) = volgraph(&["check", "graphs/demo.toml"]);
    assert_eq!(code, 0, "{err}");
    let (code, wgsl, err) = volgraph(&["compile", "graphs/demo.toml"]);
    assert_eq!(code, 0, "{err}");
    let module = naga::front::wgsl::parse_str(&wgsl).expect("printed WGSL parses");
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .expect("printed WGSL validates");
    let (code, plan, _) = volgraph(&["compile", "graphs/demo.toml", "--emit", "plan"]);
    assert_eq!(code, 0);
    let plan: serde_json::Value = serde_json::from_str(&plan).expect("plan is JSON");
    assert_eq!(plan["chains"].as_array().map(|c| c.len()), Some(2));
}

#[test]
fn bad_input_exits_1_with_node_and_line() {
    let (code, _, err) = volgraph(&["check", "tests/in/broken/out_of_range.toml"]);
    assert_eq!(code, 1);
    assert!(err.contains("node 2") && err.contains("tests/in/broken/out_of_range.toml:12:22"), "{err}");
    let (code, _, err) = volgraph(&["compile", "no/such/graph.toml"]);
    assert_eq!(code, 1);
    assert!(err.contains("no/such/graph.toml"), "{err}");
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(volgraph(&["frobnicate"]).0, 2);
    assert_eq!(volgraph(&["render", "graphs/demo.toml"]).0, 2, "missing -o");
    assert_eq!(volgraph(&["render", "graphs/demo.toml", "-o", "x.png", "--size", "big"]).0, 2);
}

#[test]
fn nodes_lists_every_kind_as_json() {
    let (code, out, _) = volgraph(&["nodes", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let kinds: Vec<&str> = v["kinds"].as_array().unwrap().iter().map(|k| k["kind"].as_str().unwrap()).collect();
    for k in ["volume", "transform", "classify.lut1d", "shade.phong", "combine.linear", "composite.front_to_back", "composite.mip"] {
        assert!(kinds.contains(&k), "{k} missing from {kinds:?}");
    }
    let (code, text, _) = volgraph(&["nodes"]);
    assert_eq!(code, 0);
    assert!(text.contains("composite.minip") && text.contains("Modality presets"));
}

#[test]
fn quick_look_mip_renders_one_pixel_per_voxel_and_emits_a_graph() {
    if !gpu_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("mip.png");
    let graph = dir.path().join("mip.toml");
    let (code, _, err) = volgraph(&[
        "render",
        "data/mni_icbm152_t1.nii.gz",
        "--mode",
        "mip",
        "--view",
        "axial",
        "--ortho",
        "-o",
        png.to_str().unwrap(),
        "--emit-graph",
        graph.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let img = image::open(&png).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (197, 233));
    let lit = img.pixels().filter(|p| p.0[0] > 40).count();
    assert!(lit > 197 * 233 / 4, "the MIP is nearly blank ({lit} bright pixels)");
    // The emitted graph renders the identical image.
    let png2 = dir.path().join("again.png");
    let (code, _, err) = volgraph(&["render", graph.to_str().unwrap(), "-o", png2.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(image::open(&png2).unwrap().to_rgba8(), img);
}

/// `--gpu-memory` below what the file needs: the render draws a coarser
/// level and says so on stderr; below what any level needs, it is refused
/// with exit 1 naming the need, and writes nothing.
#[test]
fn render_on_a_small_gpu_memory_budget_draws_coarser_and_says_so() {
    if !gpu_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("mip.png");
    let args = |budget: &'static str| {
        ["render", "data/mni_icbm152_t1.nii.gz", "--mode", "mip", "--view", "axial", "--ortho", "--gpu-memory", budget]
    };
    let (code, _, err) = volgraph(&[&args("2M")[..], &["-o", png.to_str().unwrap()]].concat());
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("notice: node 1 (") && err.contains("is drawn at a coarser level, 2× coarser (99×117×95 voxels of 197×233×189)"),
        "{err}"
    );
    assert!(err.contains("over the GPU memory budget of 2.1 MB"), "{err}");
    let img = image::open(&png).unwrap().to_rgba8();
    assert!(img.pixels().filter(|p| p.0[0] > 40).count() > 197 * 233 / 4, "the coarse MIP is nearly blank");
    let none = dir.path().join("none.png");
    let (code, _, err) = volgraph(&[&args("2K")[..], &["-o", none.to_str().unwrap()]].concat());
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("over the budget of 0.0 MB") && err.contains("ways out"), "{err}");
    assert!(!none.exists());
}

#[test]
fn render_errors_name_the_file_or_the_assignment() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.nii");
    std::fs::write(&bad, b"definitely not a volume").unwrap();
    let out = dir.path().join("x.png");
    let (code, _, err) = volgraph(&["render", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("broken.nii"), "{err}");
    if gpu_available() {
        let (code, _, err) = volgraph(&["render", "graphs/demo.toml", "-o", out.to_str().unwrap(), "--set", "2.opacity=7"]);
        assert_eq!(code, 1);
        assert!(err.contains("opacity") && err.contains("node 2"), "{err}");
        let (code, _, err) = volgraph(&["render", "graphs/demo.toml", "-o", out.to_str().unwrap(), "--set", "99.opacity=0.5"]);
        assert_eq!(code, 1);
        assert!(err.contains("no node 99"), "{err}");
    }
    assert!(!out.exists(), "a failed render must not leave an image");
}

#[test]
fn bench_compile_only_reports_figures() {
    let (code, out, err) = volgraph(&["bench", "graphs/demo.toml", "--compile-only", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["compile_ms"].as_f64().unwrap() > 0.0);
    assert_eq!(v["volumes"], 2);
}

/// Negative numbers are values, not flags: `--window -1000,400` (a CT
/// window) is taken as written, gives the graph that window and renders
/// the same image as `--window=-1000,400`; `--set` takes a negative array.
#[test]
fn negative_numbers_are_accepted_wherever_numbers_are() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    // A CT-like volume in HU: air -1000 around a water/bone block.
    let mut v = volgraph::phantom::Phantom::centred([12, 12, 12], [1.0; 3]);
    v.fill(|w, _| if w.abs().max_element() < 3.0 { 700.0 } else { -1000.0 });
    v.write_nifti(&dir.path().join("ct.nii")).unwrap();
    let (code, _, err) =
        volgraph(&["render", &p("ct.nii"), "--window", "-1000,400", "--size", "24x24", "-o", &p("a.png"), "--emit-graph", &p("a.toml")]);
    assert_eq!(code, 0, "{err}");
    let g = volgraph::graph::file::load(&dir.path().join("a.toml")).unwrap();
    let windowed = g.nodes().find(|n| n.params.contains_key("window_center")).expect("a windowed classify");
    let num = |k: &str| match windowed.params.get(k) {
        Some(volgraph::value::Value::Float(x)) => *x,
        other => panic!("{k}: {other:?}"),
    };
    assert_eq!((num("window_center"), num("window_width")), (-300.0, 1400.0), "the window LO,HI = -1000,400");
    if gpu_available() {
        let (code, _, err) = volgraph(&["render", &p("ct.nii"), "--window=-1000,400", "--size", "24x24", "-o", &p("b.png")]);
        assert_eq!(code, 0, "{err}");
        assert!(
            image::open(p("a.png")).unwrap().to_rgba8() == image::open(p("b.png")).unwrap().to_rgba8(),
            "--window -1000,400 and --window=-1000,400 differ"
        );
        // A negative array in --set moves the camera (the image changes), written either way.
        let eye = "camera.eye=[-300,-279,184]";
        let (code, _, err) = volgraph(&["render", "graphs/demo.toml", "--size", "24x24", "--set", eye, "-o", &p("c.png")]);
        assert_eq!(code, 0, "{err}");
        let (code, _, err) = volgraph(&["render", "graphs/demo.toml", "--size", "24x24", &format!("--set={eye}"), "-o", &p("d.png")]);
        assert_eq!(code, 0, "{err}");
        let (code, _, err) = volgraph(&["render", "graphs/demo.toml", "--size", "24x24", "-o", &p("e.png")]);
        assert_eq!(code, 0, "{err}");
        let img = |n: &str| image::open(p(n)).unwrap().to_rgba8();
        assert!(img("c.png") == img("d.png"), "--set X and --set=X differ");
        assert!(img("c.png") != img("e.png"), "--set camera.eye had no effect");
    }
}

/// `check`/`compile --no-data` need no volume file: the WGSL of a graph
/// whose files are absent equals the WGSL of the same graph with them
/// present; without the flag (and for `render`) the missing file is E015.
#[test]
fn no_data_compiles_a_graph_whose_files_are_absent() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("graphs/demo.toml")).unwrap();
    let data = root().join("data");
    let present = text.replace("../data/", &format!("{}/", data.display()));
    let absent = text.replace("../data/", "/nonexistent/patient-042/");
    assert_ne!(present, absent, "demo.toml names files under ../data/");
    std::fs::write(dir.path().join("present.toml"), &present).unwrap();
    std::fs::write(dir.path().join("absent.toml"), &absent).unwrap();
    let path = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let (code, _, err) = volgraph(&["compile", &path("absent.toml")]);
    assert_eq!(code, 1);
    assert!(err.contains("E015") && err.contains("/nonexistent/patient-042/"), "{err}");
    let (code, _, err) = volgraph(&["check", "--no-data", &path("absent.toml")]);
    assert_eq!(code, 0, "{err}");
    let (code, want, err) = volgraph(&["compile", &path("present.toml")]);
    assert_eq!(code, 0, "{err}");
    let (code, got, err) = volgraph(&["compile", "--no-data", &path("absent.toml")]);
    assert_eq!(code, 0, "{err}");
    let body = |s: &str| s.lines().skip(1).collect::<Vec<_>>().join("\n");
    assert_eq!(body(&got), body(&want), "the shader depends on the data");
    let (code, plan, _) = volgraph(&["compile", "--no-data", "--emit", "plan", &path("absent.toml")]);
    assert_eq!(code, 0);
    assert!(plan.contains("/nonexistent/patient-042/"));
    let (code, _, err) = volgraph(&["render", &path("absent.toml"), "-o", &path("x.png")]);
    assert_eq!(code, 1);
    assert!(err.contains("E015"), "render reads the data: {err}");
}

/// A missing file under data-extra/ names the script that fetches it.
#[test]
fn a_missing_fetched_file_names_its_fetch_script() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("graphs")).unwrap();
    std::fs::create_dir_all(dir.path().join("scripts")).unwrap();
    std::fs::write(dir.path().join("scripts/fetch-other.sh"), "# writes data-extra/other\n").unwrap();
    std::fs::write(dir.path().join("scripts/fetch-scans.sh"), "#!/bin/sh\nout=data-extra/scans\n").unwrap();
    let text = std::fs::read_to_string(root().join("graphs/demo.toml")).unwrap().replace("../data/", "../data-extra/scans/");
    std::fs::write(dir.path().join("graphs/g.toml"), text).unwrap();
    let (code, _, err) = volgraph(&["check", dir.path().join("graphs/g.toml").to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("E015") && err.contains("run `scripts/fetch-scans.sh` first"), "{err}");
    assert!(!err.contains("fetch-other"), "{err}");
}
