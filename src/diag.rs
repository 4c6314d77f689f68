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

/// Declares [`Code`]: each variant with its stable code text and its one-line
/// meaning, which is also the variant's doc and the row of
/// `docs/diagnostics.md` (a test holds the two equal).
macro_rules! codes {
    ($( #[doc = $doc:literal] $name:ident = $code:literal, )*) => {
        /// Every kind of problem volgraph reports, with its stable code.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Code {
            $( #[doc = $doc] $name, )*
        }

        impl Code {
            /// Every code, in the order `docs/diagnostics.md` lists them.
            pub const ALL: &'static [Code] = &[$(Code::$name),*];

            /// The stable code text, e.g. `E004`.
            pub fn as_str(self) -> &'static str {
                match self { $(Code::$name => $code,)* }
            }

            /// What the code means: one line, as in `docs/diagnostics.md`.
            pub fn meaning(self) -> &'static str {
                match self { $(Code::$name => $doc.trim_start(),)* }
            }
        }
    };
}

codes! {
    /// the graph file cannot be read or is not UTF-8
    GraphUnreadable = "G001",
    /// the graph file is not valid TOML, or has an unknown top-level key or node field
    GraphSyntax = "G002",
    /// a node id is negative or too large
    BadNodeId = "G003",
    /// unknown node kind
    UnknownKind = "E001",
    /// a parameter the kind does not have
    UnknownParam = "E002",
    /// a required parameter (one without a default) is missing
    MissingParam = "E003",
    /// a parameter value of the wrong type (or an unknown transfer-function name, or a bad polygon: more than 32 vertices, fewer than 3 but not none, a vertex that is not two numbers)
    BadParamValue = "E004",
    /// a parameter value outside its range, or not finite
    ParamOutOfRange = "E005",
    /// a required input is not connected
    InputNotConnected = "E006",
    /// two outputs into an input that takes one
    InputTakesOne = "E007",
    /// port type mismatch (e.g. a colour into a field input)
    PortTypeMismatch = "E008",
    /// an input port the kind does not have
    UnknownPort = "E009",
    /// an input names a node that does not exist
    MissingNode = "E010",
    /// a node lies on a cycle (reported on each node of it, naming the whole cycle)
    Cycle = "E011",
    /// no composite node
    NoComposite = "E012",
    /// more than one composite node
    SeveralComposites = "E013",
    /// a volume's subtree does not reach a combine node
    VolumeNotCombined = "E014",
    /// a file parameter names a file that does not exist
    FileMissing = "E015",
    /// duplicate node id
    DuplicateNodeId = "E016",
    /// a bad scene or camera setting
    BadSetting = "E017",
    /// a combine node with the wrong number of inputs for its arity
    CombineArity = "E018",
    /// an object of an `objects` parameter names a data volume (`volume = k`) whose input `volume<k>` is not connected
    ObjectVolumeNotConnected = "E019",
    /// a case template's `${name}` placeholder has no value (templates are filled by `volgraph batch` or the Python package)
    PlaceholderUnfilled = "E020",
    /// the graph is past one of volgraph's documented limits (`docs/limits.md`), such as its number of nodes
    OverLimit = "E021",
    /// the composite's input is not a combine node
    CompositeNotFromCombine = "P001",
    /// a colour chain does not start at a classify node
    ChainNotFromClassify = "P002",
    /// an extra field input (e.g. a mask) does not come from a volume through transforms
    FieldNotFromVolume = "P003",
    /// an interval node's `apply_to` names a volume that no chain of the combine node renders
    ApplyToNotRendered = "P004",
    /// a composite's rgba input (e.g. clipped skull peeling's `outside`) is not the end of a colour chain (a classify, shade or modulate node)
    RgbaNotChainEnd = "P005",
    /// a pass node's volume used where it cannot be: as a chain's volume (read it through an extra input such as `clip.mask`'s `mask`), or as another pass's input
    PassVolumeMisused = "P006",
    /// a pass's mask `file` cannot be read, or exists but is not a volgraph mask (it is never overwritten)
    MaskFileUnreadable = "M001",
    /// a pass's mask `file` is a volgraph mask on another grid than the mask's
    MaskFileOtherGrid = "M002",
    /// a pass's mask `file` cannot be written
    MaskFileUnwritable = "M003",
    /// naga rejected the composed shader; reported on the node whose code (or generated code) failed, with the node file's line
    ShaderRejected = "C001",
    /// internal: the plan's uniform layout disagrees with naga's
    LayoutMismatch = "C002",
    /// a node directory or file cannot be read
    NodeFileUnreadable = "N001",
    /// a node file is not UTF-8
    NodeFileNotUtf8 = "N002",
    /// a manifest, preset or colour map is not valid TOML for its schema
    NodeFileSchema = "N003",
    /// unknown stage, or a kind name that does not match its stage
    BadStage = "N004",
    /// a bad parameter declaration (name, type, default)
    BadParamDecl = "N005",
    /// a bad resource declaration
    BadResourceDecl = "N006",
    /// an unknown `needs` entry
    UnknownNeeds = "N007",
    /// a missing or misplaced body file
    BodyFile = "N008",
    /// a kind, preset or colour map defined twice
    DefinedTwice = "N009",
    /// a preset names a colour map that does not exist
    PresetColormapMissing = "N010",
    /// a bad transfer function or window in a preset or colour map
    BadPresetTf = "N011",
    /// a bad extra input declaration
    BadInputDecl = "N012",
    /// a bad control-node output, or a control node missing the parameters its output needs
    BadControlOutput = "N013",
    /// a bad arity declaration
    BadArityDecl = "N014",
    /// a pass kind without a `grid` naming one of its field inputs, or a `grid` on another stage
    BadPassGrid = "N015",
    /// a bad `[empty_space]` (window, tables, opacity) or `transparent_noop` declaration
    BadSkipDecl = "N016",
    /// the body does not match its stage contract (naga's message, with the body line)
    ContractMismatch = "N020",
}

impl fmt::Display for Code {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One problem, with where it is and which node it concerns.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// What kind of problem it is; its text (e.g. `E004`) is stable.
    pub code: Code,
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
    pub fn new(code: Code, file: &Path, message: impl Into<String>) -> Self {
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
            let mut cs = CsDiagnostic::error().with_code(d.code.as_str()).with_message(message);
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
