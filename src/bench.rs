//! `volgraph bench`: the figures users quote. Compile time (graph →
//! validated WGSL), pipeline build time, median frame time, the number of
//! pipelines built while every parameter is edited (must be 0), and the time
//! from a structural edit to its first frame. Times are measured here and
//! reported; nothing asserts on them.

use crate::cli::{BenchArgs, apply_sets, load_graph, registry, render_diags};
use crate::graph::{Node, NodeSpans, SceneGraph};
use crate::registry::{ParamType, Registry, Stage};
use crate::render::Renderer;
use crate::value::Value;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Serialize)]
pub struct BenchReport {
    pub graph: String,
    pub device: String,
    pub size: [u32; 2],
    pub nodes: usize,
    pub volumes: usize,
    pub wgsl_lines: usize,
    /// Median over repeated compiles.
    pub compile_ms: f64,
    /// The same, phase by phase: check, plan, emit, naga parse, naga validate.
    pub phases_ms: BTreeMap<String, f64>,
    pub pipeline_ms: Option<f64>,
    pub frames: usize,
    pub median_frame_ms: Option<f64>,
    pub params_edited: usize,
    /// Must be 0: parameter edits never rebuild a pipeline.
    pub pipelines_built_by_param_edits: Option<u64>,
    /// Inserting a transform node into the first chain, through to its first frame.
    pub structural_edit_first_frame_ms: Option<f64>,
    /// Undoing that edit: the old structure's pipeline is a cache hit.
    pub structural_undo_first_frame_ms: Option<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { 0.0 } else { v[v.len() / 2] }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// A different valid value for a parameter, for the edit-every-param pass.
fn nudged(spec: &crate::registry::ParamSpec, current: &Value) -> Option<Value> {
    let lo_hi = spec.range.unwrap_or((f64::MIN, f64::MAX));
    let nudge = |x: f64| {
        let y = x * 0.9 + 0.01;
        if (lo_hi.0..=lo_hi.1).contains(&y) { y } else { x }
    };
    match (&spec.ty, current) {
        (ParamType::F32, v) => v.as_f64().map(|x| Value::Float(nudge(x))),
        (ParamType::Vec2 | ParamType::Vec3 | ParamType::Vec4, v) => {
            v.as_f64_list().map(|l| Value::List(l.into_iter().map(|x| Value::Float(nudge(x))).collect()))
        }
        (ParamType::Bool, Value::Bool(b)) => Some(Value::Bool(!b)),
        (ParamType::Enum(c), Value::Str(s)) => c.iter().find(|x| *x != s).map(|x| Value::Str(x.clone())),
        (ParamType::Tf, _) => Some(Value::Str("hot".into())),
        _ => None,
    }
}

pub fn run(dirs: &[PathBuf], args: BenchArgs) -> Result<(), String> {
    let reg = registry(dirs)?;
    let mut g = load_graph(&args.graph)?;
    apply_sets(&mut g, &args.set)?;
    if let Some(s) = args.size {
        g.scene.size = s;
    }
    let report = measure(&g, &reg, args.frames, args.compile_only).map_err(|e| match e {
        crate::render::RenderError::Graph(d) => render_diags(&d, Some(&g)),
        other => other.to_string(),
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    } else {
        print_report(&report);
    }
    Ok(())
}

pub fn measure(g: &SceneGraph, reg: &Registry, frames: usize, compile_only: bool) -> Result<BenchReport, crate::render::RenderError> {
    use crate::render::RenderError;
    let compiled = crate::compile::compile(g, reg).map_err(RenderError::Graph)?;
    let mut compile_times = Vec::new();
    let mut phases: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for _ in 0..20 {
        let t = Instant::now();
        let _ = crate::compile::compile(g, reg).map_err(RenderError::Graph)?;
        compile_times.push(ms(t));
        // Phase by phase, for the breakdown.
        let t = Instant::now();
        crate::check::check(g, reg).map_err(RenderError::Graph)?;
        phases.entry("1 check".into()).or_default().push(ms(t));
        let t = Instant::now();
        let plan = crate::compile::plan::plan(g, reg).map_err(RenderError::Graph)?;
        phases.entry("2 plan".into()).or_default().push(ms(t));
        let t = Instant::now();
        let (wgsl, _) = crate::compile::emit::emit(&plan, g, reg);
        phases.entry("3 emit".into()).or_default().push(ms(t));
        let t = Instant::now();
        let module = naga::front::wgsl::parse_str(&wgsl).map_err(|e| RenderError::Gpu(e.message().to_string()))?;
        phases.entry("4 naga parse".into()).or_default().push(ms(t));
        let t = Instant::now();
        let _ = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty()).validate(&module);
        phases.entry("5 naga validate".into()).or_default().push(ms(t));
    }
    let mut report = BenchReport {
        graph: g.path.display().to_string(),
        device: String::new(),
        size: g.scene.size,
        nodes: g.nodes().count(),
        volumes: compiled.plan.volumes.len(),
        wgsl_lines: compiled.wgsl.lines().count(),
        compile_ms: median(compile_times),
        phases_ms: phases.into_iter().map(|(k, v)| (k, median(v))).collect(),
        pipeline_ms: None,
        frames,
        median_frame_ms: None,
        params_edited: 0,
        pipelines_built_by_param_edits: None,
        structural_edit_first_frame_ms: None,
        structural_undo_first_frame_ms: None,
    };
    if compile_only {
        report.device = "none (compile only)".into();
        return Ok(report);
    }
    let mut r = Renderer::new()?;
    report.device = r.gpu.describe();
    // Load volumes first so the pipeline figure is the pipeline alone.
    for slot in &compiled.plan.volumes {
        r.volumes.get(&g.resolve_path(&slot.file))?;
    }
    let t = Instant::now();
    let mut prepared = Some(r.prepare(g, reg)?);
    report.pipeline_ms = Some(ms(t));
    let size = g.scene.size;
    let p = prepared.as_ref().expect("just prepared");
    r.render_image(p, g, size)?; // warm-up
    let mut times = Vec::new();
    for _ in 0..frames.max(1) {
        let t = Instant::now();
        r.render_image(p, g, size)?;
        times.push(ms(t));
    }
    report.median_frame_ms = Some(median(times));

    // Edit every parameter of every planned node, one at a time, rendering each.
    let before = r.pipeline_builds();
    let mut edited = g.clone();
    let ids: Vec<u32> = compiled.plan.instances.iter().map(|i| i.node).collect();
    for id in ids {
        let Some(kind) = edited.node(id).and_then(|n| reg.kind(&n.kind)).cloned() else { continue };
        for spec in &kind.params {
            if matches!(spec.ty, ParamType::Path | ParamType::Str) {
                continue;
            }
            let current = edited.node(id).and_then(|n| n.params.get(&spec.name).cloned()).or(spec.default.clone());
            let Some(new) = current.as_ref().and_then(|c| nudged(spec, c)) else { continue };
            if spec.check(&new).is_err() {
                continue;
            }
            if let Some(n) = edited.node_mut(id) {
                n.params.insert(spec.name.clone(), new);
            }
            r.sync(&mut prepared, &edited, reg)?;
            r.render_image(prepared.as_ref().expect("synced"), &edited, size)?;
            report.params_edited += 1;
        }
    }
    report.pipelines_built_by_param_edits = Some(r.pipeline_builds() - before);

    // Structural edit: insert a transform after the first chain's volume.
    let chain = &compiled.plan.chains[0];
    let first_consumer = chain.transforms.first().copied().or(chain.clips.first().copied()).unwrap_or(chain.classify);
    let mut structural = g.clone();
    let new_id = structural.next_id();
    let _ = structural.add_node(Node {
        id: new_id,
        kind: "transform".into(),
        label: None,
        params: BTreeMap::new(),
        spans: NodeSpans::default(),
    });
    structural.disconnect(first_consumer, "in");
    structural.connect(chain.volume, new_id, "in");
    structural.connect(new_id, first_consumer, "in");
    if reg.kind("transform").map(|k| k.stage) == Some(Stage::Transform) {
        let t = Instant::now();
        r.sync(&mut prepared, &structural, reg)?;
        r.render_image(prepared.as_ref().expect("synced"), &structural, size)?;
        report.structural_edit_first_frame_ms = Some(ms(t));
        let t = Instant::now();
        r.sync(&mut prepared, g, reg)?;
        r.render_image(prepared.as_ref().expect("synced"), g, size)?;
        report.structural_undo_first_frame_ms = Some(ms(t));
    }
    Ok(report)
}

fn print_report(r: &BenchReport) {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2} ms"));
    println!("graph:        {}", r.graph);
    println!("device:       {}", r.device);
    println!("size:         {}x{}, {} nodes, {} volumes, {} WGSL lines", r.size[0], r.size[1], r.nodes, r.volumes, r.wgsl_lines);
    println!("compile:      {:.3} ms (graph → validated WGSL, median of 20)", r.compile_ms);
    let phases: Vec<String> = r.phases_ms.iter().map(|(k, v)| format!("{} {v:.3}", &k[2..])).collect();
    println!("  phases (ms): {}", phases.join(", "));
    println!("pipeline:     {}", opt(r.pipeline_ms));
    println!("frame:        {} (median of {})", opt(r.median_frame_ms), r.frames);
    if let Some(b) = r.pipelines_built_by_param_edits {
        println!("param edits:  {} edited, {} pipelines built", r.params_edited, b);
    }
    println!("structural edit → first frame: {}", opt(r.structural_edit_first_frame_ms));
    println!("undo (cache hit) → first frame: {}", opt(r.structural_undo_first_frame_ms));
}
