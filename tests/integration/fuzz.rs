//! Property tests (tier 5) of every input volgraph parses and of the compiler.
//!
//! - Bytes as a graph file (random, mutated real graphs, TOML-ish token soup):
//!   `load` + `check` + `compile` give `Ok` or diagnostics naming the file,
//!   never a panic; bytes that are not UTF-8 are G001, text that is not TOML
//!   is G002.
//! - Bytes as a node folder (random, mutated built-in manifests, bodies,
//!   colour maps and presets): `Registry::load_dir` gives `Ok` or N-coded
//!   diagnostics naming a file it was given.
//! - Well-formed graphs built from the registry, stage by stage, with every
//!   extra input wired by its port type and every parameter drawn from its
//!   `ParamSpec`: all compile, and over a run every built-in kind appears.
//! - Those graphs lightly mutated: each edit's diagnostic appears, or the
//!   graph compiles when no edit had to break it.
//! - Random typed graphs (kinds, wiring and values drawn from the registry):
//!   compile or fail cleanly, and a measured share compiles.
//!
//! Every test counts its outcomes and asserts a share where one is claimed
//! (`cargo test --test integration fuzz:: -- --nocapture` prints them).
//! Failures proptest finds are kept in `fuzz.proptest-regressions` beside this
//! file (committed) and replayed first on every run.
//!
//! Everything here is CPU-only: graphs are compiled and validated by naga,
//! never rendered.

use crate::common::root;
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, TestCaseError, TestRunner};
use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::LazyLock;
use volgraph::diag::{Code, Diagnostics};
use volgraph::graph::file as graph_file;
use volgraph::registry::{NodeKind, ParamSpec, ParamType, PortSpec, PortType, Registry, Stage};

/// Loading the built-in registry checks every body with naga (~0.2 s): once.
static REG: LazyLock<Registry> = LazyLock::new(crate::common::registry);

/// Where generated graphs claim to live: `../data/…` paths resolve from it.
fn graph_path() -> PathBuf {
    root().join("graphs/fuzz.toml")
}

/// Cases, with failures persisted beside this file (`tests/integration/
/// fuzz.proptest-regressions`, committed) and replayed before new cases.
fn config(cases: u32) -> Config {
    Config {
        cases,
        source_file: Some(file!()),
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        max_shrink_iters: 4096,
        ..Config::default()
    }
}

/// Runs `test` on `cases` values of `strategy`, panicking with the minimal
/// failing input proptest finds.
fn run<S: Strategy>(name: &str, cases: u32, strategy: S, test: impl Fn(S::Value) -> Result<(), TestCaseError>) {
    let mut runner = TestRunner::new(config(cases));
    match runner.run(&strategy, test) {
        Ok(()) => {}
        // The reason holds the graph or bytes in question; the raw tape is noise.
        Err(proptest::test_runner::TestError::Fail(reason, _)) => panic!("{name}: minimal failing case: {reason}"),
        Err(e) => panic!("{name}: {e}"),
    }
}

/// Outcome counts of a run, printed and checked at its end.
#[derive(Default, Debug)]
struct Tally(BTreeMap<String, u32>);

impl Tally {
    fn add(&mut self, what: &str) {
        *self.0.entry(what.to_string()).or_default() += 1;
    }
    fn get(&self, what: &str) -> u32 {
        self.0.get(what).copied().unwrap_or(0)
    }
    fn total(&self) -> u32 {
        self.0.values().sum()
    }
    fn share(&self, what: &str) -> f64 {
        self.get(what) as f64 / self.total().max(1) as f64
    }
}

/// Every diagnostic of `d` names `file`, none is the compiler's own fault,
/// and the batch renders.
fn all_name(d: &Diagnostics, file: &Path, text: &str) -> Result<(), TestCaseError> {
    prop_assert!(!d.is_empty(), "an error with no diagnostics");
    for x in d.iter() {
        prop_assert_eq!(&x.file, file, "diagnostic {} names another file", x);
        prop_assert!(!x.message.is_empty(), "diagnostic {:?} has no message", x.code);
        // With built-in kinds only, a graph `check` and the plan accept must
        // give WGSL naga accepts, laid out as the plan says.
        prop_assert!(
            !matches!(x.code, Code::ShaderRejected | Code::LayoutMismatch),
            "the compiler emitted a shader naga refuses for an accepted graph:\n{}\n{}",
            d.render(&[(file.to_path_buf(), text.to_string())]),
            text
        );
    }
    let shown = d.render(&[(file.to_path_buf(), text.to_string())]);
    for x in d.iter() {
        prop_assert!(shown.contains(x.code.as_str()), "rendering lost {}:\n{}", x.code, shown);
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// A choice tape: generators read numbers from it; past its end every choice
// is 0, the simplest option (no optional node, the first kind, the low end of
// a range), so proptest's shrinking of the tape shrinks the graph.

struct Tape<'a> {
    t: &'a [u32],
    i: usize,
}

impl<'a> Tape<'a> {
    fn new(t: &'a [u32]) -> Self {
        Tape { t, i: 0 }
    }
    fn next(&mut self) -> u32 {
        let v = self.t.get(self.i).copied().unwrap_or(0);
        self.i += 1;
        v
    }
    fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "a choice among nothing");
        self.next() as usize % n
    }
    fn pick<'b, T>(&mut self, xs: &'b [T]) -> &'b T {
        &xs[self.below(xs.len())]
    }
    /// True `percent` % of the time; false for 0 (past the tape's end).
    fn chance(&mut self, percent: u32) -> bool {
        self.next() % 100 >= 100 - percent
    }
    fn unit(&mut self) -> f64 {
        self.next() as f64 / u32::MAX as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        (lo + (hi - lo) * self.unit()).clamp(lo, hi)
    }
}

fn tape(len: usize) -> impl Strategy<Value = Vec<u32>> {
    prop::collection::vec(any::<u32>(), len)
}

// ---------------------------------------------------------------------------
// Graphs as data, written out as graph-file text.

#[derive(Debug, Clone)]
struct GNode {
    id: u32,
    kind: String,
    /// Port → sources; ports that take several are written as lists.
    inputs: Vec<(String, Vec<u32>)>,
    /// Parameter → TOML value text.
    params: Vec<(String, String)>,
}

#[derive(Debug, Clone, Default)]
struct Built {
    nodes: Vec<GNode>,
    /// Lines of `[scene]` and `[camera]` (may be empty).
    settings: String,
    /// The order nodes are written in (a permutation of `nodes`).
    order: Vec<usize>,
}

impl Built {
    fn text(&self, reg: &Registry) -> String {
        let mut s = self.settings.clone();
        let order: Vec<usize> = if self.order.len() == self.nodes.len() { self.order.clone() } else { (0..self.nodes.len()).collect() };
        for i in order {
            let n = &self.nodes[i];
            s.push_str(&format!("\n[[node]]\nid = {}\nkind = \"{}\"\n", n.id, n.kind));
            if !n.inputs.is_empty() {
                let multi = |port: &str| reg.kind(&n.kind).and_then(|k| k.input(port)).is_none_or(|p| p.multi);
                let parts: Vec<String> = n
                    .inputs
                    .iter()
                    .map(|(p, srcs)| {
                        if srcs.len() == 1 && !multi(p) {
                            format!("{p} = {}", srcs[0])
                        } else {
                            format!("{p} = [{}]", srcs.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", "))
                        }
                    })
                    .collect();
                s.push_str(&format!("inputs = {{ {} }}\n", parts.join(", ")));
            }
            if !n.params.is_empty() {
                let parts: Vec<String> = n.params.iter().map(|(k, v)| format!("{k} = {v}")).collect();
                s.push_str(&format!("params = {{ {} }}\n", parts.join(", ")));
            }
        }
        s
    }
    fn node(&self, id: u32) -> Option<&GNode> {
        self.nodes.iter().find(|n| n.id == id)
    }
    fn kinds(&self) -> BTreeSet<String> {
        self.nodes.iter().map(|n| n.kind.clone()).collect()
    }
}

fn num(x: f64) -> String {
    format!("{x:?}")
}

fn quote(s: impl AsRef<str>) -> String {
    format!("\"{}\"", s.as_ref())
}

/// Volumes for ordinary chains and extra inputs (committed, small).
const VOLUMES: &[&str] = &[
    "../data/nibabel/standard.nii.gz",
    "../data/nibabel/anatomical.nii",
    "../data/nibabel/functional.nii",
    "../data/nrrd/small.nrrd",
    "../data/phantoms/head_mr.nii.gz",
    "../data/phantoms/head_ct.nii.gz",
    "../data/phantoms/head_vessels.nii.gz",
    "../data/phantoms/deep_voi.nii.gz",
    "../data/phantoms/manssour_cube.nii.gz",
];
/// The label map for object-classifying kinds (uint16 object ids, 210 KB).
const LABEL_MAP: &str = "../data/phantoms/mni_objects.nii.gz";

