//! `volgraph bench`: the figures users quote. Compile time (graph →
//! validated WGSL), pipeline build time, median frame time, the number of
//! pipelines built while every parameter is edited (must be 0), and the time
//! from a structural edit to its first frame. Times are measured here and
//! reported; nothing asserts on them.
//!
//! With `VOLGRAPH_BENCH_AGAINST=path/to/shader.wgsl` in the environment the
//! composed shader is also timed against that hand-written WGSL (e.g.
//! `benches/avm_case_reference.wgsl` for `graphs/avm_case.toml`): it must
//! declare the same bindings and uniform layouts as the generated shader, so
//! it runs on the same prepared buffers and bind groups. Its pipeline is built
//! once, then generated and hand-written frames alternate (so machine noise
//! hits both) for the same number of frames; the report's `against` gives its
//! median frame time, the ratio generated / hand-written and how far the two
//! images differ.

use crate::graph::{Node, NodeSpans, SceneGraph};
use crate::registry::{ParamType, Registry, Stage};
use crate::render::Renderer;
use crate::value::Value;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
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
    /// The first frame after the pipeline build: on llvmpipe it includes
    /// compiling the fragment shader to machine code, which happens at first draw.
    pub first_frame_ms: Option<f64>,
    pub frames: usize,
    pub median_frame_ms: Option<f64>,
    /// One frame's samples run and jumped over by empty-space skipping
    /// (None where the plan does not skip, or with `scene.skip = false`).
    pub samples: Option<crate::render::SampleCounts>,
    /// `samples`' skipped share.
    pub skipped_fraction: Option<f64>,
    pub params_edited: usize,
    /// Must be 0: parameter edits never rebuild a pipeline.
    pub pipelines_built_by_param_edits: Option<u64>,
    /// Inserting a transform node into the first chain, through to its first frame.
    pub structural_edit_first_frame_ms: Option<f64>,
    /// Undoing that edit: the old structure's pipeline is a cache hit.
    pub structural_undo_first_frame_ms: Option<f64>,
    /// The composed shader against a hand-written one ([`AGAINST_ENV`]).
    pub against: Option<AgainstReport>,
    /// What each volume slot holds on the GPU (texture format, bytes per
    /// voxel, gradients), after the first frame.
    pub gpu_memory: Vec<crate::render::SlotMemory>,
    /// What the case needs, estimated before anything is allocated (the
    /// figure `--gpu-memory` is checked against).
    pub gpu_need: Option<crate::render::budget::MemoryNeed>,
    /// Reading the volume files, before `pipeline_ms` (load to first frame
    /// is this + `pipeline_ms` + `first_frame_ms`).
    pub load_ms: Option<f64>,
    /// Volumes drawn at a coarser level than their files, and why.
    pub level_notices: Vec<String>,
}

/// The environment variable naming a hand-written WGSL file to time the
/// composed shader against.
pub const AGAINST_ENV: &str = "VOLGRAPH_BENCH_AGAINST";

/// A hand-written shader to compare with: its file (as given) and its text.
#[derive(Debug, Clone)]
pub struct Against {
    pub shader: String,
    pub wgsl: String,
}

impl Against {
    pub fn load(path: &Path) -> Result<Against, String> {
        let wgsl = std::fs::read_to_string(path).map_err(|e| format!("{AGAINST_ENV}={}: {e}", path.display()))?;
        Ok(Against { shader: path.display().to_string(), wgsl })
    }

    /// The shader [`AGAINST_ENV`] names, if it is set (and not empty).
    pub fn from_env() -> Result<Option<Against>, String> {
        match std::env::var_os(AGAINST_ENV) {
            Some(p) if !p.is_empty() => Against::load(Path::new(&p)).map(Some),
            _ => Ok(None),
        }
    }
}

#[derive(Debug, Serialize)]
pub struct AgainstReport {
    /// The hand-written WGSL file.
    pub shader: String,
    /// Median hand-written frame time, from the same interleaved run as `median_frame_ms`.
    pub median_frame_ms: f64,
    /// Its first frame, which includes any compile the driver does at first draw.
    pub first_frame_ms: f64,
    /// Building its pipeline (shader module and render pipeline).
    pub pipeline_ms: f64,
    /// Generated / hand-written median frame time (below 1: the composed shader is faster).
    pub ratio: f64,
    /// Largest per-channel difference (of 255) between the two images.
    pub max_channel_diff: u8,
    /// Pixels with some channel more than 2/255 apart.
    pub pixels_over_2: usize,
}

