//! Empty-space skipping (issue 13): the picture never changes, skipping
//! happens where every stage allows it and not elsewhere, and edits that
//! change which bricks are empty are buffer writes.

use crate::common;
use common::*;

/// The graph at `path`, made small.
fn small(path: &std::path::Path, size: u32) -> Option<volgraph::graph::SceneGraph> {
    let mut g = volgraph::graph::file::load(path).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    if let Some(f) = absent_extra_data(&g) {
        cannot_run(format!("{}: {} is absent (scripts/fetch-real-ct.sh)", path.display(), f.display()));
        return None;
    }
    g.scene.size = [size, size];
    Some(g)
}

/// Every graph in `graphs/`, rendered with skipping on and off, gives the
/// same image; the graphs whose plan skips do skip samples.
#[test]
fn skipping_never_changes_the_picture() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let mut files: Vec<_> = std::fs::read_dir(root().join("graphs")).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let mut skipping = 0;
    for f in files.iter().filter(|p| p.extension().is_some_and(|e| e == "toml")) {
        let Some(mut g) = small(f, 40) else { continue };
        let on = r.prepare(&g, &reg).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let with = r.render_image(&on, &g, [40, 40]).unwrap();
        let counts = r.sample_counts(&on, &g, &reg, [40, 40]).unwrap();
        g.scene.skip = false;
        let off = r.prepare(&g, &reg).unwrap();
        let without = r.render_image(&off, &g, [40, 40]).unwrap();
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let d = max_diff(&with, &without);
        assert!(d <= 1, "{name}: skipping changed the image by {d}/255");
        if let Some(c) = counts {
            eprintln!("{name}: {:.1} % of {} samples skipped", 100.0 * c.skipped_fraction(), c.evaluated + c.skipped);
            skipping += 1;
        }
    }
    assert!(skipping >= 5, "only {skipping} graphs skip empty space");
}

/// Skipping is planned only where every stage says a transparent sample is
/// a no-op: front-to-back over lut1d/lut2d/masked chains does; peeling,
/// two-level objects and probes (whose kinds do not say so) do not.
#[test]
fn skipping_is_planned_only_where_every_stage_allows_it() {
    let reg = registry();
    let plan_of = |name: &str| {
        let g = volgraph::graph::file::load(&root().join("graphs").join(name)).unwrap_or_else(|d| panic!("{}", d.render(&[])));
        volgraph::compile::compile(&g, &reg).unwrap_or_else(|d| panic!("{name}: {}", d.render(&[]))).plan
    };
    for name in ["demo.toml", "avm_case.toml", "bench_4vol.toml", "pet_on_mr.toml"] {
        assert!(plan_of(name).skip, "{name} should skip");
    }
    for name in ["opacity_peeling.toml", "skull_peeling.toml", "segmented_multivolume.toml", "probe.toml"] {
        assert!(!plan_of(name).skip, "{name} must not skip");
    }
    // A MIP over the same chains keeps skipping (a transparent sample never
    // raises a maximum); MinIP and average do not (a transparent sample lowers them).
    let demo = std::fs::read_to_string(root().join("graphs/demo.toml")).unwrap();
    for (composite, skips) in [("composite.mip", true), ("composite.minip", false), ("composite.average", false)] {
        let text = demo.replace("composite.front_to_back", composite);
        assert_ne!(text, demo);
        let g = volgraph::graph::file::parse(&root().join("graphs/demo.toml"), &text).unwrap_or_else(|d| panic!("{}", d.render(&[])));
        let plan = volgraph::compile::compile(&g, &reg).unwrap_or_else(|d| panic!("{composite}: {}", d.render(&[]))).plan;
        assert_eq!(plan.skip, skips, "{composite}");
    }
}