/// The built-in kinds of a stage, in name order.
fn kinds_of(reg: &Registry, stage: Stage) -> Vec<&NodeKind> {
    reg.kinds().filter(|k| k.stage == stage).collect()
}

/// A kind that reads a label map and an object table.
fn is_object_kind(k: &NodeKind) -> bool {
    k.objects_param().is_some() || k.input_handle
}

/// A value of `spec`'s type within its declared range or choices.
fn value_for(t: &mut Tape, reg: &Registry, spec: &ParamSpec) -> String {
    let float = |t: &mut Tape| {
        let (lo, hi) = spec.range.unwrap_or((-500.0, 500.0));
        match t.below(4) {
            0 => t.range(lo, hi.min(lo + 100.0)),
            1 => lo,
            2 => hi,
            _ => t.range(lo, hi),
        }
    };
    let floats = |t: &mut Tape, n: usize| format!("[{}]", (0..n).map(|_| num(float(t))).collect::<Vec<_>>().join(", "));
    match &spec.ty {
        ParamType::F32 => num(float(t)),
        ParamType::I32 | ParamType::U32 => {
            let (lo, hi) = spec.range.unwrap_or(if spec.ty == ParamType::U32 { (0.0, 100.0) } else { (-100.0, 100.0) });
            let (lo, hi) = (lo.ceil() as i64, hi.floor() as i64);
            (lo + t.below((hi - lo + 1) as usize) as i64).to_string()
        }
        ParamType::Bool => (t.below(2) == 1).to_string(),
        ParamType::Vec2 => floats(t, 2),
        ParamType::Vec3 => floats(t, 3),
        ParamType::Vec4 => floats(t, 4),
        ParamType::Mat4 => format!("[{}]", (0..16).map(|_| num(t.range(-10.0, 10.0))).collect::<Vec<_>>().join(", ")),
        ParamType::Enum(choices) => quote(t.pick(choices)),
        ParamType::Tf => tf_value(t, reg),
        ParamType::Tf2d => tf2d_value(t, 3),
        ParamType::Polygon => {
            if t.chance(50) {
                let n = 3 + t.below(6);
                format!("[{}]", (0..n).map(|_| format!("[{}, {}]", num(t.unit()), num(t.unit()))).collect::<Vec<_>>().join(", "))
            } else {
                "[]".into()
            }
        }
        ParamType::Str => quote(""),
        ParamType::Objects | ParamType::Path => unreachable!("the builder gives {} values itself", spec.name),
    }
}

/// A colour map or preset name, or points `[x, r, g, b, a]` with x ascending.
fn tf_value(t: &mut Tape, reg: &Registry) -> String {
    if t.chance(50) {
        let n = 2 + t.below(5);
        let mut xs: Vec<f64> = (0..n).map(|_| t.unit()).collect();
        xs.sort_by(f64::total_cmp);
        let pts: Vec<String> = xs
            .iter()
            .map(|x| format!("[{}, {}, {}, {}, {}]", num(*x), num(t.unit()), num(t.unit()), num(t.unit()), num(t.unit())))
            .collect();
        format!("[{}]", pts.join(", "))
    } else {
        let names: Vec<String> = reg.colormaps().map(|c| c.name.clone()).chain(reg.presets().map(|p| p.name.clone())).collect();
        quote(t.pick(&names))
    }
}

/// 1 to `max` boxes `[x0, x1, g0, g1, r, g, b, a]` in [0, 1] with x0 <= x1, g0 <= g1.
fn tf2d_value(t: &mut Tape, max: usize) -> String {
    let n = 1 + t.below(max);
    let boxes: Vec<String> = (0..n)
        .map(|_| {
            let (x0, g0) = (t.unit(), t.unit());
            let (x1, g1) = (t.range(x0, 1.0), t.range(g0, 1.0));
            let rgba: Vec<String> = (0..4).map(|_| num(t.unit())).collect();
            format!("[{}, {}, {}, {}, {}]", num(x0), num(x1), num(g0), num(g1), rgba.join(", "))
        })
        .collect();
    format!("[{}]", boxes.join(", "))
}

