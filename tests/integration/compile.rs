//! Tier 1: every graph in graphs/ checks, compiles and validates; its WGSL
//! (and each volume pass's compute module) and plan are snapshot-tested (tests/out/graphs/, like naga's tests/out);
//! emission is deterministic; load → save → load is lossless; and every
//! broken graph in tests/in/broken/ gives the diagnostic text in
//! tests/out/broken/. A mismatch prints a unified diff and the bless command;
//! a snapshot file that no current input produces (an orphan) fails too. Set
//! VOLGRAPH_BLESS=1 to rewrite snapshots — then read the diff before
//! committing it.

use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use volgraph::graph::file as graph_file;

fn bless() -> bool {
    std::env::var_os("VOLGRAPH_BLESS").is_some()
}

/// The command that rewrites the snapshots, for failure messages.
const BLESS: &str = "VOLGRAPH_BLESS=1 cargo test --test integration compile::";

/// At most this many lines of unified diff per mismatching snapshot.
const MAX_DIFF_LINES: usize = 80;

/// A unified diff of `want` (the snapshot `name`) against `got` (the
/// output), three lines of context, cut after [`MAX_DIFF_LINES`] lines.
fn unified_diff(name: &str, want: &str, got: &str) -> String {
    let diff = similar::TextDiff::from_lines(want, got);
    let text = diff.unified_diff().context_radius(3).header(&format!("{name} (snapshot)"), "output").to_string();
    let lines: Vec<&str> = text.lines().collect();
    let mut out = lines[..lines.len().min(MAX_DIFF_LINES)].join("\n");
    if lines.len() > MAX_DIFF_LINES {
        out.push_str(&format!("\n… {} more diff lines", lines.len() - MAX_DIFF_LINES));
    }
    out
}

/// Compares `actual` with the file at `expected`, or writes it when
/// blessing. A mismatch is reported with a unified diff.
fn snapshot(expected: &Path, actual: &str) -> Result<(), String> {
    if bless() {
        std::fs::create_dir_all(expected.parent().unwrap()).unwrap();
        std::fs::write(expected, actual).unwrap();
        return Ok(());
    }
    let name = rel(expected).display().to_string();
    let want = std::fs::read_to_string(expected).map_err(|e| {
        let head: Vec<&str> = actual.lines().take(20).collect();
        format!("{name}: {e} (run with VOLGRAPH_BLESS=1 to create it); the output begins:\n{}", head.join("\n"))
    })?;
    if want == actual {
        return Ok(());
    }
    let line =
        want.lines().zip(actual.lines()).position(|(a, b)| a != b).map_or(want.lines().count().min(actual.lines().count()) + 1, |l| l + 1);
    Err(format!("{name} differs from the output at line {line}:\n{}", unified_diff(&name, &want, actual)))
}

