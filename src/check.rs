//! Checks a scene graph against the registry before anything is emitted, and
//! reports every problem at once, each naming the node and the place in the
//! graph file. Codes (`E001`…) are listed in `docs/diagnostics.md`.

use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::graph::SceneGraph;
use crate::registry::{ParamType, Registry, Stage};
use petgraph::visit::EdgeRef;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// What `check` asks of the files a graph names.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Volume and table files need not exist (`check`/`compile --no-data`):
    /// the WGSL and the plan depend on the graph alone, never on the data.
    pub no_data: bool,
    /// Paths (as the graph resolves them) whose volumes are held in memory
    /// (a renderer's volume cache, arrays handed over from Python): they
    /// count as present.
    pub in_memory: BTreeSet<PathBuf>,
}

/// Every problem in `g`, or `Ok` when it can be compiled.
pub fn check(g: &SceneGraph, reg: &Registry) -> Result<(), Diagnostics> {
    check_with(g, reg, &Options::default())
}

/// [`check`] with `opts` deciding whether missing files are errors.
pub fn check_with(g: &SceneGraph, reg: &Registry, opts: &Options) -> Result<(), Diagnostics> {
    let mut d = Diagnostics(g.build_problems.clone());
    let path = &g.path;
    let mut composites = Vec::new();
    for n in g.nodes() {
        let Some(kind) = reg.kind(&n.kind) else {
            let mut known: Vec<&str> = reg.kinds().map(|k| k.name.as_str()).collect();
            known.retain(|k| k.split('.').next() == n.kind.split('.').next());
            let mut diag = Diagnostic::new(Code::UnknownKind, path, format!("unknown node kind `{}`", n.kind))
                .at(n.spans.kind.clone(), "not a registered kind")
                .node(n.id);
            if !known.is_empty() {
                diag = diag.note(format!("kinds of this stage: {}", known.join(", ")));
            }
            d.push(diag.note("`volgraph nodes` lists every kind"));
            continue;
        };
        if kind.stage == Stage::Composite {
            composites.push(n);
        }
        for (name, v) in &n.params {
            let span = n.spans.params.get(name).cloned();
            let Some(spec) = kind.param(name) else {
                let names: Vec<&str> = kind.params.iter().map(|p| p.name.as_str()).collect();
                d.push(
                    Diagnostic::new(Code::UnknownParam, path, format!("`{}` has no parameter `{name}`", kind.name))
                        .at(span.or(n.spans.node.clone()), "unknown parameter")
                        .node(n.id)
                        .note(format!("its parameters: {}", if names.is_empty() { "none".into() } else { names.join(", ") })),
                );
                continue;
            };
            let unfilled = crate::graph::template::placeholders_in(v);
            if !unfilled.is_empty() {
                let message = crate::graph::template::unfilled_message(unfilled.iter().map(String::as_str));
                d.push(
                    Diagnostic::new(Code::PlaceholderUnfilled, path, format!("parameter `{name}`: {message}"))
                        .at(span, "a case template's placeholder")
                        .node(n.id)
                        .note("fill a template from a cases table with `volgraph batch TEMPLATE --cases cases.csv --out DIR`"),
                );
                continue;
            }
            match spec.check(v) {
                Ok(_) => {}
                // Reported by check_objects, on the object's own line.
                Err(_) if spec.ty == ParamType::Objects => {}
                Err((false, e)) => {
                    d.push(Diagnostic::new(Code::BadParamValue, path, format!("parameter `{name}`: {e}")).at(span, "wrong type").node(n.id))
                }
                Err((true, e)) => d.push(
                    Diagnostic::new(Code::ParamOutOfRange, path, format!("parameter `{name}`: {e}")).at(span, "out of range").node(n.id),
                ),
            }
            if spec.ty == ParamType::Path
                && let crate::value::Value::Str(p) = v
            {
                let full = g.resolve_path(p);
                if !opts.no_data && !full.exists() && !opts.in_memory.contains(&full) {
                    let mut diag =
                        Diagnostic::new(Code::FileMissing, path, format!("parameter `{name}`: file `{}` does not exist", full.display()))
                            .at(n.spans.params.get(name).cloned(), "missing file")
                            .node(n.id)
                            .note("paths are relative to the graph file's folder");
                    if let Some(note) = fetch_note(&full) {
                        diag = diag.note(note);
                    }
                    d.push(diag);
                }
            }
            if kind.stage == Stage::Volume
                && name == "modality"
                && let crate::value::Value::Str(m) = v
                && m != "auto"
                && reg.preset(m).is_none()
            {
                let names: Vec<&str> = reg.presets().map(|p| p.name.as_str()).collect();
                d.push(
                    Diagnostic::new(Code::BadParamValue, path, format!("parameter `modality`: no modality preset is called \"{m}\""))
                        .at(n.spans.params.get(name).cloned(), "unknown modality")
                        .node(n.id)
                        .note(format!("known: auto, {}", names.join(", "))),
                );
            }
            if spec.ty == ParamType::Objects {
                check_objects(g, reg, n, name, v, &mut d);
            }
            if spec.ty == ParamType::Tf
                && let Ok(crate::value::Typed::Tf(src)) = spec.check(v)
                && reg.resolve_tf(&src).is_none()
            {
                let names: Vec<&str> = reg.colormaps().map(|c| c.name.as_str()).chain(reg.presets().map(|p| p.name.as_str())).collect();
                d.push(
                    Diagnostic::new(
                        Code::BadParamValue,
                        path,
                        format!("parameter `{name}`: no colour map or modality preset is called {v}"),
                    )
                    .at(n.spans.params.get(name).cloned(), "unknown transfer function")
                    .node(n.id)
                    .note(format!("known: {}", names.join(", "))),
                );
            }
        }
        for spec in &kind.params {
            if spec.default.is_none() && !n.params.contains_key(&spec.name) {
                d.push(
                    Diagnostic::new(
                        Code::MissingParam,
                        path,
                        format!("`{}` needs parameter `{}` ({})", kind.name, spec.name, spec.ty.describe()),
                    )
                    .at(n.spans.node.clone(), "missing parameter")
                    .node(n.id),
                );
            }
        }
        let inputs = g.input_map(n.id);
        for (port, sources) in &inputs {
            let span = n.spans.inputs.get(port).cloned().or(n.spans.node.clone());
            let Some(pspec) = kind.input(port) else {
                let ports: Vec<&str> = kind.inputs.iter().map(|p| p.name.as_str()).collect();
                d.push(
                    Diagnostic::new(Code::UnknownPort, path, format!("`{}` has no input `{port}`", kind.name))
                        .at(span, "unknown input")
                        .node(n.id)
                        .note(format!("its inputs: {}", if ports.is_empty() { "none".into() } else { ports.join(", ") })),
                );
                continue;
            };
            // A kind without a declared arity takes up to the global limit.
            let (lo, hi) = kind.arity.unwrap_or((0, crate::limits::MAX_COMBINE_INPUTS));
            if pspec.multi && !(lo as usize..=hi as usize).contains(&sources.len()) {
                d.push(
                    Diagnostic::new(
                        Code::CombineArity,
                        path,
                        format!(
                            "`{}` takes {} inputs, but {} {} connected",
                            kind.name,
                            if lo == hi {
                                lo.to_string()
                            } else if lo == 0 {
                                format!("at most {hi}")
                            } else {
                                format!("{lo} to {hi}")
                            },
                            sources.len(),
                            if sources.len() == 1 { "is" } else { "are" }
                        ),
                    )
                    .at(span.clone(), "wrong number of inputs")
                    .node(n.id),
                );
            }
            if !pspec.multi && sources.len() > 1 {
                d.push(
                    Diagnostic::new(
                        Code::InputTakesOne,
                        path,
                        format!(
                            "input `{port}` of `{}` takes one source, but {} are connected ({})",
                            kind.name,
                            sources.len(),
                            join_ids(sources)
                        ),
                    )
                    .at(span.clone(), "two outputs into one input")
                    .node(n.id),
                );
            }
            for src in sources {
                let Some(src_kind) = g.node(*src).and_then(|s| reg.kind(&s.kind)) else { continue };
                match src_kind.output {
                    Some(t) if t == pspec.ty => {}
                    out => d.push(
                        Diagnostic::new(
                            Code::PortTypeMismatch,
                            path,
                            format!(
                                "input `{port}` of `{}` expects {}, but node {src} (`{}`) outputs {}",
                                kind.name,
                                pspec.ty.name(),
                                src_kind.name,
                                out.map_or("nothing", |t| t.name())
                            ),
                        )
                        .at(span.clone(), "port type mismatch")
                        .node(n.id),
                    ),
                }
            }
        }
        for pspec in &kind.inputs {
            if pspec.required && !inputs.contains_key(&pspec.name) {
                d.push(
                    Diagnostic::new(
                        Code::InputNotConnected,
                        path,
                        format!("input `{}` of `{}` is not connected (it needs {})", pspec.name, kind.name, pspec.ty.name()),
                    )
                    .at(n.spans.node.clone(), "missing input")
                    .node(n.id),
                );
            }
        }
    }
    // Cycles: report each node that lies on one (the node editor marks
    // every node of it, the one just wired back included), naming the whole
    // cycle each time; a cycle's nodes in id order.
    let mut sccs: Vec<Vec<u32>> = petgraph::algo::tarjan_scc(&g.graph)
        .into_iter()
        .filter(|scc| {
            scc.len() > 1
                || scc.first().is_some_and(|ix| g.graph.edges_directed(*ix, petgraph::Direction::Outgoing).any(|e| e.target() == *ix))
        })
        .map(|scc| {
            let mut ids: Vec<u32> = scc.iter().map(|ix| g.graph[*ix].id).collect();
            ids.sort();
            ids
        })
        .collect();
    sccs.sort();
    for ids in &sccs {
        for id in ids {
            let Some(n) = g.node(*id) else { continue };
            let message = if ids.len() == 1 {
                "the node is an input of its own (a cycle)".to_string()
            } else {
                format!("the graph has a cycle through nodes {}", join_ids(ids))
            };
            d.push(Diagnostic::new(Code::Cycle, path, message).at(n.spans.node.clone(), "on a cycle").node(*id));
        }
    }
    match composites.len() {
        0 => d.push(
            Diagnostic::new(Code::NoComposite, path, "the graph has no composite node (e.g. `composite.front_to_back`)").at(Some(0..0), ""),
        ),
        1 => {}
        _ => {
            for n in &composites[1..] {
                d.push(
                    Diagnostic::new(
                        Code::SeveralComposites,
                        path,
                        format!(
                            "the graph has {} composite nodes ({}); it needs exactly one",
                            composites.len(),
                            join_ids(&composites.iter().map(|n| n.id).collect::<Vec<_>>())
                        ),
                    )
                    .at(n.spans.node.clone(), "second composite")
                    .node(n.id),
                );
            }
        }
    }
    // Every volume's subtree must reach a combine node — or the composite,
    // for a volume read only as an input (the CT that decides bone).
    for n in g.nodes() {
        if reg.kind(&n.kind).map(|k| k.stage) != Some(Stage::Volume) {
            continue;
        }
        let mut seen = BTreeSet::new();
        let mut stack = vec![n.id];
        let mut reaches = false;
        while let Some(id) = stack.pop() {
            if !seen.insert(id) {
                continue;
            }
            for (c, _) in g.consumers(id) {
                if matches!(g.node(c).and_then(|cn| reg.kind(&cn.kind)).map(|k| k.stage), Some(Stage::Combine | Stage::Composite)) {
                    reaches = true;
                }
                stack.push(c);
            }
        }
        if !reaches {
            d.push(
                Diagnostic::new(
                    Code::VolumeNotCombined,
                    path,
                    "this volume's subtree does not reach a combine node, so it would never be drawn",
                )
                .at(n.spans.node.clone(), "volume not combined")
                .node(n.id)
                .note("connect its classify/shade chain to a `combine.*` node's `in` input"),
            );
        }
    }
    check_limits(g, &mut d);
    if let Some(p) = stereo_problem(g) {
        d.push(p);
    }
    // Diagnostics in file order, then by code, so output never flaps.
    d.0.sort_by(|a, b| {
        (a.span.as_ref().map(|s| s.start), a.code.as_str(), &a.message).cmp(&(
            b.span.as_ref().map(|s| s.start),
            b.code.as_str(),
            &b.message,
        ))
    });
    if d.is_empty() { Ok(()) } else { Err(d) }
}