/// A window edit that changes which bricks are empty rewrites the skipping
/// grid without a pipeline: the image equals a fresh prepare's and the same
/// graph's with skipping off, and the share of samples skipped follows.
#[test]
fn window_edits_rewrite_the_grid_not_the_pipeline() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let Some(mut g) = small(&root().join("graphs/demo.toml"), 40) else { return };
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let before = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    let skipped_before = r.sample_counts(prepared.as_ref().unwrap(), &g, &reg, [40, 40]).unwrap().unwrap();
    let grids = prepared.as_ref().unwrap().skip_grid_computes();
    assert_eq!(grids, 2, "one grid per chain at prepare");
    // A window low enough to make the scalp's faint values visible: fewer empty bricks.
    g.node_mut(2).unwrap().params.insert("window_center".into(), volgraph::value::Value::Float(40.0));
    r.sync(&mut prepared, &g, &reg).unwrap();
    assert_eq!(r.pipeline_builds(), builds, "a window edit built a pipeline");
    assert_eq!(prepared.as_ref().unwrap().skip_grid_computes(), grids + 1, "the other chain's grid was recomputed too");
    let edited = r.render_image(prepared.as_ref().unwrap(), &g, [40, 40]).unwrap();
    let skipped_after = r.sample_counts(prepared.as_ref().unwrap(), &g, &reg, [40, 40]).unwrap().unwrap();
    let computes = r.brick_range_computes();
    assert_edit_matches_fresh_prepare(&mut r, &g, &reg, &edited, &before, "window edit");
    assert_eq!(r.brick_range_computes(), computes, "a new prepare of the same volumes recomputed their brick ranges");
    assert!(
        skipped_after.skipped_fraction() < skipped_before.skipped_fraction(),
        "a wider visible range skipped no less: {:.3} → {:.3}",
        skipped_before.skipped_fraction(),
        skipped_after.skipped_fraction()
    );
    g.scene.skip = false;
    let off = r.prepare(&g, &reg).unwrap();
    let without = r.render_image(&off, &g, [40, 40]).unwrap();
    let d = max_diff(&edited, &without);
    assert!(d <= 1, "after the edit, skipping changed the image by {d}/255");
}

/// The jumps account for exactly the samples they pass over: under a MIP
/// (no early ray termination), samples run plus samples skipped with
/// skipping on equal the samples run with it off, up to one sample per
/// pixel where a jump's end and the loop's end round differently; and a
/// table transparent everywhere lets every ray jump its whole length.
#[test]
fn jumps_count_the_samples_they_pass_over() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let demo = std::fs::read_to_string(root().join("graphs/demo.toml")).unwrap();
    let text = demo.replace("composite.front_to_back", "composite.mip");
    let path = root().join("graphs/demo.toml");
    let mut g = volgraph::graph::file::parse(&path, &text).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    g.scene.size = [40, 40];
    let p = r.prepare(&g, &reg).unwrap();
    let on = r.sample_counts(&p, &g, &reg, [40, 40]).unwrap().expect("a MIP plan skips");
    g.scene.skip = false;
    let off = r.sample_counts(&p, &g, &reg, [40, 40]).unwrap().expect("statistics with skipping off");
    assert_eq!(off.skipped, 0, "nothing is skipped with scene.skip = false");
    assert!(on.skipped_fraction() > 0.5, "the MIP skipped only {:.3}", on.skipped_fraction());
    let total = on.evaluated + on.skipped;
    assert!(total.abs_diff(off.evaluated) <= 40 * 40, "skip on counts {total} samples, skip off {}", off.evaluated);
    // Both tables transparent: every brick is empty, no sample runs.
    g.scene.skip = true;
    for id in [2, 5] {
        g.node_mut(id).unwrap().params.insert("opacity".into(), volgraph::value::Value::Float(0.0));
    }
    let mut prepared = Some(p);
    r.sync(&mut prepared, &g, &reg).unwrap();
    let none = r.sample_counts(prepared.as_ref().unwrap(), &g, &reg, [40, 40]).unwrap().unwrap();
    assert_eq!(none.evaluated, 0, "with nothing visible {} samples still ran", none.evaluated);
    assert!(none.skipped.abs_diff(off.evaluated) <= 40 * 40, "{} skipped of {} samples", none.skipped, off.evaluated);
}
