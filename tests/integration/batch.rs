//! `volgraph batch`: a case template over a cases table. Each row's image
//! equals a single `volgraph render` of the same case written out by hand
//! (text substitution here, not the template code); failed rows are
//! reported with file, line and node while the others render; a rerun
//! renders nothing; shards cover every row once; a killed run leaves only
//! whole PNGs and resumes.

use crate::common;
use common::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Two chains over the committed phantoms: the anatomy (`${anat}`, window
/// centre `${wc}`) and an overlay (`${overlay}`).
const TEMPLATE: &str = r#"[scene]
size = [40, 40]
background = [0.0, 0.0, 0.0, 1.0]
step = 1.0
step_unit = "voxel"

[camera]
projection = "perspective"
eye = [160.0, -260.0, -200.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]
fov_y = 40.0

[[node]]
id = 1
kind = "volume"
params = { file = "${anat}" }

[[node]]
id = 2
kind = "classify.lut1d"
inputs = { in = 1 }
[node.params]
tf = "gray"
window_center = "${wc}"
window_width = 0.2
opacity = 0.6

[[node]]
id = 3
kind = "shade.phong"
inputs = { in = 2 }

[[node]]
id = 4
kind = "volume"
params = { file = "${overlay}" }

[[node]]
id = 5
kind = "classify.lut1d"
inputs = { in = 4 }
params = { tf = "red", window_center = 0.5, window_width = 0.6 }

[[node]]
id = 6
kind = "combine.linear"
inputs = { in = [3, 5] }

[[node]]
id = 7
kind = "composite.front_to_back"
inputs = { in = 6 }
"#;

/// The line of `needle` in the template (1-based).
fn template_line(needle: &str) -> usize {
    TEMPLATE.lines().position(|l| l.contains(needle)).expect("in the template") + 1
}

struct Case {
    id: &'static str,
    anat: String,
    overlay: String,
    wc: &'static str,
    set: &'static str,
}

fn cases() -> Vec<Case> {
    let data = |f: &str| root().join("data/phantoms").join(f).to_str().unwrap().to_string();
    vec![
        Case { id: "mr-vessels", anat: data("head_mr.nii.gz"), overlay: data("head_vessels.nii.gz"), wc: "0.5", set: "" },
        Case { id: "ct-vessels", anat: data("head_ct.nii.gz"), overlay: data("head_vessels.nii.gz"), wc: "300", set: "" },
        Case { id: "missing-file", anat: "/nonexistent/case-3/t1.nii.gz".into(), overlay: data("head_vessels.nii.gz"), wc: "0.5", set: "" },
        Case { id: "mr-faint", anat: data("head_mr.nii.gz"), overlay: data("head_mr.nii.gz"), wc: "0.5", set: "2.opacity=0.2" },
        Case { id: "bad-window", anat: data("head_mr.nii.gz"), overlay: data("head_vessels.nii.gz"), wc: "bright", set: "" },
        Case {
            id: "mr-side",
            anat: data("head_mr.nii.gz"),
            overlay: data("head_vessels.nii.gz"),
            wc: "0.4",
            set: "camera.eye=[-300,-20,10]; scene.step=0.75",
        },
    ]
}

fn write_cases(path: &Path, cases: &[Case]) {
    let mut text = String::from("case,anat,overlay,wc,set\n");
    for c in cases {
        text.push_str(&format!("{},{},{},{},\"{}\"\n", c.id, c.anat, c.overlay, c.wc, c.set));
    }
    std::fs::write(path, text).unwrap();
}

fn volgraph(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_volgraph")).args(args).current_dir(root()).output().expect("run volgraph");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn report_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path).unwrap_or_default().lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect()
}

fn pngs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    v.sort();
    v
}