/// An `objects` list whose components name only `connected` volume inputs
/// (`volume<k>`), labels disjoint, every value within what the table accepts.
fn objects_value(t: &mut Tape, reg: &Registry, connected: &[u32]) -> String {
    if connected.is_empty() {
        return "[]".into();
    }
    let mut entries = Vec::new();
    let mut d2 = 0;
    let component = |t: &mut Tape, d2: &mut usize, weight: bool| {
        let mut c = vec![format!("volume = {}", t.pick(connected))];
        match t.below(3) {
            0 => {}
            1 if *d2 < 4 => {
                *d2 += 1;
                c.push(format!("tf2d = {}", tf2d_value(t, 2)));
                c.push(format!("gradient_max = {}", num(t.range(0.01, 100.0))));
            }
            _ => c.push(format!("tf = {}", tf_value(t, reg))),
        }
        if t.chance(50) {
            c.push(format!("window_center = {}", num(t.range(-100.0, 300.0))));
            c.push(format!("window_width = {}", num(t.range(0.01, 300.0))));
        }
        if weight {
            c.push(format!("weight = {}", num(t.range(0.0, 2.0))));
        }
        c
    };
    for i in 0..t.below(5) {
        let mut e = vec![format!("name = \"object {i}\"")];
        e.push(match t.below(3) {
            0 => format!("labels = [{}]", i + 1),
            1 => format!("labels = [[{}, {}], {}]", 100 * i + 10, 100 * i + 19, 40000 + i),
            _ => format!("labels = [{}, {}]", i + 1, 1000 + i),
        });
        if t.chance(30) {
            let blend: Vec<String> = (0..1 + t.below(3)).map(|_| format!("{{ {} }}", component(t, &mut d2, true).join(", "))).collect();
            e.push(format!("blend = [{}]", blend.join(", ")));
        } else {
            e.extend(component(t, &mut d2, false));
        }
        if t.chance(50) {
            e.push(format!("mode = {}", quote(t.pick(&["unshaded", "shaded", "mip", "iso"]))));
            e.push(format!("iso = {}", num(t.range(-1.0, 255.0))));
        }
        if t.chance(30) {
            let lo: Vec<f64> = (0..3).map(|_| t.range(-100.0, 0.0)).collect();
            let hi: Vec<f64> = lo.iter().map(|l| t.range(*l, 100.0)).collect();
            e.push(format!("clip_min = [{}]", lo.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")));
            e.push(format!("clip_max = [{}]", hi.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")));
        }
        if t.chance(30) {
            e.push(format!("opacity = {}", num(t.unit())));
            e.push(format!("visible = {}", t.chance(80)));
        }
        if t.chance(30) {
            e.push(format!("boundary_iso = {}", num(t.range(0.0, 1.0))));
            e.push(format!("steps = {}", t.below(17)));
            e.push(format!("step = {}", num(t.range(0.01, 100.0))));
        }
        entries.push(format!("{{ {} }}", e.join(", ")));
    }
    if t.chance(30) {
        entries.push(format!("{{ background = true, visible = {}, volume = {} }}", t.chance(50), t.pick(connected)));
    }
    format!("[{}]", entries.join(", "))
}

// ---------------------------------------------------------------------------
// Well-formed graphs, valid by construction: one or more chains (volume →
// transforms → clips → classify → shade/modulate) into a combine of the
// right arity, a composite, optional ray, interval and section nodes. Kinds
// come from the registry by stage; each extra input is wired by its port
// type (fields from a volume through transforms, or a pass's mask; planes
// and points from control nodes; intervals from interval nodes; colours
// from chain ends); parameters are drawn from their `ParamSpec`s.

struct Builder<'a> {
    reg: &'a Registry,
    t: Tape<'a>,
    b: Built,
    /// Nodes a field input may read: volumes and transforms of volumes.
    fields: Vec<u32>,
    volumes: Vec<u32>,
    passes: Vec<u32>,
    /// Shared control nodes, by output type.
    controls: BTreeMap<PortType, u32>,
    /// Kinds the graph must still contain (see `graph`).
    focus: Vec<String>,
}

impl<'a> Builder<'a> {
    fn new(reg: &'a Registry, t: &'a [u32]) -> Self {
        Builder {
            reg,
            t: Tape::new(t),
            b: Built::default(),
            fields: vec![],
            volumes: vec![],
            passes: vec![],
            controls: BTreeMap::new(),
            focus: vec![],
        }
    }

    fn add(&mut self, kind: &str, inputs: Vec<(String, Vec<u32>)>, params: Vec<(String, String)>) -> u32 {
        let id = self.b.nodes.len() as u32 + 1;
        self.b.nodes.push(GNode { id, kind: kind.into(), inputs, params });
        id
    }

    /// A focus kind that `want` accepts, taken off the list.
    fn take_focus(&mut self, want: impl Fn(&NodeKind) -> bool) -> Option<&'a NodeKind> {
        let reg = self.reg;
        let pos = self.focus.iter().position(|f| reg.kind(f).is_some_and(&want))?;
        reg.kind(&self.focus.remove(pos))
    }

    /// Does a focus kind of `stage` still wait for its place?
    fn focus_is(&self, stage: Stage) -> bool {
        self.focus.iter().any(|f| self.reg.kind(f).is_some_and(|k| k.stage == stage))
    }

    /// A kind of `stage` that `allow` accepts: a waiting focus kind, or any.
    fn pick_kind(&mut self, stage: Stage, allow: impl Fn(&NodeKind) -> bool) -> &'a NodeKind {
        if let Some(k) = self.take_focus(|k| k.stage == stage && allow(k)) {
            return k;
        }
        let ks: Vec<&NodeKind> = kinds_of(self.reg, stage).into_iter().filter(|k| allow(k)).collect();
        ks[self.t.below(ks.len())]
    }

    /// Parameters of `kind`: required ones always, the others sometimes,
    /// each drawn from its spec; `fixed` ones as given.
    fn params(&mut self, kind: &NodeKind, fixed: Vec<(&str, String)>) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for spec in &kind.params {
            if let Some((_, v)) = fixed.iter().find(|(n, _)| *n == spec.name) {
                out.push((spec.name.clone(), v.clone()));
                continue;
            }
            if matches!(spec.ty, ParamType::Objects | ParamType::Path | ParamType::Str) {
                continue;
            }
            if spec.default.is_none() || self.t.chance(50) {
                let v = value_for(&mut self.t, self.reg, spec);
                out.push((spec.name.clone(), v));
            }
        }
        out
    }

    fn volume(&mut self, label_map: bool) -> u32 {
        let k = self.reg.kind("volume").expect("the volume kind");
        let file = if label_map { LABEL_MAP } else { *self.t.pick(VOLUMES) };
        let presets: Vec<String> = std::iter::once("auto".to_string()).chain(self.reg.presets().map(|p| p.name.clone())).collect();
        let modality = if label_map && self.t.chance(50) { "label".to_string() } else { self.t.pick(&presets).clone() };
        let mut fixed = vec![("file", quote(file))];
        if self.t.chance(50) {
            fixed.push(("modality", quote(&modality)));
        }
        let params = self.params(k, fixed);
        let id = self.add("volume", vec![], params);
        if !label_map {
            self.fields.push(id);
        }
        self.volumes.push(id);
        id
    }

    /// The volume node a field node reads, through transforms.
    fn volume_of(&self, mut id: u32) -> u32 {
        while let Some(n) = self.b.node(id).filter(|n| n.kind != "volume") {
            id = n.inputs.iter().find(|(p, _)| p == "in").map(|(_, s)| s[0]).expect("a transform reads `in`");
        }
        id
    }

    /// A node for a field input: an existing volume or transform, a new
    /// volume (maybe moved by a transform), or — where `pass_ok` — a pass's mask.
    fn field_source(&mut self, pass_ok: bool) -> u32 {
        if pass_ok && (self.focus_is(Stage::Pass) || self.t.chance(20)) {
            if !self.passes.is_empty() && !self.focus_is(Stage::Pass) && self.t.chance(30) {
                let p = self.passes.clone();
                return *self.t.pick(&p);
            }
            let k = self.pick_kind(Stage::Pass, |_| true);
            let id = self.wired(k, None, 0);
            self.passes.push(id);
            return id;
        }
        if !self.fields.is_empty() && (self.volumes.len() >= 6 || self.t.chance(40)) {
            let f = self.fields.clone();
            return *self.t.pick(&f);
        }
        let v = self.volume(false);
        if self.t.chance(25) { self.transform(v) } else { v }
    }

    fn transform(&mut self, input: u32) -> u32 {
        let k = self.pick_kind(Stage::Transform, |_| true);
        let id = self.wired(k, Some(input), 0);
        self.fields.push(id);
        id
    }

    /// A control node of output `ty`: the shared one, or a new one (always
    /// new while a focus kind of that output waits).
    fn control(&mut self, ty: PortType) -> u32 {
        let waiting = self.focus.iter().any(|f| self.reg.kind(f).is_some_and(|k| k.stage == Stage::Control && k.output == Some(ty)));
        if let Some(id) = self.controls.get(&ty).copied()
            && !waiting
            && self.t.chance(70)
        {
            return id;
        }
        let k = self.pick_kind(Stage::Control, |k| k.output == Some(ty));
        let id = self.wired(k, None, 0);
        self.controls.insert(ty, id);
        id
    }

    /// An interval node (nested ones `depth` deep), with its extra inputs.
    fn interval(&mut self, depth: usize) -> u32 {
        let k = self.pick_kind(Stage::Interval, |k| depth < 2 || !k.extra_inputs().any(|p| p.ty == PortType::Intervals));
        self.wired(k, None, depth)
    }

    /// A node of kind `k` with `in` ← `input` (if given) and every extra
    /// input wired by its type (optional ones sometimes); parameters from
    /// the specs, an `objects` list naming only the volume inputs wired.
    fn wired(&mut self, k: &'a NodeKind, input: Option<u32>, depth: usize) -> u32 {
        let mut inputs = Vec::new();
        if let Some(i) = input {
            inputs.push(("in".to_string(), vec![i]));
        }
        let mut connected_volumes = Vec::new();
        for p in k.extra_inputs() {
            if !p.required && !self.t.chance(50) {
                continue;
            }
            let src = self.extra_source(k, p, depth);
            if let Some(n) = p.name.strip_prefix("volume").and_then(|n| n.parse::<u32>().ok()) {
                connected_volumes.push(n);
            }
            inputs.push((p.name.clone(), vec![src]));
        }
        let mut fixed = Vec::new();
        if let Some(spec) = k.objects_param() {
            fixed.push((spec.name.as_str(), objects_value(&mut self.t, self.reg, &connected_volumes)));
        }
        let params = self.params(k, fixed);
        self.add(&k.name, inputs, params)
    }

    /// The source of extra input `p` of a `k` node, by the port's type.
    fn extra_source(&mut self, k: &NodeKind, p: &PortSpec, depth: usize) -> u32 {
        match p.ty {
            // A pass's mask is read by per-sample kinds through a field they
            // sample at the point (clip.mask, classify.masked), never through
            // a handle, a derived input, a per-ray kind or another pass.
            PortType::Field => self.field_source(reads_pass(k, p)),
            PortType::Plane | PortType::Point => self.control(p.ty),
            PortType::Intervals => self.interval(depth + 1),
            PortType::Rgba => self.chain().0,
            PortType::Ray | PortType::Section => unreachable!("no kind declares a {} extra input", p.ty.name()),
        }
    }

    /// A colour chain; returns its end and its volume.
    fn chain(&mut self) -> (u32, u32) {
        let classify = self.pick_kind(Stage::Classify, |_| true);
        let mut cur = if is_object_kind(classify) {
            self.volume(true)
        } else if !self.fields.is_empty() && self.t.chance(15) {
            let fs = self.fields.clone();
            *self.t.pick(&fs)
        } else {
            self.volume(false)
        };
        let volume = self.volume_of(cur);
        for _ in 0..self.t.below(3).max(usize::from(self.focus_is(Stage::Transform))) {
            cur = self.transform(cur);
        }
        for _ in 0..self.t.below(3).max(usize::from(self.focus_is(Stage::Clip))) {
            let k = self.pick_kind(Stage::Clip, |_| true);
            cur = self.wired(k, Some(cur), 0);
        }
        cur = self.wired(classify, Some(cur), 0);
        let n_ops = self.t.below(4).max(usize::from(self.focus_is(Stage::Shade) || self.focus_is(Stage::Modulate)));
        for _ in 0..n_ops {
            let stage = if self.focus_is(Stage::Shade) {
                Stage::Shade
            } else if self.focus_is(Stage::Modulate) || self.t.chance(50) {
                Stage::Modulate
            } else {
                Stage::Shade
            };
            let k = self.pick_kind(stage, |_| true);
            cur = self.wired(k, Some(cur), 0);
        }
        (cur, volume)
    }

    fn settings(&mut self) -> String {
        let mut s = String::new();
        if self.t.chance(50) {
            s.push_str("[scene]\n");
            s.push_str(&format!("size = [{}, {}]\n", 1 + self.t.below(512), 1 + self.t.below(512)));
            // At least the smallest step `check` accepts (1/64 voxel).
            s.push_str(&format!("step = {}\n", num(self.t.range(0.02, 4.0))));
            s.push_str(&format!("step_unit = {}\n", quote(self.t.pick(&["mm", "voxel"]))));
            s.push_str(&format!("opacity_unit = {}\n", num(self.t.range(0.1, 10.0))));
        }
        if self.t.chance(50) {
            s.push_str("[camera]\n");
            s.push_str(&format!("projection = {}\n", quote(self.t.pick(&["perspective", "orthographic"]))));
            s.push_str(&format!("eye = [{}, -400.0, {}]\n", num(self.t.range(-600.0, 600.0)), num(self.t.range(-600.0, 600.0))));
            s.push_str(&format!("fov_y = {}\n", num(self.t.range(1.0, 170.0))));
            s.push_str(&format!("near = {}\n", num(self.t.range(0.1, 100.0))));
            s.push_str(&format!("shift = [{}, {}]\n", num(self.t.range(-2.0, 2.0)), num(self.t.range(-2.0, 2.0))));
            s.push_str(&format!("navigation = {}\n", quote(self.t.pick(&["orbit", "fly"]))));
        }
        s
    }

    /// The whole graph, containing kind `focus`. A control or pass kind is
    /// placed through a kind that reads it (a per-sample kind with an extra
    /// input of its output type), which becomes a focus too.
    fn graph(mut self, focus: &str) -> Built {
        let reg = self.reg;
        let fk = reg.kind(focus).expect("a registered kind");
        match fk.stage {
            // In every graph.
            Stage::Volume => {}
            Stage::Control | Stage::Pass => {
                let consumers: Vec<&NodeKind> = reg
                    .kinds()
                    .filter(|c| c.extra_inputs().any(|p| if fk.stage == Stage::Pass { reads_pass(c, p) } else { Some(p.ty) == fk.output }))
                    .filter(|c| matches!(c.stage, Stage::Clip | Stage::Classify | Stage::Shade | Stage::Modulate))
                    .collect();
                if !consumers.is_empty() {
                    let c = consumers[self.t.below(consumers.len())];
                    self.focus.push(c.name.clone());
                }
                self.focus.push(focus.into());
            }
            _ => self.focus.push(focus.into()),
        }
        self.b.settings = self.settings();
        let combine = self.pick_kind(Stage::Combine, |_| true);
        let (lo, hi) = combine.arity.unwrap_or((1, 4));
        let n = (lo as usize + self.t.below(3)).clamp(lo as usize, hi.min(4) as usize);
        let mut ends = Vec::new();
        let mut chain_volumes = Vec::new();
        for _ in 0..n {
            let (end, vol) = self.chain();
            ends.push(end);
            chain_volumes.push(vol);
        }
        let params = self.params(combine, vec![]);
        let comb = self.add(&combine.name, vec![("in".into(), ends.clone())], params);
        let composite = self.pick_kind(Stage::Composite, |_| true);
        let mut inputs = vec![("in".to_string(), vec![comb])];
        if self.focus_is(Stage::Ray) || self.t.chance(30) {
            let k = self.pick_kind(Stage::Ray, |_| true);
            let r = self.wired(k, None, 0);
            inputs.push(("ray".into(), vec![r]));
        }
        let n_iv = self.t.below(3).max(usize::from(self.focus_is(Stage::Interval)));
        if n_iv > 0 {
            let mut ivs = Vec::new();
            for _ in 0..n_iv {
                let iv = self.interval(0);
                // `apply_to`: some of the volumes the combine's chains render.
                if self.t.chance(30) {
                    let mut targets: Vec<u32> = chain_volumes.iter().copied().filter(|_| self.t.chance(60)).collect();
                    if targets.is_empty() {
                        targets.push(chain_volumes[0]);
                    }
                    targets.sort();
                    targets.dedup();
                    self.b.nodes[iv as usize - 1].inputs.push(("apply_to".into(), targets));
                }
                ivs.push(iv);
            }
            inputs.push(("intervals".into(), ivs));
        }
        let n_sec = self.t.below(3).max(usize::from(self.focus_is(Stage::Section)));
        if n_sec > 0 {
            let secs: Vec<u32> = (0..n_sec)
                .map(|_| {
                    let k = self.pick_kind(Stage::Section, |_| true);
                    self.wired(k, None, 0)
                })
                .collect();
            inputs.push(("sections".into(), secs));
        }
        // The composite's own extra inputs (a bone field, chain colours: a
        // chain the combine renders, or one of their own).
        for p in composite.extra_inputs() {
            if !p.required && !self.t.chance(50) {
                continue;
            }
            let src = match p.ty {
                PortType::Rgba if self.t.chance(40) => *self.t.pick(&ends),
                _ => self.extra_source(composite, p, 0),
            };
            inputs.push((p.name.clone(), vec![src]));
        }
        let params = self.params(composite, vec![]);
        self.add(&composite.name, inputs, params);
        // Written in a shuffled order: inputs may name later nodes.
        let mut order: Vec<usize> = (0..self.b.nodes.len()).collect();
        for i in (1..order.len()).rev() {
            let j = self.t.below(i + 1);
            order.swap(i, j);
        }
        self.b.order = order;
        self.b
    }
}

