//! Tier 1: every graph in graphs/ checks, compiles and validates; its WGSL
//! (and each volume pass's compute module) and plan are snapshot-tested (tests/out/graphs/, like naga's tests/out);
//! emission is deterministic; load → save → load is lossless; and every
//! broken graph in tests/in/broken/ gives the diagnostic text in
//! tests/out/broken/. Set VOLGRAPH_BLESS=1 to rewrite snapshots — then read
//! the diff before committing it.

use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use volgraph::graph::file as graph_file;

fn bless() -> bool {
    std::env::var_os("VOLGRAPH_BLESS").is_some()
}

/// Compares `actual` with the file at `expected`, or writes it when blessing.
fn snapshot(expected: &Path, actual: &str) -> Result<(), String> {
    if bless() {
        std::fs::create_dir_all(expected.parent().unwrap()).unwrap();
        std::fs::write(expected, actual).unwrap();
        return Ok(());
    }
    let want =
        std::fs::read_to_string(expected).map_err(|e| format!("{}: {e} (run with VOLGRAPH_BLESS=1 to create it)", expected.display()))?;
    if want == actual {
        return Ok(());
    }
    let line =
        want.lines().zip(actual.lines()).position(|(a, b)| a != b).map_or(want.lines().count().min(actual.lines().count()) + 1, |l| l + 1);
    Err(format!("{} differs from the output at line {line}", expected.display()))
}

fn files_in(dir: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .collect();
    v.sort();
    v
}

fn rel(p: &Path) -> PathBuf {
    p.strip_prefix(root()).unwrap_or(p).to_path_buf()
}

#[test]
fn every_graph_compiles_validates_and_matches_its_snapshot() {
    let reg = registry();
    let graphs = files_in("graphs");
    assert!(!graphs.is_empty());
    let mut failures = Vec::new();
    for path in &graphs {
        let g = graph_file::load(&rel(path)).unwrap_or_else(|d| panic!("{}", d.render(&[])));
        // Real data fetched on demand (data-extra/): its snapshot is checked where it is present.
        if let Some(f) = absent_extra_data(&g) {
            eprintln!("{}: skipped, {} absent (scripts/fetch-real-ct.sh fetches it)", path.display(), f.display());
            continue;
        }
        let c = match volgraph::compile::compile(&g, &reg) {
            Ok(c) => c,
            Err(d) => {
                failures.push(d.render(&[(g.path.clone(), g.source.clone().unwrap_or_default())]));
                continue;
            }
        };
        let again = volgraph::compile::compile(&g, &reg).unwrap();
        assert_eq!(c.wgsl, again.wgsl, "{}: emission is not deterministic", path.display());
        assert_eq!(c.plan, again.plan);
        let stem = path.file_stem().unwrap().to_string_lossy();
        let out = root().join("tests/out/graphs");
        if let Err(e) = snapshot(&out.join(format!("{stem}.wgsl")), &c.wgsl) {
            failures.push(e);
        }
        for pass in &c.passes {
            if let Err(e) = snapshot(&out.join(format!("{stem}.pass{}.wgsl", pass.node)), &pass.wgsl) {
                failures.push(e);
            }
        }
        let plan = serde_json::to_string_pretty(&c.plan).unwrap() + "\n";
        if let Err(e) = snapshot(&out.join(format!("{stem}.plan.json")), &plan) {
            failures.push(e);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn load_save_load_round_trips_every_graph() {
    for path in files_in("graphs") {
        let g = graph_file::load(&rel(&path)).unwrap();
        let text = graph_file::to_string(&g);
        let again = graph_file::parse(&rel(&path), &text).unwrap();
        assert_eq!(g, again, "{}: load → save → load changed the graph", path.display());
        assert_eq!(text, graph_file::to_string(&again), "{}: saving is not deterministic", path.display());
        // And through the file system, atomically.
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("case.toml");
        graph_file::save(&g, &out).unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), text);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "the temporary file was left behind");
    }
}

#[test]
fn every_broken_graph_gives_its_expected_diagnostics() {
    let reg = registry();
    let mut failures = Vec::new();
    let broken = files_in("tests/in/broken");
    assert!(broken.len() >= 18);
    for path in broken {
        let p = rel(&path);
        let text = match graph_file::load(&p) {
            Err(d) => d.render(&[]),
            Ok(g) => match volgraph::compile::compile(&g, &reg) {
                Ok(_) => {
                    failures.push(format!("{}: compiled, but it is broken", p.display()));
                    continue;
                }
                Err(d) => d.render(&[(g.path.clone(), g.source.clone().unwrap_or_default())]),
            },
        };
        // Every diagnostic names the graph file with a line and column.
        assert!(text.contains(&format!("{}:", p.display())), "{}: no file:line in\n{text}", p.display());
        let stem = path.file_stem().unwrap().to_string_lossy();
        if let Err(e) = snapshot(&root().join(format!("tests/out/broken/{stem}.txt")), &text) {
            failures.push(format!("{e}\n--- got ---\n{text}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A naga error in the composed shader is reported on the node whose code
/// caused it, with the node file's line — never as a bare WGSL line.
#[test]
fn naga_errors_are_mapped_back_to_the_node_and_its_file() {
    let reg = registry();
    let g = graph_file::load(Path::new("tests/in/mapping.toml")).unwrap();
    let c = volgraph::compile::compile(&g, &reg).unwrap();
    // Break node 2's body (classify.lut1d) inside the compiled text.
    let needle = "let x = window01(s.value, p.window_center, p.window_width);";
    let at = c.wgsl.find(needle).expect("node 2's body is in the shader");
    let broken = format!("{}let x = window01(s.value, p.window_center);{}", &c.wgsl[..at], &c.wgsl[at + needle.len()..]);
    let err = volgraph::compile::validate::validate(&broken, &c.source_map, &c.plan, &g).unwrap_err();
    let d = &err.0[0];
    assert_eq!(d.node, Some(2), "{d}");
    assert!(d.message.contains("nodes/classify/lut1d.wgsl line 2"), "{}", d.message);
}
