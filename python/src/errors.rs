//! Diagnostics and failures as the Python objects of `volgraph._types`:
//! `Diagnostic` records and the `VolgraphError` family of exceptions.

use std::path::PathBuf;

use codespan_reporting::files::{Files, SimpleFile};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use volgraph::diag::{Diagnostic, Diagnostics};
use volgraph::render::RenderError;

/// The pure-Python module holding the record and exception types.
fn types(py: Python<'_>) -> PyResult<Bound<'_, PyModule>> {
    py.import("volgraph._types")
}

/// Line and column (1-based) of the start of `d`'s span, as the CLI prints
/// them: the file's text comes from `sources` or else from disk (as
/// `Diagnostics::render` finds it), a span past the text's end counts as no
/// span, and codespan computes the position (columns count characters).
pub fn location(d: &Diagnostic, sources: &[(PathBuf, String)]) -> Option<(usize, usize)> {
    let span = d.span.as_ref()?;
    let text = sources.iter().find(|(p, _)| p == &d.file).map(|(_, t)| t.clone()).or_else(|| std::fs::read_to_string(&d.file).ok())?;
    if span.end > text.len() {
        return None;
    }
    let file = SimpleFile::new("", text.as_str());
    let loc = file.location((), span.start).ok()?;
    Some((loc.line_number, loc.column_number))
}

/// One diagnostic as a `volgraph.Diagnostic`.
fn diagnostic<'py>(py: Python<'py>, d: &Diagnostic, sources: &[(PathBuf, String)]) -> PyResult<Bound<'py, PyAny>> {
    let (line, column) = location(d, sources).unzip();
    let kw = PyDict::new(py);
    kw.set_item("code", d.code.as_str())?;
    kw.set_item("message", &d.message)?;
    kw.set_item("file", d.file.display().to_string())?;
    kw.set_item("line", line)?;
    kw.set_item("column", column)?;
    kw.set_item("node", d.node)?;
    kw.set_item("notes", PyList::new(py, &d.notes)?)?;
    kw.set_item("label", &d.label)?;
    types(py)?.getattr("Diagnostic")?.call((), Some(&kw))
}

/// Every diagnostic as a list of `volgraph.Diagnostic`.
pub fn diagnostic_list<'py>(py: Python<'py>, ds: &Diagnostics, sources: &[(PathBuf, String)]) -> PyResult<Bound<'py, PyList>> {
    let items = ds.iter().map(|d| diagnostic(py, d, sources)).collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, items)
}

/// An exception of `volgraph._types` built from `args`.
fn exception<'py>(py: Python<'py>, name: &str, args: impl pyo3::call::PyCallArgs<'py>) -> PyErr {
    match types(py).and_then(|m| m.getattr(name)).and_then(|cls| cls.call1(args)) {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

/// `GraphError` carrying the diagnostics; its message is the CLI's text
/// for them (code, node, `file:line:col`, the source line).
pub fn graph_error(py: Python<'_>, ds: &Diagnostics, sources: &[(PathBuf, String)]) -> PyErr {
    let message = ds.render(sources).trim_end().to_string();
    match diagnostic_list(py, ds, sources) {
        Ok(list) => exception(py, "GraphError", (message, list)),
        Err(e) => e,
    }
}

pub fn gpu_error(py: Python<'_>, message: String) -> PyErr {
    exception(py, "GpuError", (message,))
}

/// A renderer failure as its exception: `GraphError` for diagnostics,
/// `VolumeError` for a volume file, `GpuError` for the adapter, the device
/// (lost, out of memory) and GPU limits.
pub fn render_error(py: Python<'_>, e: RenderError, sources: &[(PathBuf, String)]) -> PyErr {
    match e {
        RenderError::Graph(d) => graph_error(py, &d, sources),
        RenderError::Volume(v) => exception(py, "VolumeError", (v.to_string(), v.path().display().to_string())),
        e @ (RenderError::NoAdapter(_)
        | RenderError::Device(_)
        | RenderError::Gpu(_)
        | RenderError::Limits(_)
        | RenderError::OutOfMemory { .. }
        | RenderError::OverBudget(_)
        | RenderError::DeviceLost(_)) => gpu_error(py, e.to_string()),
        other => exception(py, "VolgraphError", (other.to_string(),)),
    }
}