/// The bounds of [`crate::limits`] that a whole graph, not one value, can
/// break: its node count and the samples its step asks of each ray.
fn check_limits(g: &SceneGraph, d: &mut Diagnostics) {
    use crate::limits::{MAX_NODES, MIN_STEP_MM, MIN_STEP_VOXELS};
    if let Some(n) = g.nodes().nth(MAX_NODES) {
        d.push(
            Diagnostic::new(
                Code::OverLimit,
                &g.path,
                format!("the graph has {} nodes; a graph holds at most {MAX_NODES}", g.nodes().count()),
            )
            .at(n.spans.node.clone(), format!("node {} is past the limit", MAX_NODES + 1))
            .node(n.id),
        );
    }
    let (min, unit) = match g.scene.step_unit {
        crate::graph::StepUnit::Voxel => (MIN_STEP_VOXELS, "voxel"),
        crate::graph::StepUnit::Mm => (MIN_STEP_MM, "mm"),
    };
    if g.scene.step < min {
        d.push(
            Diagnostic::new(
                Code::BadSetting,
                &g.path,
                format!("`scene.step` = {} {unit} is below the smallest step, {min} {unit}", g.scene.step),
            )
            .at(g.setting_spans.0.get("scene.step").cloned(), "step too small")
            .note("finer steps do not change the image; they only multiply each ray's samples"),
        );
    }
}