/// Whether input `p` of a `k` node may read a pass's mask: a per-sample
/// kind's field sampled at the point.
fn reads_pass(k: &NodeKind, p: &PortSpec) -> bool {
    matches!(k.stage, Stage::Clip | Stage::Classify | Stage::Shade | Stage::Modulate)
        && p.ty == PortType::Field
        && !p.handle
        && p.derive.is_none()
}

fn built_in_kinds() -> Vec<String> {
    REG.kinds().map(|k| k.name.clone()).collect()
}

/// A well-formed graph's inputs: the kind it must contain (an index into
/// `built_in_kinds`) and its choice tape.
fn well_formed() -> impl Strategy<Value = (usize, Vec<u32>)> {
    (0..built_in_kinds().len(), tape(768))
}

fn build_well_formed(focus: usize, tape: &[u32]) -> Built {
    let kinds = built_in_kinds();
    Builder::new(&REG, tape).graph(&kinds[focus])
}

/// Every generated graph passes `check` and `compile` (valid by
/// construction: a failure is a bug in the compiler or in this builder),
/// deterministically, and the plan has the shape that was built; over the
/// run every built-in kind appears at least once. Each graph contains a
/// kind drawn at random besides what its tape picks: measured over 256
/// cases, the rarest kinds (each composite: one per graph) appear in ~25
/// graphs, so a kind the builder cannot place is what makes this fail.
#[test]
fn well_formed_graphs_compile_and_cover_every_built_in_kind() {
    let seen: RefCell<BTreeMap<String, u32>> = RefCell::default();
    let path = graph_path();
    run("well-formed graphs", 256, well_formed(), |(focus, tape)| {
        let reg = &*REG;
        let b = build_well_formed(focus, &tape);
        let text = b.text(reg);
        let g = graph_file::parse(&path, &text).map_err(|d| TestCaseError::fail(format!("{}\n{text}", d.render(&[]))))?;
        let sources = [(path.clone(), text.clone())];
        if let Err(d) = volgraph::check::check(&g, reg) {
            return Err(TestCaseError::fail(format!("check refused a well-formed graph:\n{}\n{text}", d.render(&sources))));
        }
        let c = volgraph::compile::compile(&g, reg)
            .map_err(|d| TestCaseError::fail(format!("compile refused a well-formed graph:\n{}\n{text}", d.render(&sources))))?;
        prop_assert!(c.wgsl.contains("fn fs_main"));
        // The plan is the graph that was built.
        let composite = b.nodes.last().expect("a composite");
        let port = |p: &str| composite.inputs.iter().find(|(n, _)| n == p).map(|(_, s)| s.clone()).unwrap_or_default();
        let combine = b.node(port("in")[0]).expect("the combine");
        prop_assert_eq!(c.plan.composite, composite.id);
        prop_assert_eq!(c.plan.combine, combine.id);
        prop_assert_eq!(c.plan.combine_inputs, combine.inputs[0].1.len());
        prop_assert_eq!(c.plan.ray, port("ray").first().copied());
        prop_assert_eq!(c.plan.intervals.iter().map(|i| i.node).collect::<Vec<_>>(), port("intervals"));
        prop_assert_eq!(&c.plan.sections, &port("sections"));
        let passes: BTreeSet<u32> = b.nodes.iter().filter(|n| n.kind.starts_with("pass.")).map(|n| n.id).collect();
        prop_assert_eq!(c.plan.volume_passes.iter().map(|v| v.node).collect::<BTreeSet<_>>(), passes.clone());
        prop_assert_eq!(c.passes.len(), passes.len());
        // Every node is used: each one is an instance of the plan (control
        // nodes too: their parameters are uniforms the readers get).
        let instances: BTreeSet<u32> = c.plan.instances.iter().map(|i| i.node).collect();
        for n in &b.nodes {
            prop_assert!(instances.contains(&n.id), "node {} (`{}`) is not in the plan\n{}", n.id, n.kind, text);
        }
        // Saved and loaded again, it is the same graph and the same shader.
        let again = graph_file::parse(&path, &graph_file::to_string(&g)).map_err(|d| TestCaseError::fail(d.render(&[])))?;
        prop_assert!(again == g, "save → load changed the graph\n{}", text);
        let c2 = volgraph::compile::compile(&again, reg).map_err(|d| TestCaseError::fail(d.render(&[])))?;
        prop_assert_eq!(&c.wgsl, &c2.wgsl);
        prop_assert_eq!(&c.plan.structure_hash, &c2.plan.structure_hash);
        let mut seen = seen.borrow_mut();
        for k in b.kinds() {
            *seen.entry(k).or_default() += 1;
        }
        Ok(())
    });
    let seen = seen.into_inner();
    eprintln!("well-formed graphs: kinds seen (graphs containing each): {seen:?}");
    let missing: Vec<String> = built_in_kinds().into_iter().filter(|k| !seen.contains_key(k)).collect();
    assert!(missing.is_empty(), "built-in kinds no generated graph contained: {missing:?}");
}