#[test]
fn batch_renders_every_good_row_like_render_and_reports_the_bad_ones() {
    if renderer().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let template = dir.path().join("template.toml");
    std::fs::write(&template, TEMPLATE).unwrap();
    let cases = cases();
    write_cases(&dir.path().join("cases.csv"), &cases);
    let out = dir.path().join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (code, err) = volgraph(&["batch", &s(&template), "--cases", &s(&dir.path().join("cases.csv")), "--out", &s(&out)]);
    assert_eq!(code, 1, "a failed row makes the run fail: {err}");
    assert!(err.contains("4 rendered, 0 skipped, 2 failed"), "{err}");

    // Each good row equals a single render of the case written out by hand.
    for c in cases.iter().filter(|c| !["missing-file", "bad-window"].contains(&c.id)) {
        let text = TEMPLATE.replace("${anat}", &c.anat).replace("${overlay}", &c.overlay).replace("\"${wc}\"", c.wc);
        let case_graph = dir.path().join(format!("{}.toml", c.id));
        std::fs::write(&case_graph, text).unwrap();
        let single = dir.path().join(format!("{}-single.png", c.id));
        let mut args = vec!["render".to_string(), s(&case_graph), "-o".into(), s(&single)];
        for a in c.set.split(';').map(str::trim).filter(|a| !a.is_empty()) {
            args.extend(["--set".to_string(), a.to_string()]);
        }
        let (code, err) = volgraph(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(code, 0, "{err}");
        let batch_png = out.join(format!("{}.png", c.id));
        let (a, b) = (image::open(&batch_png).unwrap().to_rgba8(), image::open(&single).unwrap().to_rgba8());
        assert!(a == b, "case {}: batch and render differ (max {})", c.id, max_diff(&a, &b));
        assert!(a.pixels().filter(|p| p.0[0] > 20).count() > 40, "case {}: the image is nearly blank", c.id);
        assert_eq!(std::fs::read(&batch_png).unwrap(), std::fs::read(&single).unwrap(), "case {}: PNG bytes differ", c.id);
    }
    // The rows differ from each other (the placeholders and sets were applied).
    let img = |id: &str| image::open(out.join(format!("{id}.png"))).unwrap().to_rgba8();
    for (a, b) in [("mr-vessels", "ct-vessels"), ("mr-vessels", "mr-faint"), ("mr-vessels", "mr-side")] {
        assert!(img(a) != img(b), "{a} and {b} render alike");
    }
    assert!(!out.join("missing-file.png").exists() && !out.join("bad-window.png").exists());

    // The two failures name the file, the line and the node.
    let report = report_lines(&out.join("report.jsonl"));
    assert_eq!(report.len(), 6);
    let by_case: BTreeMap<String, &serde_json::Value> = report.iter().map(|r| (r["case"].as_str().unwrap().to_string(), r)).collect();
    let missing = &by_case["missing-file"]["errors"][0];
    assert_eq!(by_case["missing-file"]["status"], "failed");
    assert_eq!(missing["code"], "E015");
    assert_eq!(missing["node"], 1);
    assert_eq!(missing["file"].as_str().map(PathBuf::from), Some(template.clone()));
    assert_eq!(missing["line"], template_line("${anat}"));
    assert!(missing["message"].as_str().unwrap().contains("/nonexistent/case-3/t1.nii.gz"), "{missing}");
    let bad = &by_case["bad-window"]["errors"][0];
    assert_eq!(bad["node"], 2);
    assert_eq!(bad["line"], template_line("${wc}"));
    assert!(bad["message"].as_str().unwrap().contains("window_center"), "{bad}");
    assert_eq!(by_case["mr-faint"]["line"], 5, "rows are numbered by their CSV line");

    // A rerun renders nothing: the good rows are up to date, the bad fail again.
    let (code, err) = volgraph(&["batch", &s(&template), "--cases", &s(&dir.path().join("cases.csv")), "--out", &s(&out)]);
    assert_eq!(code, 1);
    assert!(err.contains("0 rendered, 4 skipped, 2 failed"), "{err}");
    // An input newer than an image renders that row again.
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&template, TEMPLATE).unwrap();
    let (_, err) = volgraph(&["batch", &s(&template), "--cases", &s(&dir.path().join("cases.csv")), "--out", &s(&out)]);
    assert!(err.contains("4 rendered, 0 skipped, 2 failed"), "a newer template must re-render: {err}");
}

#[test]
fn shards_cover_every_row_once() {
    let rows: Vec<volgraph::batch::Row> =
        (0..7).map(|k| volgraph::batch::Row { line: k + 2, case: format!("c{k}"), values: Default::default(), sets: vec![] }).collect();
    for n in 1..=4 {
        let mut seen: Vec<String> = Vec::new();
        for i in 1..=n {
            seen.extend(volgraph::batch::shard_rows(rows.clone(), Some((i, n))).into_iter().map(|r| r.case));
        }
        seen.sort();
        let mut want: Vec<String> = rows.iter().map(|r| r.case.clone()).collect();
        want.sort();
        assert_eq!(seen, want, "shards of {n}");
    }
    if renderer().is_none() {
        return;
    }
    // End to end: two shard runs write their own reports, together every row once.
    let dir = tempfile::tempdir().unwrap();
    let template = dir.path().join("template.toml");
    std::fs::write(&template, TEMPLATE).unwrap();
    let good: Vec<Case> = cases().into_iter().filter(|c| !["missing-file", "bad-window"].contains(&c.id)).collect();
    write_cases(&dir.path().join("cases.csv"), &good);
    let out = dir.path().join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let mut cases_seen = Vec::new();
    for shard in ["1/2", "2/2"] {
        let (code, err) = volgraph(&[
            "batch",
            &s(&template),
            "--cases",
            &s(&dir.path().join("cases.csv")),
            "--out",
            &s(&out),
            "--shard",
            shard,
            "--size",
            "24x24",
        ]);
        assert_eq!(code, 0, "{err}");
        let (i, n) = shard.split_once('/').unwrap();
        let report = report_lines(&out.join(format!("report.shard-{i}-of-{n}.jsonl")));
        assert_eq!(report.len(), 2, "shard {shard}");
        cases_seen.extend(report.iter().map(|r| r["case"].as_str().unwrap().to_string()));
    }
    cases_seen.sort();
    let mut want: Vec<String> = good.iter().map(|c| c.id.to_string()).collect();
    want.sort();
    assert_eq!(cases_seen, want);
    assert_eq!(pngs(&out).len(), good.len());
    assert!(!out.join("report.jsonl").exists(), "a sharded run writes its own report");
}

