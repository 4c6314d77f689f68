//! Diagnostics: every problem volgraph finds in a graph file, a node file or a
//! volume is a [`Diagnostic`] naming the file, the place in it and the node it
//! concerns. Rendering goes through codespan-reporting so every tool prints the
//! same `file:line:col` style.

use codespan_reporting::diagnostic::{Diagnostic as CsDiagnostic, Label};
use codespan_reporting::files::SimpleFiles;
use codespan_reporting::term::{self, Config};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// One problem, with where it is and which node it concerns.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// Stable code, e.g. `E004`; listed in `docs/diagnostics.md`.
    pub code: &'static str,
    pub message: String,
    /// The file the span points into (graph file or node file).
    pub file: PathBuf,
    /// Byte range in `file`, when known.
    pub span: Option<Range<usize>>,
    /// Label text shown under the span.
    pub label: String,
    /// The node instance id the problem concerns, when there is one.
    pub node: Option<u32>,
    pub notes: Vec<String>,
}

impl Diagnostic {
    pub fn new(code: &'static str, file: &Path, message: impl Into<String>) -> Self {
        Diagnostic {
            code,
            message: message.into(),
            file: file.to_path_buf(),
            span: None,
            label: String::new(),
            node: None,
            notes: Vec::new(),
        }
    }
    pub fn at(mut self, span: Option<Range<usize>>, label: impl Into<String>) -> Self {
        self.span = span;
        self.label = label.into();
        self
    }
    pub fn node(mut self, id: u32) -> Self {
        self.node = Some(id);
        self
    }
    pub fn note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }
}

/// A batch of problems, all reported at once.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Diagnostics(pub Vec<Diagnostic>);

impl Diagnostics {
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    pub fn len(&self) -> usize {
        self.0.len()
    }
    pub fn push(&mut self, d: Diagnostic) {
        self.0.push(d);
    }
    pub fn iter(&self) -> impl Iterator<Item = &Diagnostic> {
        self.0.iter()
    }

    /// Renders every diagnostic as plain text (no colour), with the source
    /// lines they point at. `sources` supplies file texts; a file that is not
    /// given is read from disk, and when that fails the span is dropped.
    pub fn render(&self, sources: &[(PathBuf, String)]) -> String {
        let mut files = SimpleFiles::new();
        let mut ids: Vec<(PathBuf, usize, usize)> = Vec::new(); // path, id, text len
        let mut out = term::termcolor::NoColor::new(Vec::<u8>::new());
        let config = Config::default();
        for d in &self.0 {
            let known = ids.iter().find(|(p, _, _)| p == &d.file).map(|(_, id, len)| (*id, *len));
            let file = match known {
                Some(f) => Some(f),
                None => {
                    let text = sources
                        .iter()
                        .find(|(p, _)| p == &d.file)
                        .map(|(_, t)| t.clone())
                        .or_else(|| std::fs::read_to_string(&d.file).ok());
                    text.map(|t| {
                        let len = t.len();
                        let id = files.add(d.file.display().to_string(), t);
                        ids.push((d.file.clone(), id, len));
                        (id, len)
                    })
                }
            };
            let mut message = d.message.clone();
            if let Some(n) = d.node {
                message = format!("node {n}: {message}");
            }
            let mut cs = CsDiagnostic::error().with_code(d.code).with_message(message);
            match (file, &d.span) {
                (Some((id, len)), Some(span)) if span.end <= len => {
                    cs = cs.with_labels(vec![Label::primary(id, span.clone()).with_message(d.label.clone())]);
                }
                _ => {
                    let mut notes = vec![format!("in {}", d.file.display())];
                    if !d.label.is_empty() {
                        notes.push(d.label.clone());
                    }
                    cs = cs.with_notes(notes);
                }
            }
            cs = cs.with_notes(d.notes.clone());
            if term::emit(&mut out, &config, &files, &cs).is_err() {
                // Only reachable on a span outside its file; fall back to one line.
                return self.to_string();
            }
        }
        String::from_utf8_lossy(&out.into_inner()).into_owned()
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for d in &self.0 {
            writeln!(f, "{d}")?;
        }
        Ok(())
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "error[{}]: ", self.code)?;
        if let Some(n) = self.node {
            write!(f, "node {n}: ")?;
        }
        write!(f, "{} ({})", self.message, self.file.display())
    }
}

impl std::error::Error for Diagnostics {}

/// Line and column (both 1-based) of a byte offset in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(before.len(), |nl| before.len() - nl - 1) + 1;
    (line, col)
}