/// Fails with every snapshot failure, then the bless command.
fn assert_no_failures(failures: &[String]) {
    assert!(
        failures.is_empty(),
        "{}\n\n{} snapshot problem(s). If the new output is intended: {BLESS} (then read the diff before committing it)",
        failures.join("\n\n"),
        failures.len()
    );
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

/// What the snapshots of one graph in graphs/ hold: its file name under
/// tests/out/graphs/ and its text, for the shader, each volume pass's
/// compute module and the plan.
enum GraphOutputs {
    Files(Vec<(String, String)>),
    /// Real data in data-extra/ is absent (the reason).
    NoData(String),
    /// It does not compile (the rendered diagnostics).
    Failed(String),
}

fn graph_outputs(path: &Path, reg: &volgraph::registry::Registry) -> GraphOutputs {
    let g = graph_file::load(&rel(path)).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    // Real data fetched on demand (data-extra/): its snapshot is checked where it is present.
    if let Some(f) = absent_extra_data(&g) {
        return GraphOutputs::NoData(format!(
            "{}: {} is absent (scripts/fetch-real-ct.sh fetches it)",
            rel(path).display(),
            rel(&f).display()
        ));
    }
    let c = match volgraph::compile::compile(&g, reg) {
        Ok(c) => c,
        Err(d) => return GraphOutputs::Failed(d.render(&[(g.path.clone(), g.source.clone().unwrap_or_default())])),
    };
    let again = volgraph::compile::compile(&g, reg).unwrap();
    assert_eq!(c.wgsl, again.wgsl, "{}: emission is not deterministic", path.display());
    assert_eq!(c.plan, again.plan);
    let stem = path.file_stem().unwrap().to_string_lossy();
    let mut files = vec![(format!("{stem}.wgsl"), c.wgsl.clone())];
    for pass in &c.passes {
        files.push((format!("{stem}.pass{}.wgsl", pass.node), pass.wgsl.clone()));
    }
    files.push((format!("{stem}.plan.json"), serde_json::to_string_pretty(&c.plan).unwrap() + "\n"));
    GraphOutputs::Files(files)
}

#[test]
fn every_graph_compiles_validates_and_matches_its_snapshot() {
    let reg = registry();
    let graphs = files_in("graphs");
    assert!(!graphs.is_empty());
    let mut failures = Vec::new();
    let out = root().join("tests/out/graphs");
    for path in &graphs {
        match graph_outputs(path, &reg) {
            GraphOutputs::NoData(reason) => cannot_run(reason),
            GraphOutputs::Failed(d) => failures.push(d),
            GraphOutputs::Files(files) => {
                for (name, text) in files {
                    if let Err(e) = snapshot(&out.join(name), &text) {
                        failures.push(e);
                    }
                }
            }
        }
    }
    assert_no_failures(&failures);
}

/// Every file under tests/out/graphs/ and tests/out/broken/ is one that a
/// current input writes: a graph's `<stem>.wgsl`, `<stem>.plan.json` and
/// `<stem>.pass<node>.wgsl` for each of its volume passes; a broken graph's
/// `<stem>.txt`. A snapshot left behind by a deleted or renamed graph, or by
/// a pass that is gone, fails here (it would otherwise be checked by nothing).
#[test]
fn every_snapshot_file_has_a_current_input() {
    let reg = registry();
    let mut expected = std::collections::BTreeSet::new();
    // Graphs that do not compile (the snapshot test reports them) or lack
    // their data: any file of the snapshot's shape for their stem counts.
    let mut unknown_passes = Vec::new();
    for path in files_in("graphs") {
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        match graph_outputs(&path, &reg) {
            GraphOutputs::Files(files) => expected.extend(files.into_iter().map(|(name, _)| format!("tests/out/graphs/{name}"))),
            GraphOutputs::NoData(reason) => {
                cannot_run(format!("{reason}: its volume passes are unknown"));
                unknown_passes.push(stem);
            }
            GraphOutputs::Failed(_) => unknown_passes.push(stem),
        }
    }
    for path in files_in("tests/in/broken") {
        expected.insert(format!("tests/out/broken/{}.txt", path.file_stem().unwrap().to_string_lossy()));
    }
    let of_unknown = |name: &str| {
        unknown_passes.iter().any(|stem| {
            name == format!("{stem}.wgsl")
                || name == format!("{stem}.plan.json")
                || name
                    .strip_prefix(&format!("{stem}.pass"))
                    .and_then(|r| r.strip_suffix(".wgsl"))
                    .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        })
    };
    let mut found = Vec::new();
    for dir in ["tests/out/graphs", "tests/out/broken"] {
        walk(&root().join(dir), &mut found);
    }
    found.sort();
    let orphans: Vec<String> = found
        .iter()
        .map(|p| rel(p).to_string_lossy().replace('\\', "/"))
        .filter(|name| {
            let produced = expected.contains(name) || name.strip_prefix("tests/out/graphs/").is_some_and(of_unknown);
            !produced
        })
        .collect();
    assert!(
        orphans.is_empty(),
        "{} snapshot file(s) that no input in graphs/ or tests/in/broken/ produces:\n  {}\nDelete them (git rm {}) or restore their inputs.",
        orphans.len(),
        orphans.join("\n  "),
        orphans.join(" ")
    );
    // The check sees the snapshots at all.
    assert!(found.iter().any(|p| p.extension().is_some_and(|e| e == "wgsl")), "no snapshot found under tests/out/graphs/");
}

/// Every file under `dir`, recursively.
fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = e.unwrap().path();
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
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

/// Stereo, near plane, lens shift and fly navigation are saved with the
/// case (and only where they differ from the defaults, so mono cases keep
/// their text).
#[test]
fn stereo_and_fly_settings_round_trip() {
    let base = graph_file::load(&rel(Path::new("graphs/demo.toml"))).unwrap();
    assert!(!graph_file::to_string(&base).contains("stereo"), "a mono case writes no stereo keys");
    let mut g = base.clone();
    g.scene.stereo =
        volgraph::graph::Stereo { mode: volgraph::graph::StereoMode::Anaglyph, eye_separation: 42.5, convergence: Some(310.0) };
    g.camera = g.camera.endoscopic();
    g.camera.shift = [0.25, -0.5];
    g.camera.fly_speed = Some(12.0);
    let text = graph_file::to_string(&g);
    for key in [
        "stereo = \"anaglyph\"",
        "eye_separation = 42.5",
        "convergence = 310.0",
        "navigation = \"fly\"",
        "fly_speed = 12.0",
        "shift = [0.25, -0.5]",
        "fov_y = 100.0",
    ] {
        assert!(text.contains(key), "`{key}` not saved:\n{text}");
    }
    let again = graph_file::parse(&g.path, &text).unwrap();
    assert_eq!(again.scene, g.scene);
    assert_eq!(again.camera, g.camera);
    assert_eq!(graph_file::to_string(&again), text);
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
            failures.push(e);
        }
    }
    assert_no_failures(&failures);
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