// ---------------------------------------------------------------------------
// Lightly mutated well-formed graphs.

/// One edit of a well-formed graph, and the diagnostic (code, node) it must
/// cause, when it must cause one.
#[derive(Debug, Clone, Copy)]
enum Edit {
    /// Remove one source of an input (the port, when it was the last).
    DropEdge,
    /// Rename an input port to one the kind does not have.
    WrongPort,
    /// Point an input at another node (of any output type).
    Retarget,
    /// A parameter value outside its range (or not finite).
    OutOfRange,
    /// A parameter value of the wrong type.
    WrongType,
    /// A kind the registry does not have.
    UnknownKind,
}

/// A code `check` must report on a node; with (source, port type): only if
/// the source's kind is known and outputs another type.
type Expect = (Code, u32, Option<(u32, PortType)>);

/// The expectations that hold for the graph as finally edited.
fn expected(b: &Built, reg: &Registry, expect: &[Expect]) -> Vec<(Code, u32)> {
    expect
        .iter()
        .filter(|(_, _, cond)| match cond {
            None => true,
            Some((src, ty)) => b.node(*src).and_then(|n| reg.kind(&n.kind)).is_some_and(|k| k.output != Some(*ty)),
        })
        .map(|(c, n, _)| (*c, *n))
        .collect()
}

const EDITS: [Edit; 6] = [Edit::DropEdge, Edit::WrongPort, Edit::Retarget, Edit::OutOfRange, Edit::WrongType, Edit::UnknownKind];

/// Applies `edit` to a node `t` picks; returns what `check` must then report:
/// (code, node), or E008 if the source node then outputs another type than
/// the port's (see `expected`).
/// Each edit touches a node no earlier edit touched (`edited`), so what one
/// edit must cause cannot be undone by the next.
fn mutate(b: &mut Built, reg: &Registry, edit: Edit, t: &mut Tape, edited: &mut BTreeSet<usize>) -> Vec<Expect> {
    let ids: Vec<u32> = b.nodes.iter().map(|n| n.id).collect();
    let free: Vec<usize> = (0..b.nodes.len()).filter(|i| !edited.contains(i)).collect();
    let Some(&i) = free.get(t.below(free.len().max(1))) else { return vec![] };
    edited.insert(i);
    let kind = reg.kind(&b.nodes[i].kind).expect("generated kinds exist").clone();
    let node = &mut b.nodes[i];
    let id = node.id;
    match edit {
        Edit::DropEdge | Edit::WrongPort | Edit::Retarget if node.inputs.is_empty() => vec![],
        Edit::DropEdge => {
            let p = t.below(node.inputs.len());
            let (port, srcs) = &mut node.inputs[p];
            srcs.remove(t.below(srcs.len()));
            let spec = kind.input(port).expect("generated ports exist");
            let mut expect = vec![];
            if srcs.is_empty() {
                if spec.required {
                    expect.push((Code::InputNotConnected, id, None));
                }
                node.inputs.remove(p);
            } else if let (true, Some((lo, _))) = (spec.multi, kind.arity)
                && srcs.len() < lo as usize
            {
                expect.push((Code::CombineArity, id, None));
            }
            expect
        }
        Edit::WrongPort => {
            let p = t.below(node.inputs.len());
            let spec = kind.input(&node.inputs[p].0).expect("generated ports exist").clone();
            node.inputs[p].0 = format!("{}_x", node.inputs[p].0);
            let mut expect = vec![(Code::UnknownPort, id, None)];
            if spec.required {
                expect.push((Code::InputNotConnected, id, None));
            }
            expect
        }
        Edit::Retarget => {
            let p = t.below(node.inputs.len());
            let (port, srcs) = &mut node.inputs[p];
            let s = t.below(srcs.len());
            let to = *t.pick(&ids);
            srcs[s] = to;
            let spec = kind.input(port).expect("generated ports exist");
            // E008 when the source's output is not the port's type; decided
            // after every edit, as another may make the source's kind unknown.
            let mut expect = vec![(Code::PortTypeMismatch, id, Some((to, spec.ty)))];
            if to == id {
                expect.push((Code::Cycle, id, None));
            }
            expect
        }
        Edit::OutOfRange => {
            let ranged: Vec<&ParamSpec> = kind
                .params
                .iter()
                .filter(|s| {
                    matches!(
                        s.ty,
                        ParamType::F32
                            | ParamType::I32
                            | ParamType::U32
                            | ParamType::Vec2
                            | ParamType::Vec3
                            | ParamType::Vec4
                            | ParamType::Mat4
                    )
                })
                .collect();
            if ranged.is_empty() {
                return vec![];
            }
            let spec = *t.pick(&ranged);
            let bad = match spec.range {
                // Above the top: integers stay in their type, so the range is what fails.
                Some((lo, hi)) => {
                    let x = hi + (hi - lo).abs().max(1.0);
                    if matches!(spec.ty, ParamType::I32 | ParamType::U32) { format!("{}", x as i64) } else { num(x) }
                }
                None if matches!(spec.ty, ParamType::I32 | ParamType::U32) => return vec![],
                None => "inf".into(),
            };
            let n = match spec.ty {
                ParamType::Vec2 => 2,
                ParamType::Vec3 => 3,
                ParamType::Vec4 => 4,
                ParamType::Mat4 => 16,
                _ => 0,
            };
            let v = if n == 0 {
                bad
            } else {
                format!("[{}]", (0..n).map(|k| if k == 0 { bad.clone() } else { "0.0".into() }).collect::<Vec<_>>().join(", "))
            };
            node.params.retain(|(k, _)| *k != spec.name);
            node.params.push((spec.name.clone(), v));
            vec![(Code::ParamOutOfRange, id, None)]
        }
        Edit::UnknownKind => {
            node.kind = format!("{}_x", node.kind);
            vec![(Code::UnknownKind, id, None)]
        }
        Edit::WrongType => {
            if kind.params.is_empty() {
                return vec![];
            }
            let spec = t.pick(&kind.params);
            let v = match spec.ty {
                ParamType::Enum(_) | ParamType::Str | ParamType::Path | ParamType::Tf | ParamType::Tf2d => "1.5".to_string(),
                ParamType::Objects | ParamType::Polygon => "\"none\"".to_string(),
                ParamType::Bool => "1".to_string(),
                _ => "\"1.5\"".to_string(),
            };
            node.params.retain(|(k, _)| *k != spec.name);
            node.params.push((spec.name.clone(), v));
            vec![(Code::BadParamValue, id, None)]
        }
    }
}

