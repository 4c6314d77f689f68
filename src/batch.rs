//! `volgraph batch`: one case template over a cohort. Reads the cases table,
//! takes this shard's rows, renders each row (template filled, the row's
//! `set` assignments applied) to `<out>/<case>.png`, and appends one JSON
//! line per row to the report. A row that fails is reported and the others
//! still render; a row whose image is newer than its inputs is skipped, so
//! a killed or failed run resumes where it stopped.
//!
//! The cases table is CSV with a header. `case` (required) names the row
//! and its output file; `set` (optional) holds `;`-separated `--set`
//! assignments (`2.opacity=0.3; camera.eye=[0,-600,0]`); every other column
//! fills the template placeholder of its name. Row order is file order;
//! shard `I/N` takes rows I, I+N, I+2N… (1-based), so N independent jobs
//! (a Slurm array, a Kubernetes indexed Job) cover every row once with no
//! coordinator. A sharded run writes `report.shard-I-of-N.jsonl` so that
//! jobs on a shared file system never append to one file.

use crate::diag::{Diagnostic, Diagnostics, line_col};
use crate::graph::{SceneGraph, file as graph_file, template};
use crate::registry::{ParamType, Registry};
use crate::render::{RenderError, Renderer};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Instant, SystemTime};

/// What to render and where.
#[derive(Debug, Clone)]
pub struct BatchSpec {
    pub template: PathBuf,
    pub cases: PathBuf,
    pub out: PathBuf,
    /// Rows rendered at once, each on its own renderer.
    pub jobs: usize,
    /// `(i, n)`: this run renders rows i, i + n, … (1-based).
    pub shard: Option<(usize, usize)>,
    /// Image size for every row (default: the template's).
    pub size: Option<[u32; 2]>,
    /// Render rows whose image is up to date too.
    pub force: bool,
    /// The renderers' GPU memory budget (`Renderer::budget`).
    pub gpu_memory: Option<u64>,
}

/// One row of the cases table.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// 1-based line of the row in the CSV file (the header is line 1).
    pub line: usize,
    pub case: String,
    /// Placeholder values, by column name.
    pub values: BTreeMap<String, String>,
    /// The `set` column's assignments.
    pub sets: Vec<String>,
}

/// Why the cases table cannot be used at all (no row is rendered).
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct CasesError {
    pub path: PathBuf,
    pub message: String,
}

/// Reads the cases table. Every case id must be unique and usable as a file
/// name; every column other than `case` and `set` must be a placeholder of
/// `placeholders` (a misspelt column would otherwise be silently unused).
pub fn read_cases(path: &Path, placeholders: &BTreeSet<String>) -> Result<Vec<Row>, CasesError> {
    let fail = |message: String| CasesError { path: path.to_path_buf(), message };
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_path(path).map_err(|e| fail(e.to_string()))?;
    let header: Vec<String> = reader.headers().map_err(|e| fail(e.to_string()))?.iter().map(str::to_string).collect();
    if !header.iter().any(|h| h == "case") {
        return Err(fail(format!("the header has no `case` column (it has: {})", header.join(", "))));
    }
    let mut seen = BTreeSet::new();
    for h in &header {
        if !seen.insert(h.as_str()) {
            return Err(fail(format!("column `{h}` appears twice")));
        }
        if h != "case" && h != "set" && !placeholders.contains(h) {
            let known: Vec<&str> = placeholders.iter().map(String::as_str).collect();
            return Err(fail(format!(
                "column `{h}` is no placeholder of the template (its placeholders: {})",
                if known.is_empty() { "none".to_string() } else { known.join(", ") }
            )));
        }
    }
    let missing: Vec<&String> = placeholders.iter().filter(|p| !header.contains(p)).collect();
    if !missing.is_empty() {
        let names: Vec<String> = missing.iter().map(|m| format!("`{m}`")).collect();
        return Err(fail(format!("the template's placeholders {} have no column", names.join(", "))));
    }
    let mut rows = Vec::new();
    let mut ids = BTreeSet::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| fail(e.to_string()))?;
        let line = record.position().map_or(i + 2, |p| p.line() as usize);
        let mut values = BTreeMap::new();
        let mut case = String::new();
        let mut sets = Vec::new();
        for (h, v) in header.iter().zip(record.iter()) {
            match h.as_str() {
                "case" => case = v.to_string(),
                "set" => sets = v.split(';').map(str::trim).filter(|s| !s.is_empty()).map(str::to_string).collect(),
                _ => {
                    values.insert(h.clone(), v.to_string());
                }
            }
        }
        let usable = !case.is_empty()
            && case != "."
            && case != ".."
            && case.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            && !case.starts_with('.');
        if !usable {
            return Err(fail(format!("line {line}: case `{case}` is not a file name (letters, digits, - _ .; not starting with .)")));
        }
        if !ids.insert(case.clone()) {
            return Err(fail(format!("line {line}: case `{case}` appears twice")));
        }
        rows.push(Row { line, case, values, sets });
    }
    Ok(rows)
}