/// A one-chain graph over a constant volume with classify kind `classify`.
fn one_chain(dir: &Path, classify: &str) -> volgraph::graph::SceneGraph {
    let mut v = volgraph::phantom::Phantom::centred([8, 8, 8], [1.0; 3]);
    v.fill(|_, _| 0.5);
    v.write_nifti(&dir.join("half.nii")).unwrap();
    let text = G::new(16, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], "")
        .node(1, "volume", "", "file = \"half.nii\"")
        .node(2, classify, "in = 1", "")
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "composite.front_to_back", "in = 3", "")
        .text;
    graph_in(dir, &format!("{}.toml", classify.replace('.', "_")), &text)
}

/// Declares `name` at the start of a line (`fn name(`, `const name:`, `struct name {`).
fn declares(wgsl: &str, decl: &str) -> bool {
    wgsl.lines().any(|l| l.starts_with(decl))
}

/// A shader holds the prelude items its code reaches and no others: a
/// graph with no 2D table has no `lut2d_lookup` (nor its `LUT2D_ROWS`);
/// one with a `classify.lut2d` has it and what it calls (`lut_lookup`,
/// which needs `LUT_WIDTH`), and neither has the polygon or skull-peeling
/// helpers that no node of theirs uses.
#[test]
fn a_shader_holds_only_the_prelude_items_its_code_reaches() {
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let c1 = volgraph::compile::compile(&one_chain(dir.path(), "classify.lut1d"), &reg).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    let c2 = volgraph::compile::compile(&one_chain(dir.path(), "classify.lut2d"), &reg).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    assert!(!declares(&c1.wgsl, "fn lut2d_lookup(") && !declares(&c1.wgsl, "const LUT2D_ROWS:"), "a 1D-only shader has lut2d_lookup");
    for decl in ["fn lut_lookup(", "const LUT_WIDTH:", "fn window01("] {
        assert!(declares(&c1.wgsl, decl), "the lut1d shader lacks `{decl}`");
    }
    for decl in ["fn lut2d_lookup(", "const LUT2D_ROWS:", "fn lut_lookup(", "const LUT_WIDTH:"] {
        assert!(declares(&c2.wgsl, decl), "the lut2d shader lacks `{decl}`");
    }
    for c in [&c1, &c2] {
        for decl in ["fn polygon_contains(", "struct Polygon {", "fn skull_peel_step(", "struct SkullPeel {", "const PI:"] {
            assert!(!declares(&c.wgsl, decl), "a shader that never uses it has `{decl}`");
        }
        // What every ray caster needs is there.
        for decl in ["struct Frame {", "struct VolumeInfo {", "fn camera_ray(", "fn ray_box(", "var<private> frag_pixel:"] {
            assert!(declares(&c.wgsl, decl), "the shader lacks `{decl}`");
        }
    }
}