/// A well-formed graph with one or two random edits (on different nodes):
/// each edit that must be refused is reported (its code, on its node), and
/// `compile` gives exactly `check`'s diagnostics when `check` refuses; edits
/// that need not be refused (an optional input dropped, an input moved to
/// another node of the right type) may compile. The shares that compile are
/// counted and asserted (see the end).
#[test]
fn mutated_graphs_report_their_edits_or_compile() {
    let tally = RefCell::new(Tally::default());
    let path = graph_path();
    let strategy = (well_formed(), tape(16));
    run("mutated graphs", 1024, strategy, |((focus, gtape), etape)| {
        let reg = &*REG;
        let mut b = build_well_formed(focus, &gtape);
        let mut t = Tape::new(&etape);
        let mut expect = Vec::new();
        let mut edits = Vec::new();
        let mut edited = BTreeSet::new();
        for _ in 0..1 + t.below(2) {
            let e = *t.pick(&EDITS);
            edits.push(e);
            expect.extend(mutate(&mut b, reg, e, &mut t, &mut edited));
        }
        let expect = expected(&b, reg, &expect);
        let text = b.text(reg);
        let g = graph_file::parse(&path, &text).map_err(|d| TestCaseError::fail(format!("{}\n{text}", d.render(&[]))))?;
        let r = volgraph::compile::compile(&g, reg);
        let mut tally = tally.borrow_mut();
        tally.add(if edits.len() == 1 { "one edit" } else { "two edits" });
        match r {
            Ok(c) => {
                prop_assert!(expect.is_empty(), "edits {:?} must be refused with {:?}, but the graph compiled\n{}", edits, expect, text);
                prop_assert!(c.wgsl.contains("fn fs_main"));
                tally.add(if edits.len() == 1 { "compiled after one edit" } else { "compiled after two edits" });
            }
            Err(d) => {
                all_name(&d, &path, &text)?;
                let got: BTreeSet<(Code, Option<u32>)> = d.iter().map(|x| (x.code, x.node)).collect();
                for (code, node) in &expect {
                    prop_assert!(
                        got.contains(&(*code, Some(*node))),
                        "edits {:?}: expected {} on node {}, got:\n{}\n{}",
                        edits,
                        code,
                        node,
                        d.render(&[(path.clone(), text.clone())]),
                        text
                    );
                }
                // `check` and `compile` agree on what `check` finds.
                if let Err(cd) = volgraph::check::check(&g, reg) {
                    prop_assert_eq!(cd, d);
                }
                tally.add(if expect.is_empty() { "refused (no edit had to be)" } else { "refused" });
            }
        }
        Ok(())
    });
    let tally = tally.into_inner();
    let share = |n: &str, of: &str| tally.get(n) as f64 / tally.get(of).max(1) as f64;
    let (one, two) = (share("compiled after one edit", "one edit"), share("compiled after two edits", "two edits"));
    eprintln!("mutated graphs: {:?}; compiled: {:.1} % after one edit, {:.1} % after two", tally.0, 100.0 * one, 100.0 * two);
    // Measured over 12288 cases: 19.1 % compile after one edit (1161 of
    // 6082), 3.4 % after two (213 of 6210) — four of the six edits are always
    // refused. Here ~512 of each: 10 % is more than 5σ below the first, 0.5 %
    // more than 3.5σ below the second (Poisson P ≈ 1e-5).
    assert!(one >= 0.10, "only {:.1} % of graphs compiled after one edit: {:?}", 100.0 * one, tally.0);
    assert!(two >= 0.005, "only {:.1} % of graphs compiled after two edits: {:?}", 100.0 * two, tally.0);
    assert!(tally.get("refused") > 0, "no edit was ever refused: {:?}", tally.0);
}

// ---------------------------------------------------------------------------
// Random typed graphs: no template, only the registry. From a random
// composite, each input port (required ones always, optional ones sometimes,
// multi ports 1–3 times or within the arity) is fed either by a finished node
// of the port's type — any one: reuse is where the stage rules get broken —
// or by a new node of a random kind that the port's type and the stage
// contracts admit (a combine into the composite, a chain end into a combine,
// a shade or a composite's colour input; a volume, transform or clip into a
// chain's `in`; a volume or transform, or for per-sample masks a pass, into
// an extra field input), recursively. Parameters are drawn from their specs;
// one graph in five gets one value of another type. Everything reaches the
// composite and nothing cycles (only finished nodes are reused), so the
// refusals are the wiring the types allow but the stages do not (P001 a
// classify into the composite, P002 a combine into a shade, P003 a clip as a
// mask, P006 a pass as a chain's volume…), an unconnected object volume
// (E019), and the odd value (E004).

/// May a new `src` node feed input `port` of a `consumer` node?
fn admits(consumer: &NodeKind, port: &PortSpec, src: &NodeKind) -> bool {
    match port.ty {
        PortType::Rgba if consumer.stage == Stage::Composite && port.name == "in" => src.stage == Stage::Combine,
        PortType::Rgba => matches!(src.stage, Stage::Classify | Stage::Shade | Stage::Modulate),
        PortType::Field if port.name == "in" => matches!(src.stage, Stage::Volume | Stage::Transform | Stage::Clip),
        PortType::Field => {
            matches!(src.stage, Stage::Volume | Stage::Transform) || (src.stage == Stage::Pass && reads_pass(consumer, port))
        }
        _ => true,
    }
}

fn junk_value(choice: u32) -> String {
    match choice % 6 {
        0 => "-1.0e9".into(),
        1 => "7".into(),
        2 => "true".into(),
        3 => "\"gray\"".into(),
        4 => "[1.0, 2.0, 3.0]".into(),
        _ => "[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0]]".into(),
    }
}

struct Typed<'a> {
    reg: &'a Registry,
    t: Tape<'a>,
    b: Built,
}

impl Typed<'_> {
    /// A node for input `port` of a `consumer`: a finished one of the
    /// port's type, or a new one the stage contracts admit.
    fn source(&mut self, consumer: &NodeKind, port: &PortSpec, depth: usize) -> u32 {
        let (reg, ty) = (self.reg, port.ty);
        let done: Vec<u32> = self.b.nodes.iter().filter(|n| reg.kind(&n.kind).and_then(|k| k.output) == Some(ty)).map(|n| n.id).collect();
        if !done.is_empty() && self.t.chance(20) {
            return *self.t.pick(&done);
        }
        // Deep down, only kinds that do not need their own type again, so
        // the recursion ends (rgba → field → volume).
        let kinds: Vec<&NodeKind> = reg
            .kinds()
            .filter(|k| k.output == Some(ty) && admits(consumer, port, k))
            .filter(|k| depth < 6 || !k.inputs.iter().any(|p| p.required && p.ty == ty))
            .collect();
        let k = kinds[self.t.below(kinds.len())];
        self.node(k, depth)
    }

    fn node(&mut self, k: &NodeKind, depth: usize) -> u32 {
        let mut inputs = Vec::new();
        let mut connected = Vec::new();
        for p in &k.inputs {
            if !p.required && !self.t.chance(25) {
                continue;
            }
            let m = match (p.multi, k.arity) {
                (false, _) => 1,
                (true, Some((lo, hi))) => lo as usize + self.t.below((hi.min(lo + 2) - lo + 1) as usize),
                (true, None) => 1 + self.t.below(3),
            };
            let srcs: Vec<u32> = (0..m).map(|_| self.source(k, p, depth + 1)).collect();
            if let Some(n) = p.name.strip_prefix("volume").and_then(|n| n.parse::<u32>().ok()) {
                connected.push(n);
            }
            inputs.push((p.name.clone(), srcs));
        }
        let mut params = Vec::new();
        for spec in &k.params {
            let v = match spec.ty {
                ParamType::Path => quote(if k.input_handle || k.objects_param().is_some() { LABEL_MAP } else { self.t.pick(VOLUMES) }),
                _ if spec.default.is_some() && !self.t.chance(40) => continue,
                ParamType::Objects => objects_value(&mut self.t, self.reg, &connected),
                ParamType::Str => continue,
                _ => value_for(&mut self.t, self.reg, spec),
            };
            params.push((spec.name.clone(), v));
        }
        let id = self.b.nodes.len() as u32 + 1;
        self.b.nodes.push(GNode { id, kind: k.name.clone(), inputs, params });
        id
    }
}

fn random_typed_graph(reg: &Registry, tape: &[u32]) -> Built {
    let mut g = Typed { reg, t: Tape::new(tape), b: Built::default() };
    let composites = kinds_of(reg, Stage::Composite);
    let k = composites[g.t.below(composites.len())];
    g.node(k, 0);
    if g.t.chance(20) {
        let with: Vec<usize> = (0..g.b.nodes.len()).filter(|i| !g.b.nodes[*i].params.is_empty()).collect();
        if !with.is_empty() {
            let i = *g.t.pick(&with);
            let j = g.t.below(g.b.nodes[i].params.len());
            g.b.nodes[i].params[j].1 = junk_value(g.t.next());
        }
    }
    g.b
}

/// Random typed graphs compile to naga-valid WGSL (and save → load to the
/// same graph) or fail with diagnostics naming the graph file — never a
/// panic; a measured share compiles.
#[test]
fn random_typed_graphs_compile_or_fail_cleanly() {
    let tally = RefCell::new(Tally::default());
    let codes = RefCell::new(Tally::default());
    let path = graph_path();
    run("random typed graphs", 512, tape(512), |tape| {
        let reg = &*REG;
        let b = random_typed_graph(reg, &tape);
        let text = b.text(reg);
        let g = graph_file::parse(&path, &text).map_err(|d| TestCaseError::fail(format!("{}\n{text}", d.render(&[]))))?;
        let mut tally = tally.borrow_mut();
        match volgraph::compile::compile(&g, reg) {
            Ok(c) => {
                prop_assert!(c.wgsl.contains("fn fs_main"));
                let again = graph_file::parse(&path, &graph_file::to_string(&g)).map_err(|d| TestCaseError::fail(d.render(&[])))?;
                prop_assert!(again == g, "save → load changed the graph\n{}", text);
                tally.add("compiled");
            }
            Err(d) => {
                all_name(&d, &path, &text)?;
                for code in d.iter().map(|x| x.code.as_str()).collect::<BTreeSet<_>>() {
                    codes.borrow_mut().add(code);
                }
                tally.add(if volgraph::check::check(&g, reg).is_err() { "refused by check" } else { "refused by plan" });
            }
        }
        Ok(())
    });
    let tally = tally.into_inner();
    eprintln!(
        "random typed graphs: {:?}, {:.1} % compiled; graphs refused with each code: {:?}",
        tally.0,
        100.0 * tally.share("compiled"),
        codes.into_inner().0
    );
    // Measured over 4096 cases: 31.3 % compile (1283). Over 512, 20 % is
    // more than 5σ below that.
    assert!(
        tally.share("compiled") >= 0.20,
        "only {:.1} % of random typed graphs compiled: {:?}",
        100.0 * tally.share("compiled"),
        tally.0
    );
}