/// The largest per-channel difference between two images and the number of
/// pixels with some channel off by more than 2; (255, all pixels) if their
/// sizes differ.
pub fn image_agreement(a: &image::RgbaImage, b: &image::RgbaImage) -> (u8, usize) {
    if a.dimensions() != b.dimensions() {
        return (u8::MAX, a.pixels().len().max(b.pixels().len()));
    }
    let mut max = 0u8;
    let mut over = 0usize;
    for (pa, pb) in a.as_raw().chunks_exact(4).zip(b.as_raw().chunks_exact(4)) {
        let d = pa.iter().zip(pb).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0);
        max = max.max(d);
        over += usize::from(d > 2);
    }
    (max, over)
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

/// What to measure: `frames` frames (after a warm-up), or only the compiler;
/// optionally against a hand-written shader.
#[derive(Debug, Clone, Default)]
pub struct BenchSpec {
    pub frames: usize,
    /// Only time the compiler (graph → validated WGSL); needs no GPU.
    pub compile_only: bool,
    pub against: Option<Against>,
    /// The renderer's GPU memory budget (`--gpu-memory`).
    pub gpu_memory: Option<u64>,
}

/// Measures `g` as `spec` says (see the module docs for what is measured).
pub fn measure(g: &SceneGraph, reg: &Registry, spec: &BenchSpec) -> Result<BenchReport, crate::render::RenderError> {
    let (frames, compile_only, against) = (spec.frames, spec.compile_only, spec.against.as_ref());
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
        first_frame_ms: None,
        frames,
        median_frame_ms: None,
        samples: None,
        skipped_fraction: None,
        params_edited: 0,
        pipelines_built_by_param_edits: None,
        structural_edit_first_frame_ms: None,
        structural_undo_first_frame_ms: None,
        against: None,
        gpu_memory: Vec::new(),
        gpu_need: None,
        load_ms: None,
        level_notices: Vec::new(),
    };
    if compile_only {
        report.device = "none (compile only)".into();
        return Ok(report);
    }
    let mut r = Renderer::new()?;
    r.budget = spec.gpu_memory;
    report.device = r.gpu.describe();
    // Load volumes first so the pipeline figure is the pipeline alone.
    let t = Instant::now();
    let mut loaded = Vec::new();
    for slot in &compiled.plan.volumes {
        loaded.push(r.volumes.get(&g.resolve_path(&slot.file))?);
    }
    report.load_ms = Some(ms(t));
    report.gpu_need = Some(crate::render::budget::estimate(&compiled.plan, g, reg, &loaded, r.gpu.has_r16_unorm())?);
    let t = Instant::now();
    let mut prepared = Some(r.prepare(g, reg)?);
    report.pipeline_ms = Some(ms(t));
    let size = g.scene.size;
    let p = prepared.as_ref().expect("just prepared");
    let t = Instant::now();
    let hand_written = against.map(|a| r.hand_written(p, &a.wgsl)).transpose()?;
    let hw_pipeline = ms(t);
    // Warm-up; a driver may compile the shader at its first draw (llvmpipe does).
    let t = Instant::now();
    let generated_image = r.render_image(p, g, size)?;
    report.first_frame_ms = Some(ms(t));
    report.gpu_memory = p.gpu_memory();
    report.level_notices = p.level_notices().to_vec();
    let t = Instant::now();
    let hand_written_image = hand_written.as_ref().map(|hw| r.render_image_hand_written(p, g, size, hw)).transpose()?;
    let hw_first_frame = ms(t);
    let mut times = Vec::new();
    let mut hw_times = Vec::new();
    for _ in 0..frames.max(1) {
        let t = Instant::now();
        r.render_image(p, g, size)?;
        times.push(ms(t));
        // Interleaved, so machine noise hits both alike.
        if let Some(hw) = &hand_written {
            let t = Instant::now();
            r.render_image_hand_written(p, g, size, hw)?;
            hw_times.push(ms(t));
        }
    }
    let median_frame = median(times);
    report.median_frame_ms = Some(median_frame);
    if g.scene.skip {
        report.samples = r.sample_counts(p, g, reg, size)?;
        report.skipped_fraction = report.samples.map(|c| c.skipped_fraction());
    }
    if let (Some(a), Some(img)) = (against, &hand_written_image) {
        let hw_median = median(hw_times);
        let (max_channel_diff, pixels_over_2) = image_agreement(&generated_image, img);
        report.against = Some(AgainstReport {
            shader: a.shader.clone(),
            median_frame_ms: hw_median,
            first_frame_ms: hw_first_frame,
            pipeline_ms: hw_pipeline,
            ratio: median_frame / hw_median,
            max_channel_diff,
            pixels_over_2,
        });
    }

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

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2} ms"));
        writeln!(f, "graph:        {}", r.graph)?;
        writeln!(f, "device:       {}", r.device)?;
        writeln!(f, "size:         {}x{}, {} nodes, {} volumes, {} WGSL lines", r.size[0], r.size[1], r.nodes, r.volumes, r.wgsl_lines)?;
        writeln!(f, "compile:      {:.3} ms (graph → validated WGSL, median of 20)", r.compile_ms)?;
        let phases: Vec<String> = r.phases_ms.iter().map(|(k, v)| format!("{} {v:.3}", &k[2..])).collect();
        writeln!(f, "  phases (ms): {}", phases.join(", "))?;
        writeln!(f, "load:         {} (reading the volume files)", opt(r.load_ms))?;
        writeln!(f, "pipeline:     {}", opt(r.pipeline_ms))?;
        writeln!(f, "first frame:  {} (after the pipeline; includes a driver's compile at first draw)", opt(r.first_frame_ms))?;
        writeln!(f, "frame:        {} (median of {})", opt(r.median_frame_ms), r.frames)?;
        if let Some(n) = &r.gpu_need {
            writeln!(
                f,
                "gpu need:     {} (estimated before allocating; --gpu-memory is checked against it)",
                crate::render::budget::mb(n.total_bytes)
            )?;
        }
        for n in &r.level_notices {
            writeln!(f, "level:        {n}")?;
        }
        for m in &r.gpu_memory {
            writeln!(
                f,
                "gpu memory:   node {} ({}): {} voxels as {} ({} B/voxel) = {:.1} MB, gradients {:.1} MB",
                m.node,
                m.file,
                m.voxels,
                m.format,
                m.bytes_per_voxel,
                m.texture_bytes as f64 / 1e6,
                m.gradient_bytes as f64 / 1e6
            )?;
        }
        match r.samples {
            Some(c) => {
                writeln!(f, "samples:      {} run, {} skipped ({:.1} % skipped)", c.evaluated, c.skipped, 100.0 * c.skipped_fraction())?
            }
            None if r.median_frame_ms.is_some() => {
                writeln!(f, "samples:      no empty-space skipping in this plan (or scene.skip = false)")?
            }
            None => {}
        }
        if let Some(b) = r.pipelines_built_by_param_edits {
            writeln!(f, "param edits:  {} edited, {} pipelines built", r.params_edited, b)?;
        }
        writeln!(f, "structural edit → first frame: {}", opt(r.structural_edit_first_frame_ms))?;
        writeln!(f, "undo (cache hit) → first frame: {}", opt(r.structural_undo_first_frame_ms))?;
        match &r.against {
            Some(a) => {
                writeln!(f, "against:      {} (hand-written, frames interleaved with the composed shader's)", a.shader)?;
                writeln!(
                    f,
                    "  frame:      {:.2} ms (median of {}; pipeline {:.2} ms, first frame {:.2} ms); generated / hand-written = {:.3}",
                    a.median_frame_ms, r.frames, a.pipeline_ms, a.first_frame_ms, a.ratio
                )?;
                writeln!(
                    f,
                    "  images:     max channel difference {}/255, {} of {} pixels differ by more than 2/255",
                    a.max_channel_diff,
                    a.pixels_over_2,
                    r.size[0] as u64 * r.size[1] as u64
                )?;
            }
            None => writeln!(f, "against:      - (set {AGAINST_ENV}=shader.wgsl to time a hand-written shader on the same buffers)")?,
        }
        Ok(())
    }
}
