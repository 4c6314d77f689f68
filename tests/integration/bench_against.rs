//! The composed avm_case shader against the hand-written reference ray caster
//! (benches/avm_case_reference.wgsl) that `volgraph bench` times it against
//! (VOLGRAPH_BENCH_AGAINST): both run on the same prepared buffers and bind
//! groups and must give the same image, before and after parameter edits
//! (so the reference reads its parameters from the uniform). No timings here.

use crate::common;
use common::*;
use volgraph::graph::{SceneGraph, file as graph_file};
use volgraph::render::{Prepared, RenderError, Renderer};
use volgraph::value::Value;

fn avm_case() -> SceneGraph {
    let mut g = graph_file::load(&root().join("graphs/avm_case.toml")).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    g.scene.size = [48, 48];
    g.scene.step = 1.0;
    g
}

fn reference_wgsl() -> String {
    std::fs::read_to_string(root().join("benches/avm_case_reference.wgsl")).expect("benches/avm_case_reference.wgsl")
}

/// Max channel difference ≤ 2 on ≥ 99.5% of the pixels, ≤ 8 everywhere.
fn assert_agree(generated: &image::RgbaImage, hand: &image::RgbaImage, what: &str) {
    let (max, over) = volgraph::bench::image_agreement(generated, hand);
    let n = (generated.width() * generated.height()) as usize;
    eprintln!("{what}: max channel difference {max}/255, {over} of {n} pixels over 2/255");
    assert!(max <= 8, "{what}: images differ by up to {max}/255");
    assert!(over * 1000 <= n * 5, "{what}: {over} of {n} pixels differ by more than 2/255");
}

/// Pixels that differ between two images.
fn changed(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    a.pixels().zip(b.pixels()).filter(|(x, y)| x != y).count()
}

#[test]
fn hand_written_avm_case_matches_generated_and_follows_parameters() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let mut g = avm_case();
    let mut prepared: Option<Prepared> = Some(r.prepare(&g, &reg).unwrap_or_else(|e| panic!("prepare: {e}")));
    let hw = r.hand_written(prepared.as_ref().unwrap(), &reference_wgsl()).unwrap_or_else(|e| panic!("{e}"));
    let both = |r: &Renderer, p: &Prepared, g: &SceneGraph| {
        let generated = r.render_image(p, g, g.scene.size).unwrap_or_else(|e| panic!("render: {e}"));
        let hand = r.render_image_hand_written(p, g, g.scene.size, &hw).unwrap_or_else(|e| panic!("render hand-written: {e}"));
        (generated, hand)
    };
    let (gen0, hand0) = both(&r, prepared.as_ref().unwrap(), &g);
    keep(&gen0, "against_avm_generated.png");
    keep(&hand0, "against_avm_hand_written.png");
    assert_agree(&gen0, &hand0, "avm_case");
    let bg = image::Rgba([0u8, 0, 0, 255]);
    let covered = gen0.pixels().filter(|p| **p != bg).count();
    assert!(covered > 48 * 48 / 8, "only {covered} pixels show anything");

    // Parameter edits: uniform writes only, the same pipelines, both images follow.
    let builds = r.pipeline_builds();
    // (node, parameter, value, whether the picture must change)
    let mut edits: Vec<(u32, &str, Value, bool)> = vec![
        (5, "point", Value::List([30.0, -25.0, 28.0].into_iter().map(Value::Float).collect()), true),
        (11, "opacity_inside", Value::Float(0.15), true),
        (21, "window_center", Value::Float(0.3), true),
        (33, "falloff", Value::Str("linear".into()), true),
    ];
    // The gradient source, where shade.phong has that choice: precomputed
    // gradient textures (the same gradients up to rounding, as the trilinear
    // field's central differences are the interpolated voxel-centre ones).
    if reg.kind("shade.phong").is_some_and(|k| k.params.iter().any(|p| p.name == "gradient")) {
        edits.push((12, "gradient", Value::Str("precomputed".into()), false));
    }
    let (mut last_gen, mut last_hand) = (gen0, hand0);
    for (id, param, value, must_change) in edits {
        g.node_mut(id).unwrap().params.insert(param.into(), value);
        r.sync(&mut prepared, &g, &reg).unwrap_or_else(|e| panic!("sync: {e}"));
        assert_eq!(r.pipeline_builds(), builds, "editing {id}.{param} built a pipeline");
        let (generated, hand) = both(&r, prepared.as_ref().unwrap(), &g);
        let what = format!("after {id}.{param}");
        assert_agree(&generated, &hand, &what);
        if must_change {
            let (cg, ch) = (changed(&last_gen, &generated), changed(&last_hand, &hand));
            assert!(cg > 20, "{what}: the generated image hardly changed ({cg} pixels)");
            assert!(ch > 20, "{what}: the hand-written image hardly changed ({ch} pixels)");
        }
        keep(&hand, &format!("against_avm_hand_written_{id}_{param}.png"));
        (last_gen, last_hand) = (generated, hand);
    }
}

#[test]
fn bad_hand_written_shaders_are_gpu_errors() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let g = avm_case();
    let p = r.prepare(&g, &reg).unwrap_or_else(|e| panic!("prepare: {e}"));
    // Does not parse.
    let err = r.hand_written(&p, "fn fs_main( {").err().expect("a parse error");
    assert!(matches!(err, RenderError::Gpu(_)), "{err}");
    // Valid WGSL, but it uses a binding the prepared layout does not have.
    let wrong = reference_wgsl()
        .replace(
            "@group(0) @binding(2) var lut_atlas",
            "@group(0) @binding(7) var<uniform> extra: vec4f;\n@group(0) @binding(2) var lut_atlas",
        )
        .replace("let bg = frame.background;", "let bg = frame.background + 0.0 * extra;");
    assert!(wrong.contains("0.0 * extra"));
    let err = r.hand_written(&p, &wrong).err().expect("a layout mismatch");
    assert!(matches!(err, RenderError::Gpu(_)), "{err}");
}