// ---------------------------------------------------------------------------
// Bytes as a graph file.

/// The committed graph files (their data paths resolve from a `graphs/`
/// folder beside a `data` link, see `graph_bytes_dir`).
static GRAPH_FILES: LazyLock<Vec<String>> = LazyLock::new(|| {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("graphs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files.iter().map(|p| std::fs::read_to_string(p).unwrap()).collect()
});

/// A byte-level or line-level edit of a file.
fn edit_bytes(base: &[u8], edits: &[(u8, u32, u32, Vec<u8>)]) -> Vec<u8> {
    let mut b = base.to_vec();
    for (op, pos, len, bytes) in edits {
        let at = if b.is_empty() { 0 } else { *pos as usize % (b.len() + 1) };
        let lines = |b: &[u8]| -> Vec<Vec<u8>> { b.split_inclusive(|c| *c == b'\n').map(|l| l.to_vec()).collect() };
        match op % 7 {
            0 => {
                let end = (at + *len as usize % 24).min(b.len());
                b.drain(at..end);
            }
            1 => {
                b.splice(at..at, bytes.iter().copied());
            }
            2 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] = bytes.first().copied().unwrap_or(b'"');
            }
            3..=5 => {
                let mut ls = lines(&b);
                if ls.is_empty() {
                    continue;
                }
                let i = *pos as usize % ls.len();
                match op % 7 {
                    3 => {
                        ls.remove(i);
                    }
                    4 => {
                        let l = ls[i].clone();
                        ls.insert(i, l);
                    }
                    _ => {
                        let j = *len as usize % ls.len();
                        ls.swap(i, j);
                    }
                }
                b = ls.concat();
            }
            _ => b.truncate(at),
        }
    }
    b
}

const TOKENS: &[&str] = &[
    "[[node]]\n",
    "[scene]\n",
    "[camera]\n",
    "[node.params]\n",
    "id = 1\n",
    "id = 2\n",
    "id = 3\n",
    "id = -4\n",
    "kind = \"volume\"\n",
    "kind = \"classify.lut1d\"\n",
    "kind = \"combine.linear\"\n",
    "kind = \"composite.mip\"\n",
    "kind = \"nope\"\n",
    "params = { file = \"../data/nibabel/standard.nii.gz\" }\n",
    "params = { opacity = 2.0 }\n",
    "inputs = { in = 1 }\n",
    "inputs = { in = [2] }\n",
    "inputs = { in = 3 }\n",
    "inputs = { in = 9 }\n",
    "label = \"x\"\n",
    "size = [64, 64]\n",
    "step = 0.0\n",
    "projection = \"orthographic\"\n",
    "tf = \"hot\"\n",
    "x = 1\n",
    "= ",
    "\"",
    "[",
    "]",
    "{",
    "}",
    ",",
    "\n",
    "1979-05-27T07:32:00Z",
    "nan",
    "inf",
    "é",
];

/// Bytes of a graph file: random, a committed graph edited, or token soup.
fn graph_bytes() -> impl Strategy<Value = (u8, Vec<u8>)> {
    let edits = prop::collection::vec((any::<u8>(), any::<u32>(), any::<u32>(), prop::collection::vec(any::<u8>(), 0..6)), 1..4);
    prop_oneof![
        prop::collection::vec(any::<u8>(), 0..400).prop_map(|b| (0u8, b)),
        (any::<prop::sample::Index>(), edits).prop_map(|(i, e)| {
            let base = &GRAPH_FILES[i.index(GRAPH_FILES.len())];
            (1u8, edit_bytes(base.as_bytes(), &e))
        }),
        prop::collection::vec(any::<prop::sample::Index>(), 0..40)
            .prop_map(|ts| (2u8, ts.iter().map(|i| TOKENS[i.index(TOKENS.len())]).collect::<String>().into_bytes())),
    ]
}

/// A temporary `graphs/` folder whose `../data` is the repository's.
fn graph_bytes_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("graphs")).unwrap();
    std::os::unix::fs::symlink(root().join("data"), dir.path().join("data")).unwrap();
    dir
}

/// Whatever the bytes, `load` + `check` + `compile` give `Ok` or diagnostics
/// that name the file — never a panic; bytes that are not UTF-8 are G001,
/// text that is not TOML is G002, and `compile` refuses what `check` refuses
/// with the same diagnostics. Each outcome is counted per kind of bytes.
#[test]
fn graph_file_bytes_load_check_and_compile_or_name_the_file() {
    let tally = RefCell::new(Tally::default());
    let dir = graph_bytes_dir();
    let p = dir.path().join("graphs/g.toml");
    run("graph file bytes", 512, graph_bytes(), |(family, bytes)| {
        let reg = &*REG;
        std::fs::write(&p, &bytes).unwrap();
        let loaded = graph_file::load(&p);
        let family = ["random bytes", "edited graph", "token soup"][family as usize];
        let mut tally = tally.borrow_mut();
        let mut add = |what: &str| {
            tally.add(family);
            tally.add(&format!("{family}: {what}"));
        };
        let Ok(text) = std::str::from_utf8(&bytes) else {
            let Err(d) = loaded else { return Err(TestCaseError::fail("bytes that are not UTF-8 loaded")) };
            prop_assert!(d.iter().all(|x| x.code == Code::GraphUnreadable && x.file == p), "bytes that are not UTF-8 gave {}", d);
            add("not UTF-8, G001");
            return Ok(());
        };
        if text.parse::<toml::Table>().is_err() {
            let Err(d) = loaded else { return Err(TestCaseError::fail(format!("text that is not TOML loaded:\n{text}"))) };
            prop_assert!(d.iter().all(|x| x.code == Code::GraphSyntax && x.file == p), "text that is not TOML gave {}", d);
            all_name(&d, &p, text)?;
            add("not TOML, G002");
            return Ok(());
        }
        let g = match loaded {
            Err(d) => {
                prop_assert!(d.iter().all(|x| x.code == Code::GraphSyntax), "{}", d);
                all_name(&d, &p, text)?;
                add("not a graph file, G002");
                return Ok(());
            }
            Ok(g) => g,
        };
        match (volgraph::check::check(&g, reg), volgraph::compile::compile(&g, reg)) {
            (Err(cd), Err(d)) => {
                prop_assert_eq!(&cd, &d);
                all_name(&d, &p, text)?;
                add("refused by check");
            }
            (Ok(()), Err(d)) => {
                all_name(&d, &p, text)?;
                prop_assert!(d.iter().all(|x| x.code.as_str().starts_with('P')), "{}", d);
                add("refused by plan");
            }
            (Ok(()), Ok(c)) => {
                prop_assert!(c.wgsl.contains("fn fs_main"));
                add("compiled");
            }
            (Err(d), Ok(_)) => return Err(TestCaseError::fail(format!("check refused but compile accepted:\n{d}"))),
        }
        Ok(())
    });
    let tally = tally.into_inner();
    eprintln!("graph file bytes: {:?}", tally.0);
    // Measured over 4096 cases: random bytes are almost never UTF-8 (1328 of
    // 1339), token soup almost never TOML (1213 of 1316); of the edited
    // graphs 9.8 % compile (142 of 1443) and 11 % are refused by `check`.
    for what in ["random bytes: not UTF-8, G001", "token soup: not TOML, G002", "edited graph: refused by check", "edited graph: compiled"]
    {
        assert!(tally.get(what) > 0, "no case ended `{what}`: {:?}", tally.0);
    }
}

// ---------------------------------------------------------------------------
// Bytes as a node folder.