/// What keeps the graph's stereo setting from drawing: parallel axes give
/// no parallax under an orthographic camera, and side-by-side halves need
/// an even width. `None` when stereo is off or can be drawn.
pub fn stereo_problem(g: &SceneGraph) -> Option<Diagnostic> {
    use crate::graph::{Projection, StereoMode};
    let mode = g.scene.stereo.mode;
    let span = |k: &str| g.setting_spans.0.get(k).cloned();
    if mode != StereoMode::Off && g.camera.projection == Projection::Orthographic {
        return Some(
            Diagnostic::new(Code::BadSetting, &g.path, format!("`scene.stereo` = \"{}\" needs a perspective camera", mode.name()))
                .at(span("scene.stereo"), "stereo with an orthographic camera")
                .note("parallel eyes see the same orthographic image; set camera.projection = \"perspective\""),
        );
    }
    if mode == StereoMode::SideBySide && g.scene.size[0] % 2 == 1 {
        return Some(
            Diagnostic::new(
                Code::BadSetting,
                &g.path,
                format!("side-by-side stereo needs an even image width; `scene.size` is {}×{}", g.scene.size[0], g.scene.size[1]),
            )
            .at(span("scene.size").or(span("scene.stereo")), "odd width")
            .note("each eye takes half the width"),
        );
    }
    None
}