/// In every graph's shader and volume pass: the prelude spans are whole
/// items of the prelude, verbatim, in prelude order, each one its own
/// `Origin::Prelude` span; and every named item kept is named by code
/// outside it (no item rides along unnamed).
#[test]
fn every_shader_holds_whole_prelude_items_in_order() {
    use volgraph::compile::{Origin, prelude::prelude};
    let reg = registry();
    let p = prelude();
    // How often each identifier occurs (comments dropped line by line: the
    // prelude and the generated code have no block comments).
    let counts = |s: &str| -> std::collections::HashMap<String, usize> {
        let mut m = std::collections::HashMap::new();
        for w in s
            .lines()
            .map(|l| l.split("//").next().unwrap())
            .flat_map(|l| l.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')))
            .filter(|w| !w.is_empty())
        {
            *m.entry(w.to_string()).or_insert(0) += 1;
        }
        m
    };
    let mut checked = 0;
    for path in files_in("graphs") {
        let g = graph_file::load(&rel(&path)).unwrap();
        if absent_extra_data(&g).is_some() {
            continue;
        }
        let c = volgraph::compile::compile(&g, &reg).unwrap();
        let mut modules = vec![(&c.wgsl, &c.source_map)];
        modules.extend(c.passes.iter().map(|m| (&m.wgsl, &m.source_map)));
        for (wgsl, map) in modules {
            let all = counts(wgsl);
            let mut last = None;
            let mut kept = 0;
            for (range, origin) in &map.spans {
                if *origin != Origin::Prelude {
                    continue;
                }
                let text = &wgsl[range.clone()];
                let at = p
                    .items
                    .iter()
                    .position(|it| text == it.text || text.strip_prefix('\n') == Some(it.text))
                    .unwrap_or_else(|| panic!("{}: a prelude span that is no item:\n{text}", path.display()));
                assert!(last.is_none_or(|l| l < at), "{}: prelude items out of order", path.display());
                last = Some(at);
                kept += 1;
                if let Some(name) = p.items[at].name {
                    let own = counts(text).get(name).copied().unwrap_or(0);
                    assert!(all[name] > own, "{}: `{name}` is kept but nothing else names it", path.display());
                }
            }
            assert!(kept > 5, "{}: only {kept} prelude items", path.display());
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} shaders checked");
}

/// Instances of one kind share one body: bench_4vol's six lut1d classifies
/// (nodes 12, 16, …, 32) are one `n12_classify`, called with each instance's
/// own uniform member, and the parameter struct of a sharing instance is the
/// first one's type.
#[test]
fn instances_of_a_kind_share_one_body_with_their_own_parameters() {
    let reg = registry();
    let g = graph_file::load(Path::new("graphs/bench_4vol.toml")).unwrap();
    let c = volgraph::compile::compile(&g, &reg).unwrap();
    let lut1d: Vec<u32> = c.plan.instances.iter().filter(|i| i.kind == "classify.lut1d").map(|i| i.node).collect();
    assert!(lut1d.len() >= 3, "bench_4vol has several lut1d instances: {lut1d:?}");
    let owner = lut1d[0];
    assert!(declares(&c.wgsl, &format!("fn n{owner}_classify(")));
    for &n in &lut1d[1..] {
        assert!(!declares(&c.wgsl, &format!("fn n{n}_classify(")), "node {n} has a body of its own");
        assert!(!declares(&c.wgsl, &format!("struct n{n}_Params ")), "node {n} has a struct of its own");
        assert!(c.wgsl.contains(&format!("n{n}: n{owner}_Params,")), "node {n}'s uniform member is not of n{owner}_Params");
        assert!(c.wgsl.contains(&format!("n{owner}_classify(")) && c.wgsl.contains(&format!(", params.n{n});")));
    }
    // Every instance's call passes its own member: as many calls as instances.
    assert_eq!(c.wgsl.matches(&format!("= n{owner}_classify(")).count(), lut1d.len());
}