/// A run killed part-way leaves only whole images (each decodes), and the
/// next run renders just the rows that are missing.
#[test]
fn a_killed_batch_leaves_whole_images_and_resumes() {
    if renderer().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let template = dir.path().join("template.toml");
    std::fs::write(&template, TEMPLATE).unwrap();
    let base = &cases()[0];
    let many: Vec<Case> = (0..10)
        .map(|k| Case {
            id: ["k0", "k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8", "k9"][k],
            anat: base.anat.clone(),
            overlay: base.overlay.clone(),
            wc: "128",
            set: "",
        })
        .collect();
    write_cases(&dir.path().join("cases.csv"), &many);
    let out = dir.path().join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let args = [
        "batch".to_string(),
        s(&template),
        "--cases".into(),
        s(&dir.path().join("cases.csv")),
        "--out".into(),
        s(&out),
        "--size".into(),
        "48x48".into(),
    ];
    let mut child =
        Command::new(env!("CARGO_BIN_EXE_volgraph")).args(&args).current_dir(root()).stderr(std::process::Stdio::null()).spawn().unwrap();
    // Kill it once the first image is there (or after 60 s).
    let t = std::time::Instant::now();
    while t.elapsed() < std::time::Duration::from_secs(60) && (!out.exists() || pngs(&out).is_empty()) {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    let _ = child.wait();
    let before = pngs(&out);
    assert!(!before.is_empty(), "no image after 60 s");
    assert!(before.len() < 10, "the run finished before it was killed");
    for p in &before {
        image::open(p).unwrap_or_else(|e| panic!("{} is not a whole PNG: {e}", p.display()));
    }
    let (code, err) = volgraph(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains(&format!("{} rendered, {} skipped, 0 failed", 10 - before.len(), before.len())), "{err}");
    assert_eq!(pngs(&out).len(), 10);
}

/// `volgraph check` on a template reports every unfilled placeholder (E020)
/// on its node and line; the committed example's rows fill it into graphs
/// that check, with a whole-string placeholder of a number parameter read
/// as a number and paths kept as text.
#[test]
fn templates_report_unfilled_placeholders_and_the_example_rows_fill() {
    let (code, err) = volgraph(&["check", "examples/cohort/template.toml"]);
    assert_eq!(code, 1);
    for (node, name) in [(1, "anatomy"), (2, "window_center"), (4, "overlay")] {
        assert!(err.contains(&format!("error[E020]: node {node}: ")) && err.contains(&format!("`${{{name}}}`")), "{name}: {err}");
    }
    let reg = registry();
    let template = volgraph::graph::file::load(&root().join("examples/cohort/template.toml")).unwrap();
    let names = volgraph::graph::template::placeholders(&template);
    assert_eq!(names.into_iter().collect::<Vec<_>>(), ["anatomy", "overlay", "window_center"]);
    let rows = volgraph::batch::read_cases(&root().join("examples/cohort/cases.csv"), &volgraph::graph::template::placeholders(&template))
        .unwrap();
    assert_eq!(rows.len(), 4);
    for row in &rows {
        let mut g = template.clone();
        volgraph::graph::template::fill(&mut g, &reg, &row.values).unwrap_or_else(|d| panic!("{}: {}", row.case, d.render(&[])));
        volgraph::graph::apply_sets(&mut g, &row.sets).unwrap();
        volgraph::check::check(&g, &reg).unwrap_or_else(|d| panic!("{}: {}", row.case, d.render(&[])));
        let wc = g.node(2).unwrap().params["window_center"].as_f64();
        assert_eq!(wc, row.values["window_center"].parse::<f64>().ok(), "{}", row.case);
        assert_eq!(g.node(1).unwrap().params["file"], volgraph::value::Value::Str(row.values["anatomy"].clone()));
    }
    // A case id that is no file name, and a misspelt column, stop the run before it starts.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "case,anatomy,overlay,window_center\n../up,a,b,1\n").unwrap();
    let e = volgraph::batch::read_cases(&bad, &volgraph::graph::template::placeholders(&template)).unwrap_err();
    assert!(e.message.contains("../up") && e.message.contains("line 2"), "{e}");
    std::fs::write(&bad, "case,anatomy,overlay,window_centre\np1,a,b,1\n").unwrap();
    let e = volgraph::batch::read_cases(&bad, &volgraph::graph::template::placeholders(&template)).unwrap_err();
    assert!(e.message.contains("window_centre"), "{e}");
}