/// An `objects` parameter: its entries (typed errors on the entry's line),
/// their transfer-function names, and the volume inputs they name.
fn check_objects(g: &SceneGraph, reg: &Registry, n: &crate::graph::Node, name: &str, v: &crate::value::Value, d: &mut Diagnostics) {
    let span = n.spans.params.get(name).cloned();
    let entry_span = |entry: Option<usize>| entry.and_then(|e| n.spans.items.get(name).and_then(|s| s.get(e)).cloned()).or(span.clone());
    let table = match crate::value::objects::ObjectTable::parse_entries(v) {
        Ok(t) => t,
        Err((entry, e)) => {
            d.push(
                Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{name}`: {e}"))
                    .at(entry_span(entry), "bad object")
                    .node(n.id),
            );
            return;
        }
    };
    for (i, o) in table.objects.iter().enumerate() {
        for c in &o.components {
            if let crate::value::objects::ObjectTf::D1(src) = &c.tf
                && reg.resolve_tf(src).is_none()
            {
                let names: Vec<&str> = reg.colormaps().map(|c| c.name.as_str()).chain(reg.presets().map(|p| p.name.as_str())).collect();
                let tf = match src {
                    crate::registry::presets::TfSource::Named(s) => s.clone(),
                    crate::registry::presets::TfSource::Points(_) => String::new(),
                };
                d.push(
                    Diagnostic::new(
                        Code::BadParamValue,
                        &g.path,
                        format!(
                            "parameter `{name}`: {}: no colour map or modality preset is called \"{tf}\"",
                            crate::value::objects::describe(o, i)
                        ),
                    )
                    .at(entry_span(o.entry), "unknown transfer function")
                    .node(n.id)
                    .note(format!("known: {}", names.join(", "))),
                );
            }
        }
    }
    for (i, msg) in table.unconnected_volumes(|k| !g.inputs(n.id, &format!("volume{k}")).is_empty()) {
        d.push(
            Diagnostic::new(Code::ObjectVolumeNotConnected, &g.path, format!("parameter `{name}`: {msg}"))
                .at(entry_span(table.objects[i].entry), "volume not connected")
                .node(n.id)
                .note("connect the data volume to the node's matching `volume<k>` input"),
        );
    }
}

fn join_ids(ids: &[u32]) -> String {
    ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
}

/// For a missing file under a `data-extra/` folder (data too large or too
/// restricted to commit), the script that fetches it: the `fetch-*.sh` in
/// the `scripts/` folder beside `data-extra/` whose text names the file's
/// subfolder of `data-extra/`.
fn fetch_note(missing: &Path) -> Option<String> {
    let comps: Vec<_> = missing.components().collect();
    let at = comps.iter().position(|c| c.as_os_str() == "data-extra")?;
    let root: PathBuf = comps[..at].iter().collect();
    // `data-extra/<folder>` when the file lies in a folder of its own there.
    let sub = match comps.get(at + 1) {
        Some(c) if at + 2 < comps.len() => format!("data-extra/{}", c.as_os_str().to_string_lossy()),
        _ => "data-extra/".to_string(),
    };
    let scripts = root.join("scripts");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&scripts)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_some_and(|f| f.to_string_lossy().starts_with("fetch-")))
        .filter(|p| std::fs::read_to_string(p).is_ok_and(|t| t.contains(&sub)))
        .collect();
    found.sort();
    let rel = |p: &Path| p.strip_prefix(&root).map(Path::to_path_buf).unwrap_or_else(|_| p.to_path_buf());
    Some(match found.first() {
        Some(script) => format!("files under data-extra/ are fetched, not committed: run `{}` first", rel(script).display()),
        None => "files under data-extra/ are fetched, not committed: run the scripts/fetch-*.sh that writes it".into(),
    })
}