/// The built-in node files, by path relative to `nodes/`.
static NODE_FILES: LazyLock<BTreeMap<String, Vec<u8>>> = LazyLock::new(|| {
    fn walk(dir: &Path, base: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, base, out);
            } else {
                out.insert(p.strip_prefix(base).unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    let base = root().join("nodes");
    walk(&base, &base, &mut out);
    out
});

/// A node folder: files (relative path, bytes), and which of them is the
/// one that was fuzzed.
#[derive(Debug, Clone)]
struct NodeFolder {
    family: &'static str,
    files: Vec<(String, Vec<u8>)>,
    fuzzed: String,
}

fn node_folder() -> impl Strategy<Value = NodeFolder> {
    let edits = prop::collection::vec((any::<u8>(), any::<u32>(), any::<u32>(), prop::collection::vec(any::<u8>(), 0..6)), 1..3);
    let stages: Vec<String> = Stage::ALL.iter().map(|s| s.name().to_string()).chain(["modalities".into(), "colormaps".into()]).collect();
    prop_oneof![
        // Random bytes as a manifest, a preset or a colour map.
        (prop::sample::select(stages), prop::collection::vec(any::<u8>(), 0..300)).prop_map(|(s, b)| {
            let f = format!("{s}/x.toml");
            NodeFolder { family: "random manifest", files: vec![(f.clone(), b)], fuzzed: f }
        }),
        // A manifest's required keys, then random text; random text as its body.
        ("\\PC{0,200}", "\\PC{0,300}").prop_map(|(tail, body)| {
            let manifest = format!("kind = \"classify.x\"\nstage = \"classify\"\ndoc = \"x\"\nbody = \"x.wgsl\"\n{tail}");
            let files = vec![("classify/x.toml".to_string(), manifest.into_bytes()), ("classify/x.wgsl".to_string(), body.into_bytes())];
            NodeFolder { family: "random text", files, fuzzed: "classify/x.wgsl".into() }
        }),
        // A built-in file edited, with the files it needs.
        (any::<prop::sample::Index>(), edits).prop_map(|(i, e)| {
            let names: Vec<&String> = NODE_FILES.keys().collect();
            let name = names[i.index(names.len())].clone();
            let mut files = vec![(name.clone(), edit_bytes(&NODE_FILES[&name], &e))];
            let dir = name.split('/').next().unwrap().to_string();
            match dir.as_str() {
                // A preset names a colour map: bring them all.
                "modalities" => {
                    files.extend(NODE_FILES.iter().filter(|(n, _)| n.starts_with("colormaps/")).map(|(n, b)| (n.clone(), b.clone())))
                }
                "colormaps" => {}
                // A kind's manifest and bodies live in its stage folder.
                _ => files.extend(
                    NODE_FILES
                        .iter()
                        .filter(|(n, _)| n.starts_with(&format!("{dir}/")) && **n != name)
                        .map(|(n, b)| (n.clone(), b.clone())),
                ),
            }
            NodeFolder { family: "edited built-in", files, fuzzed: name }
        }),
    ]
}

/// `Registry::load_dir` on a folder with a random or edited file: `Ok` (the
/// bytes are a valid manifest, body, preset or colour map), or diagnostics
/// with N-codes naming the folder or a file in it — never a panic; a file
/// that is not UTF-8 is N002 on that file, a manifest that is not TOML N003
/// on it. Each outcome is counted per kind of folder.
#[test]
fn node_folder_bytes_load_or_give_n_codes_naming_the_file() {
    let tally = RefCell::new(Tally::default());
    run("node folder bytes", 384, node_folder(), |nf| {
        let dir = tempfile::tempdir().unwrap();
        for (name, bytes) in &nf.files {
            let p = dir.path().join(name);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, bytes).unwrap();
        }
        let fuzzed = dir.path().join(&nf.fuzzed);
        let bytes = &nf.files.iter().find(|(n, _)| *n == nf.fuzzed).unwrap().1;
        let mut reg = Registry::default();
        let r = reg.load_dir(dir.path());
        let mut tally = tally.borrow_mut();
        let mut add = |what: &str| {
            tally.add(nf.family);
            tally.add(&format!("{}: {what}", nf.family));
        };
        match r {
            Ok(()) => {
                // What loaded is what the folder holds.
                let is_kind = !nf.fuzzed.starts_with("modalities/") && !nf.fuzzed.starts_with("colormaps/");
                let manifests = nf.files.iter().filter(|(n, _)| n.ends_with(".toml")).count();
                let loaded = reg.kinds().count() + reg.presets().count() + reg.colormaps().count();
                prop_assert_eq!(loaded, manifests, "{} files loaded as {} entries", manifests, loaded);
                if is_kind && nf.fuzzed.ends_with(".toml") {
                    prop_assert_eq!(reg.kinds().count(), manifests);
                }
                add("loaded");
            }
            Err(d) => {
                prop_assert!(!d.is_empty());
                for x in d.iter() {
                    prop_assert!(x.code.as_str().starts_with('N'), "{} is not a node-file code: {}", x.code, x);
                    prop_assert!(x.file.starts_with(dir.path()), "{} names a file outside the folder", x);
                }
                let codes: BTreeSet<Code> = d.iter().filter(|x| x.file == fuzzed).map(|x| x.code).collect();
                if std::str::from_utf8(bytes).is_err() {
                    prop_assert!(codes.contains(&Code::NodeFileNotUtf8), "not UTF-8 but {}", d);
                    add("not UTF-8, N002");
                } else if nf.fuzzed.ends_with(".toml") && std::str::from_utf8(bytes).unwrap().parse::<toml::Table>().is_err() {
                    prop_assert!(codes.contains(&Code::NodeFileSchema), "not TOML but {}", d);
                    add("not TOML, N003");
                } else {
                    add("refused otherwise");
                }
                let _ = d.render(&[]);
            }
        }
        Ok(())
    });
    let tally = tally.into_inner();
    eprintln!("node folder bytes: {:?}", tally.0);
    // Measured over 2048 cases: random bytes are almost never UTF-8 (703 of
    // 708), random text never a valid body (669 of 669 refused), and 14 % of
    // the edited built-in files still load (96 of 673; 29 % are not TOML).
    for what in
        ["random manifest: not UTF-8, N002", "edited built-in: not TOML, N003", "random text: refused otherwise", "edited built-in: loaded"]
    {
        assert!(tally.get(what) > 0, "no case ended `{what}`: {:?}", tally.0);
    }
}

/// Found by `well_formed_graphs_compile_and_cover_every_built_in_kind`: an
/// object table whose entries name only `volume1` — or the kind's own
/// default, `objects = []`, written out — was refused with E019 "the
/// background object names volume0, which is not connected": the implicit,
/// invisible background that no entry configures. A background entry the
/// file writes is still checked.
#[test]
fn the_background_no_entry_configures_names_no_volume() {
    for (objects, refused) in [
        ("[{ labels = [1], volume = 1 }]", false),
        ("[]", false),
        ("[{ labels = [1], volume = 1 }, { background = true, visible = false }]", true),
        ("[{ labels = [1], volume = 0 }]", true),
    ] {
        let text = format!(
            "[[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"{LABEL_MAP}\" }}\n\n\
             [[node]]\nid = 2\nkind = \"volume\"\nparams = {{ file = \"../data/phantoms/head_mr.nii.gz\" }}\n\n\
             [[node]]\nid = 3\nkind = \"classify.objects\"\ninputs = {{ in = 1, volume1 = 2 }}\nparams = {{ objects = {objects} }}\n\n\
             [[node]]\nid = 4\nkind = \"combine.linear\"\ninputs = {{ in = [3] }}\n\n\
             [[node]]\nid = 5\nkind = \"composite.front_to_back\"\ninputs = {{ in = 4 }}\n"
        );
        let g = graph_file::parse(&graph_path(), &text).unwrap();
        let r = volgraph::compile::compile(&g, &REG);
        match (refused, r) {
            (false, Err(d)) => panic!("objects = {objects}: {d}"),
            (true, Ok(_)) => panic!("objects = {objects} names volume0, which is not connected, but compiled"),
            (true, Err(d)) => assert!(d.iter().all(|x| x.code == Code::ObjectVolumeNotConnected && x.node == Some(3)), "{d}"),
            (false, Ok(_)) => {}
        }
    }
}

/// Found by `random_typed_graphs_compile_or_fail_cleanly`: a section listed
/// twice on the composite's `sections` (`sections = [3, 3]`) passed `check`
/// and the plan, then naga refused the shader (C001 "redefinition of
/// `st3`"). It is one surface, drawn once — as the CPU reference already did.
#[test]
fn a_section_listed_twice_compiles_and_is_drawn_once() {
    let graph = |sections: &str| {
        format!(
            "[[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"../data/nibabel/standard.nii.gz\" }}\n\n\
             [[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\n\n\
             [[node]]\nid = 3\nkind = \"section.plane\"\ninputs = {{ volume = 1 }}\n\n\
             [[node]]\nid = 4\nkind = \"combine.linear\"\ninputs = {{ in = [2] }}\n\n\
             [[node]]\nid = 5\nkind = \"composite.front_to_back\"\ninputs = {{ in = 4, sections = {sections} }}\n"
        )
    };
    let compile = |sections: &str| {
        let g = graph_file::parse(&graph_path(), &graph(sections)).unwrap();
        volgraph::compile::compile(&g, &REG).unwrap_or_else(|d| panic!("sections = {sections}: {d}"))
    };
    let (once, twice) = (compile("[3]"), compile("[3, 3]"));
    assert_eq!(twice.plan.sections, vec![3]);
    assert_eq!(twice.wgsl, once.wgsl);
}