/// The rows of shard `i` of `n` (1-based): rows i, i + n, …
pub fn shard_rows(rows: Vec<Row>, shard: Option<(usize, usize)>) -> Vec<Row> {
    match shard {
        None => rows,
        Some((i, n)) => rows.into_iter().enumerate().filter(|(k, _)| k % n == i - 1).map(|(_, r)| r).collect(),
    }
}

/// What became of one row.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Rendered,
    /// The image was newer than the template and the row's files.
    Skipped,
    Failed,
}

/// Where a failed row's error points.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ErrorReport {
    /// Diagnostic code (`E015`), when the error is a diagnostic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub code: Option<String>,
    pub message: String,
    /// The file at fault: the template, a node file, a volume file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub column: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub node: Option<u32>,
}

/// One line of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseReport {
    pub case: String,
    /// The row's line in the cases table.
    pub line: usize,
    pub status: Status,
    pub output: PathBuf,
    /// Milliseconds: filling and checking the graph, preparing (volumes,
    /// textures, pipeline), drawing and writing; `total` is all of them.
    pub ms: BTreeMap<String, f64>,
    /// Every problem of a failed row (the first is the one to fix first).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<ErrorReport>,
    /// Seconds since the Unix epoch when the row finished.
    pub finished: f64,
}

/// Totals of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    pub rendered: usize,
    pub skipped: usize,
    pub failed: Vec<CaseReport>,
    pub report: PathBuf,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "batch: {} rendered, {} skipped, {} failed (report: {})",
            self.rendered,
            self.skipped,
            self.failed.len(),
            self.report.display()
        )?;
        for r in &self.failed {
            let first = r.errors.first().map(|e| e.message.as_str()).unwrap_or("failed");
            write!(f, "\n  case {} (line {}): {}", r.case, r.line, first.lines().next().unwrap_or(first))?;
        }
        Ok(())
    }
}

/// The report file of a run.
pub fn report_path(spec: &BatchSpec) -> PathBuf {
    match spec.shard {
        None => spec.out.join("report.jsonl"),
        Some((i, n)) => spec.out.join(format!("report.shard-{i}-of-{n}.jsonl")),
    }
}

/// Renders every row of this shard; `progress` is called once per finished
/// row, in finishing order. Only a template or cases table that cannot be
/// used at all is an `Err`; a row's failure is in the summary.
pub fn run(spec: &BatchSpec, reg: &Registry, progress: &mut dyn FnMut(&CaseReport, usize, usize)) -> Result<Summary, String> {
    let template = graph_file::load(&spec.template).map_err(|d| d.render(&[]))?;
    let rows = read_cases(&spec.cases, &template::placeholders(&template)).map_err(|e| e.to_string())?;
    let rows = shard_rows(rows, spec.shard);
    std::fs::create_dir_all(&spec.out).map_err(|e| format!("{}: cannot create: {e}", spec.out.display()))?;
    let report = report_path(spec);
    let mut sink = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&report)
        .map_err(|e| format!("{}: cannot open: {e}", report.display()))?;

    let total = rows.len();
    let queue = Arc::new(Mutex::new(rows.into_iter()));
    let (tx, rx) = mpsc::channel::<CaseReport>();
    let mut summary = Summary { report: report.clone(), ..Default::default() };
    std::thread::scope(|scope| -> Result<(), String> {
        for _ in 0..spec.jobs.clamp(1, total.clamp(1, crate::limits::MAX_BATCH_JOBS)) {
            let (queue, tx, template) = (queue.clone(), tx.clone(), &template);
            scope.spawn(move || {
                // A renderer per worker, made when its first row needs one.
                let mut renderer: Option<Renderer> = None;
                // The queue's lock is held only while a row is taken, not while it renders.
                let next = || queue.lock().ok().and_then(|mut q| q.next());
                while let Some(row) = next() {
                    let r = render_row(spec, reg, template, &row, &mut renderer);
                    if tx.send(r).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (done, r) in rx.into_iter().enumerate() {
            use std::io::Write;
            let line = serde_json::to_string(&r).map_err(|e| e.to_string())? + "\n";
            // One write per line: lines of one run never interleave.
            sink.write_all(line.as_bytes()).and_then(|_| sink.flush()).map_err(|e| format!("{}: cannot write: {e}", report.display()))?;
            progress(&r, done + 1, total);
            match r.status {
                Status::Rendered => summary.rendered += 1,
                Status::Skipped => summary.skipped += 1,
                Status::Failed => summary.failed.push(r),
            }
        }
        Ok(())
    })?;
    summary.failed.sort_by_key(|r| r.line);
    Ok(summary)
}

/// Fills, checks and renders one row (or skips it when its image is current).
fn render_row(spec: &BatchSpec, reg: &Registry, template: &SceneGraph, row: &Row, renderer: &mut Option<Renderer>) -> CaseReport {
    let output = spec.out.join(format!("{}.png", row.case));
    let start = Instant::now();
    let mut ms = BTreeMap::new();
    let report = |status: Status, errors: Vec<ErrorReport>, ms: BTreeMap<String, f64>| CaseReport {
        case: row.case.clone(),
        line: row.line,
        status,
        output: output.clone(),
        ms: {
            let mut ms = ms;
            ms.insert("total".into(), start.elapsed().as_secs_f64() * 1e3);
            ms
        },
        errors,
        finished: SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64()),
    };
    let fill = (|| -> Result<SceneGraph, Vec<ErrorReport>> {
        let mut g = template.clone();
        template::fill(&mut g, reg, &row.values).map_err(|d| diagnostics_report(&d, &g))?;
        crate::graph::apply_sets(&mut g, &row.sets)
            .map_err(|e| vec![message_report(format!("cases line {}: {e}", row.line), &spec.cases)])?;
        if let Some(s) = spec.size {
            g.scene.size = s;
        }
        Ok(g)
    })();
    let g = match fill {
        Ok(g) => g,
        Err(errors) => return report(Status::Failed, errors, ms),
    };
    if !spec.force && up_to_date(&output, &spec.template, &data_files(&g, reg)) {
        return report(Status::Skipped, Vec::new(), ms);
    }
    ms.insert("fill".into(), start.elapsed().as_secs_f64() * 1e3);
    let r = renderer.take().map_or_else(Renderer::new, Ok).and_then(|mut r| {
        r.budget = spec.gpu_memory;
        let t = Instant::now();
        let result = r.prepare(&g, reg).and_then(|p| {
            ms.insert("prepare".into(), t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let img = r.render_view(&p, &g, g.scene.size)?;
            crate::render::save_png(&img, &output)?;
            ms.insert("render".into(), t.elapsed().as_secs_f64() * 1e3);
            Ok(())
        });
        *renderer = Some(r);
        result
    });
    match r {
        Ok(()) => report(Status::Rendered, Vec::new(), ms),
        Err(e) => report(Status::Failed, render_error_report(e, &g), ms),
    }
}

/// The files a filled graph reads: its file parameters, resolved.
fn data_files(g: &SceneGraph, reg: &Registry) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for n in g.nodes() {
        let Some(kind) = reg.kind(&n.kind) else { continue };
        for (name, v) in &n.params {
            if let (Some(spec), crate::value::Value::Str(p)) = (kind.param(name), v)
                && spec.ty == ParamType::Path
            {
                files.push(g.resolve_path(p));
            }
        }
    }
    files
}

/// Whether `output` exists and is newer than every input (a missing input
/// never is: the row renders, and fails with the missing file).
fn up_to_date(output: &Path, template: &Path, inputs: &[PathBuf]) -> bool {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let Some(out) = modified(output) else { return false };
    std::iter::once(template).chain(inputs.iter().map(PathBuf::as_path)).all(|p| modified(p).is_some_and(|t| t <= out))
}

fn message_report(message: String, file: &Path) -> ErrorReport {
    ErrorReport { code: None, message, file: Some(file.to_path_buf()), line: None, column: None, node: None }
}

fn diagnostic_report(d: &Diagnostic, g: &SceneGraph) -> ErrorReport {
    let text = if d.file == g.path { g.source.clone() } else { std::fs::read_to_string(&d.file).ok() };
    let (line, column) = match (&d.span, text) {
        (Some(span), Some(text)) if span.start <= text.len() => {
            let (l, c) = line_col(&text, span.start);
            (Some(l), Some(c))
        }
        _ => (None, None),
    };
    ErrorReport {
        code: Some(d.code.as_str().to_string()),
        message: d.message.clone(),
        file: Some(d.file.clone()),
        line,
        column,
        node: d.node,
    }
}

fn diagnostics_report(d: &Diagnostics, g: &SceneGraph) -> Vec<ErrorReport> {
    d.iter().map(|d| diagnostic_report(d, g)).collect()
}

fn render_error_report(e: RenderError, g: &SceneGraph) -> Vec<ErrorReport> {
    match e {
        RenderError::Graph(d) => diagnostics_report(&d, g),
        RenderError::Volume(v) => {
            let path = v.path().to_path_buf();
            // The node whose file it is, when one names it.
            let node = g
                .nodes()
                .find(|n| matches!(n.params.get("file"), Some(crate::value::Value::Str(f)) if g.resolve_path(f) == path))
                .map(|n| n.id);
            vec![ErrorReport { code: None, message: v.to_string(), file: Some(path), line: None, column: None, node }]
        }
        RenderError::Write { path, message } => vec![message_report(message, &path)],
        other => vec![ErrorReport { code: None, message: other.to_string(), file: None, line: None, column: None, node: None }],
    }
}
