//! Node-kind manifests: the TOML file that declares a kind's stage, doc,
//! params, resources and WGSL body.
//!
//! ```toml
//! kind = "classify.lut1d"
//! stage = "classify"
//! doc = "One-dimensional transfer function over a window."
//! body = "lut1d.wgsl"                  # next to this file
//! needs = ["gradient"]                 # optional: sample data the body reads
//! [params.window_center]
//! type = "f32"                         # f32 i32 u32 bool vec2f vec3f vec4f mat4x4f enum tf tf2d polygon objects path string
//! default = 0.5
//! range = [-1e6, 1e6]                  # optional, inclusive
//! unit = "value"
//! doc = "Data value at the middle of the window."
//! [resources.lut]
//! type = "lut1d"                       # a row of the transfer-function atlas (lut2d: 64 rows; objects: see crate::value::objects)
//! param = "tf"                         # rasterized from this tf parameter
//! doc = "The colour/opacity table."
//! [inputs.volume0]                     # an extra input (classify, clip, shade, … kinds)
//! type = "field"
//! handle = true                        # per-sample stages: a FieldRef the body samples itself, not a Sample
//! optional = true                      # may stay unconnected (handle fields only): the body gets a null FieldRef
//! doc = "…"
//! [inputs.volume]                      # interval kinds: a field the renderer derives from the input
//! type = "field"
//! derive = "surface_depth"             # see `Derivation`: the body samples the derived volume
//! doc = "…"
//! ```
//!
//! `needs = ["input_handle"]` (classify kinds) appends the kind's own `in`
//! field as a last `FieldRef` argument (a label map sampled away from the
//! sample point). A classify body may also define
//! `fn classify_object(s: Sample, p: Params, extras…) -> ObjectHit`: the
//! segment (object) its last `classify` call put the sample in, which the
//! compiler hands to the composite in `SampleCtx` (two-level compositing).
//! A kind with an `objects` parameter reads its records through the
//! compiler-provided `object_record(o: u32) -> ObjectRecord` and
//! `object_component(i: u32) -> ComponentRecord` (straight from the uniform:
//! indexing the by-value `p` would copy the whole table). `body` may be a
//! list of files (shared helpers first), concatenated in order.

use super::contract::Stage;
use super::presets::TfSource;
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::value::{Typed, Value, tf_points};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A node kind, loaded and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeKind {
    pub name: String,
    pub stage: Stage,
    pub doc: String,
    /// In name order (the uniform layout follows it).
    pub params: Vec<ParamSpec>,
    pub resources: Vec<ResourceSpec>,
    pub inputs: Vec<PortSpec>,
    pub output: Option<PortType>,
    /// The chain must compute gradients for this node (costs six extra samples).
    pub needs_gradient: bool,
    /// Classify kinds: the body takes its own `in` field as a last `FieldRef` argument.
    pub input_handle: bool,
    /// Classify kinds whose body defines `classify_object` (segmented rendering).
    pub has_object: bool,
    /// Combine kinds: the number of inputs they take, [min, max].
    pub arity: Option<(u32, u32)>,
    /// Clip kinds whose body also defines `clip_range(ray, p, ...) -> vec2f`:
    /// a t range along the ray outside which nothing is kept, so the ray
    /// caster can skip those samples.
    pub has_clip_range: bool,
    /// A ray kind that also defines `fn ray_focal(ray: Ray, ivs: Intervals, p: Params) -> vec4f`:
    /// rays it marks `focal != 0u` are rendered by that function instead of the sample loop.
    pub has_focal: bool,
    /// An interval kind that also defines `fn pre_pass(ray: Ray, ivs: Intervals, p: Params, extras…) -> vec4f`:
    /// the compiler runs it as a pass before the ray caster, one texel per pixel
    /// (Rgba32Float), and hands the result to `interval` as a last argument
    /// `texture_2d<f32>` (read with `textureLoad` at `frag_pixel`).
    pub has_pass: bool,
    /// A pass kind: the extra input whose grid (and placement, through its
    /// transforms) the volume it computes lives on.
    pub grid: Option<String>,
    /// WGSL source of the body (empty for the `volume` source, whose sampling
    /// code is generated).
    pub body: String,
    pub manifest_path: PathBuf,
    pub body_path: PathBuf,
}

impl NodeKind {
    /// Inputs declared by the manifest, in the order the body receives them.
    pub fn extra_inputs(&self) -> impl Iterator<Item = &PortSpec> {
        self.inputs.iter().filter(|p| p.extra)
    }
    pub fn param(&self, name: &str) -> Option<&ParamSpec> {
        self.params.iter().find(|p| p.name == name)
    }
    pub fn input(&self, name: &str) -> Option<&PortSpec> {
        self.inputs.iter().find(|p| p.name == name)
    }
    /// Params that live in the uniform buffer, in layout order.
    pub fn uniform_params(&self) -> impl Iterator<Item = &ParamSpec> {
        self.params.iter().filter(|p| p.ty.wgsl().is_some())
    }
    /// The kind's `objects` parameter (at most one), read through `object_record`.
    pub fn objects_param(&self) -> Option<&ParamSpec> {
        self.params.iter().find(|p| p.ty == ParamType::Objects)
    }
}

/// The most vertices a `polygon` parameter holds (the uniform's fixed capacity).
pub const POLYGON_MAX: usize = 32;

#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    pub ty: ParamType,
    pub default: Option<Value>,
    pub range: Option<(f64, f64)>,
    pub unit: Option<String>,
    pub doc: String,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ParamType {
    F32,
    I32,
    U32,
    Bool,
    Vec2,
    Vec3,
    Vec4,
    Mat4,
    Enum(Vec<String>),
    /// A transfer function: a colour-map or preset name, or [x, r, g, b, a] points.
    Tf,
    /// A 2D transfer function over (value, gradient magnitude): boxes
    /// [x0, x1, g0, g1, r, g, b, a] in [0, 1]².
    Tf2d,
    /// A screen-space polygon: up to [`POLYGON_MAX`] [x, y] vertices in
    /// normalized image coordinates ([0, 1]², y down), or none (an empty
    /// list: the region is unused). The body sees the prelude's `Polygon`.
    Polygon,
    /// A list of segmented objects (labels → volume, transfer function,
    /// mode, clip box…), lowered to the prelude's `ObjectTable` uniform and
    /// an `objects` resource's atlas rows; see [`crate::value::objects`].
    Objects,
    /// A file, relative to the graph file.
    Path,
    Str,
}

impl ParamType {
    fn parse(name: &str, choices: Option<Vec<String>>) -> Result<ParamType, String> {
        Ok(match name {
            "f32" => ParamType::F32,
            "i32" => ParamType::I32,
            "u32" => ParamType::U32,
            "bool" => ParamType::Bool,
            "vec2f" => ParamType::Vec2,
            "vec3f" => ParamType::Vec3,
            "vec4f" => ParamType::Vec4,
            "mat4x4f" => ParamType::Mat4,
            "enum" => match choices {
                Some(c) if !c.is_empty() => ParamType::Enum(c),
                _ => return Err("an enum parameter needs a non-empty `choices` list".into()),
            },
            "tf" => ParamType::Tf,
            "tf2d" => ParamType::Tf2d,
            "polygon" => ParamType::Polygon,
            "objects" => ParamType::Objects,
            "path" => ParamType::Path,
            "string" => ParamType::Str,
            other => {
                return Err(format!(
                    "unknown parameter type `{other}` (expected f32, i32, u32, bool, vec2f, vec3f, vec4f, mat4x4f, enum, tf, tf2d, polygon, objects, path or string)"
                ));
            }
        })
    }

    /// The WGSL type of this parameter in the node's `Params` struct; `None`
    /// for parameters that are not uniforms (tf, path, string).
    pub fn wgsl(&self) -> Option<&'static str> {
        Some(match self {
            ParamType::F32 => "f32",
            ParamType::I32 => "i32",
            ParamType::U32 | ParamType::Bool | ParamType::Enum(_) => "u32",
            ParamType::Vec2 => "vec2f",
            ParamType::Vec3 => "vec3f",
            ParamType::Vec4 => "vec4f",
            ParamType::Mat4 => "mat4x4f",
            ParamType::Polygon => "Polygon",
            ParamType::Objects => "ObjectTable",
            ParamType::Tf | ParamType::Tf2d | ParamType::Path | ParamType::Str => return None,
        })
    }

    pub fn describe(&self) -> String {
        match self {
            ParamType::F32 => "a number (f32)".into(),
            ParamType::I32 => "an integer (i32)".into(),
            ParamType::U32 => "a non-negative integer (u32)".into(),
            ParamType::Bool => "true or false".into(),
            ParamType::Vec2 => "a list of 2 numbers".into(),
            ParamType::Vec3 => "a list of 3 numbers".into(),
            ParamType::Vec4 => "a list of 4 numbers".into(),
            ParamType::Mat4 => "a 4x4 matrix (16 numbers, row by row)".into(),
            ParamType::Enum(c) => format!("one of {}", c.iter().map(|c| format!("\"{c}\"")).collect::<Vec<_>>().join(", ")),
            ParamType::Tf => "a colour-map or preset name, or a list of [x, r, g, b, a] points".into(),
            ParamType::Tf2d => "a list of [x0, x1, g0, g1, r, g, b, a] boxes".into(),
            ParamType::Polygon => {
                format!(
                    "a polygon: a list of 3 to {POLYGON_MAX} [x, y] vertices in normalized image coordinates ([0, 1]², y down), or [] for none"
                )
            }
            ParamType::Objects => "a list of object tables ({ labels = [...], volume = 0, tf = \"gray\", mode = \"shaded\", … })".into(),
            ParamType::Path => "a file path (string)".into(),
            ParamType::Str => "a string".into(),
        }
    }

    /// Checks a value's type (not its range); `Err` says what was expected.
    pub fn check(&self, v: &Value) -> Result<Typed, String> {
        let wrong = || format!("expected {}, found {}", self.describe(), v.type_name());
        let floats = |n: usize| -> Result<Typed, String> {
            match v.as_f64_list() {
                Some(list) if list.len() == n => Ok(Typed::Floats(list.iter().map(|x| *x as f32).collect())),
                Some(list) => Err(format!("expected {}, found a list of {}", self.describe(), list.len())),
                None => Err(wrong()),
            }
        };
        match self {
            ParamType::F32 => v.as_f64().map(|x| Typed::Floats(vec![x as f32])).ok_or_else(wrong),
            ParamType::I32 => match v {
                Value::Int(i) => i32::try_from(*i).map(Typed::I32).map_err(|_| format!("{i} does not fit in an i32")),
                _ => Err(wrong()),
            },
            ParamType::U32 => match v {
                Value::Int(i) => u32::try_from(*i).map(Typed::U32).map_err(|_| format!("{i} does not fit in a u32")),
                _ => Err(wrong()),
            },
            ParamType::Bool => match v {
                Value::Bool(b) => Ok(Typed::U32(*b as u32)),
                _ => Err(wrong()),
            },
            ParamType::Vec2 => floats(2),
            ParamType::Vec3 => floats(3),
            ParamType::Vec4 => floats(4),
            ParamType::Mat4 => {
                // Written row by row (as people write matrices), stored column-major.
                let Typed::Floats(rows) = floats(16)? else { unreachable!("floats() returns Floats") };
                let mut cols = vec![0.0f32; 16];
                for r in 0..4 {
                    for c in 0..4 {
                        cols[c * 4 + r] = rows[r * 4 + c];
                    }
                }
                Ok(Typed::Floats(cols))
            }
            ParamType::Enum(choices) => match v {
                Value::Str(s) => choices
                    .iter()
                    .position(|c| c == s)
                    .map(|i| Typed::U32(i as u32))
                    .ok_or_else(|| format!("`{s}` is not {}", self.describe())),
                _ => Err(wrong()),
            },
            ParamType::Tf => match v {
                Value::Str(s) => Ok(Typed::Tf(TfSource::Named(s.clone()))),
                _ => tf_points(v).map(|p| Typed::Tf(TfSource::Points(p))),
            },
            ParamType::Tf2d => crate::value::tf2d_boxes(v).map(Typed::Tf2d),
            ParamType::Polygon => crate::value::polygon(v, POLYGON_MAX).map(Typed::Polygon),
            ParamType::Objects => crate::value::objects::ObjectTable::parse(v).map(|t| Typed::Objects(Box::new(t))),
            ParamType::Path | ParamType::Str => match v {
                Value::Str(s) => Ok(Typed::Text(s.clone())),
                _ => Err(wrong()),
            },
        }
    }
}

impl ParamSpec {
    /// Checks type and range; the error says what is wrong with the value.
    pub fn check(&self, v: &Value) -> Result<Typed, (bool, String)> {
        let typed = self.ty.check(v).map_err(|e| (false, e))?;
        if let (Some((lo, hi)), Typed::Floats(xs)) = (self.range, &typed)
            && let Some(x) = xs.iter().find(|x| !(lo as f32..=hi as f32).contains(*x))
        {
            return Err((true, format!("{x} is outside the allowed range {lo} ..= {hi}")));
        }
        if let Some((lo, hi)) = self.range {
            let int = match &typed {
                Typed::I32(i) => Some(*i as f64),
                Typed::U32(u) if matches!(self.ty, ParamType::U32) => Some(*u as f64),
                _ => None,
            };
            if let Some(i) = int.filter(|i| !(lo..=hi).contains(i)) {
                return Err((true, format!("{i} is outside the allowed range {lo} ..= {hi}")));
            }
        }
        if let Typed::Floats(xs) = &typed
            && xs.iter().any(|x| !x.is_finite())
        {
            return Err((true, "the value is not a finite number".into()));
        }
        Ok(typed)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ResourceSpec {
    pub name: String,
    pub ty: ResourceType,
    /// The parameter the resource is built from (a `tf` for a `lut1d`).
    pub param: Option<String>,
    pub doc: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResourceType {
    /// One row of the transfer-function atlas; the body sees the row index
    /// as a `u32` field of its `Params` named after the resource.
    Lut1d,
    /// `LUT2D_ROWS` consecutive atlas rows (value across, gradient magnitude
    /// down), from a `tf2d` parameter; the body sees the first row.
    Lut2d,
    /// [`crate::value::objects::ROWS`] atlas rows from an `objects` parameter: the
    /// label → object table, then the objects' 1D and 2D tables.
    Objects,
}

impl ResourceType {
    /// Atlas rows the resource takes.
    pub fn rows(self) -> u32 {
        match self {
            ResourceType::Lut1d => 1,
            ResourceType::Lut2d => crate::value::tf::LUT2D_ROWS as u32,
            ResourceType::Objects => crate::value::objects::ROWS as u32,
        }
    }
}

/// What flows along an edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum PortType {
    /// A volume's scalar field (volume → transform → clip → classify).
    Field,
    /// Colour and opacity per sample.
    Rgba,
    Ray,
    Intervals,
    /// A plane shared by several nodes (a master clip plane): prelude `struct Plane`.
    Plane,
    /// A point shared by several nodes (a focus of attention): prelude `struct Point`.
    Point,
    /// An opaque surface (a section plane of raw data) the composite embeds.
    Section,
}

impl PortType {
    pub fn name(self) -> &'static str {
        match self {
            PortType::Field => "field",
            PortType::Rgba => "rgba",
            PortType::Ray => "ray",
            PortType::Intervals => "intervals",
            PortType::Plane => "plane",
            PortType::Point => "point",
            PortType::Section => "section",
        }
    }

    pub fn parse(s: &str) -> Option<PortType> {
        [PortType::Field, PortType::Rgba, PortType::Ray, PortType::Intervals, PortType::Plane, PortType::Point, PortType::Section]
            .into_iter()
            .find(|t| t.name() == s)
    }

    /// For types a control node provides: the prelude struct and its fields
    /// (each filled from the control node's parameter of the same name).
    pub fn control_struct(self) -> Option<(&'static str, &'static [(&'static str, &'static str)])> {
        match self {
            PortType::Plane => Some(("Plane", &[("normal", "vec3f"), ("point", "vec3f")])),
            PortType::Point => Some(("Point", &[("pos", "vec3f")])),
            _ => None,
        }
    }

    /// The WGSL argument type an extra input of this type arrives as in a
    /// body of `stage`: a field is the chain's `Sample` at the current point
    /// for per-sample stages, and a `FieldRef` (a handle the body samples
    /// itself along the ray) for per-ray stages (interval, ray, section); for
    /// a composite, an rgba input is the per-sample colour of the chain that
    /// ends at its source (a classify, shade or modulate node).
    pub fn arg_type(self, stage: Stage) -> Option<&'static str> {
        let per_ray = matches!(stage, Stage::Interval | Stage::Ray | Stage::Section | Stage::Pass);
        match self {
            PortType::Rgba if stage == Stage::Composite => Some("vec4f"),
            PortType::Field if per_ray => Some("FieldRef"),
            PortType::Field => Some("Sample"),
            PortType::Intervals if stage == Stage::Interval => Some("Intervals"),
            _ => self.control_struct().map(|(s, _)| s),
        }
    }
}

impl PortSpec {
    /// The WGSL type the body receives this input as (see [`PortType::arg_type`];
    /// a `handle` field is a `FieldRef`).
    pub fn arg_type(&self, stage: Stage) -> Option<&'static str> {
        if self.handle { Some("FieldRef") } else { self.ty.arg_type(stage) }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct PortSpec {
    pub name: String,
    pub ty: PortType,
    /// Takes several sources (combine inputs, interval lists).
    pub multi: bool,
    pub required: bool,
    /// Declared by the manifest (beyond the stage's own ports): the body
    /// receives it as an extra argument after `p`, in name order.
    pub extra: bool,
    /// A field a per-sample body receives as a `FieldRef` (sampled where it
    /// likes) instead of a `Sample` at the point.
    pub handle: bool,
    /// The body reads a volume derived from this input's (on its grid), not
    /// the input itself; the renderer and the oracle compute it.
    pub derive: Option<Derivation>,
    pub doc: String,
}

/// A volume the renderer derives on the CPU from a node's field input
/// (`derive = "…"` on the input in the manifest), recomputed when the node's
/// parameters it depends on change — never a pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Derivation {
    /// Each inside voxel's Euclidean distance in mm to the surface of the
    /// region above `threshold` (see `crate::crop`). The kind must declare
    /// `threshold` (f32), `region` (enum whole / rect) and `rect` (vec4f).
    SurfaceDepth,
}

impl Derivation {
    pub const ALL: [Derivation; 1] = [Derivation::SurfaceDepth];

    /// The manifest's name for it.
    pub fn name(self) -> &'static str {
        match self {
            Derivation::SurfaceDepth => "surface_depth",
        }
    }

    /// The stage that may declare it, and the parameters (name, WGSL type)
    /// the derivation reads from the node.
    fn requires(self) -> (Stage, &'static [(&'static str, &'static str)]) {
        match self {
            Derivation::SurfaceDepth => (Stage::Interval, &[("threshold", "f32"), ("region", "u32"), ("rect", "vec4f")]),
        }
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawBody {
    One(String),
    Files(Vec<String>),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawManifest {
    kind: String,
    stage: String,
    doc: String,
    body: Option<RawBody>,
    #[serde(default)]
    needs: Vec<String>,
    #[serde(default)]
    params: BTreeMap<String, RawParam>,
    #[serde(default)]
    resources: BTreeMap<String, RawResource>,
    #[serde(default)]
    inputs: BTreeMap<String, RawInput>,
    /// For control nodes: what they provide (`plane`, `point`).
    output: Option<String>,
    /// For combine kinds: how many inputs they take, [min, max].
    arity: Option<[u32; 2]>,
    /// For pass kinds: the field input whose grid the computed volume takes.
    grid: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInput {
    #[serde(rename = "type")]
    ty: String,
    #[serde(default)]
    handle: bool,
    #[serde(default)]
    optional: bool,
    derive: Option<String>,
    doc: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParam {
    #[serde(rename = "type")]
    ty: String,
    default: Option<toml::Value>,
    range: Option<[f64; 2]>,
    unit: Option<String>,
    choices: Option<Vec<String>>,
    doc: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawResource {
    #[serde(rename = "type")]
    ty: String,
    param: Option<String>,
    doc: String,
}

/// Parses one manifest; `bodies` holds every `.wgsl` file of the same load.
pub fn parse_manifest(path: &Path, text: &str, bodies: &BTreeMap<&Path, &str>) -> Result<NodeKind, Diagnostics> {
    let err = |code, msg: String| Diagnostics(vec![Diagnostic::new(code, path, msg)]);
    let raw: RawManifest = toml::from_str(text).map_err(|e| {
        Diagnostics(vec![
            Diagnostic::new(Code::NodeFileSchema, path, format!("invalid node manifest: {}", e.message())).at(e.span(), "here"),
        ])
    })?;
    let stage = Stage::parse(&raw.stage).ok_or_else(|| {
        err(Code::BadStage, format!("unknown stage `{}` (expected one of {})", raw.stage, Stage::ALL.map(|s| s.name()).join(", ")))
    })?;
    if !raw.kind.starts_with(stage.name()) {
        return Err(err(
            Code::BadStage,
            format!("kind `{}` must be named after its stage (`{}` or `{}.…`)", raw.kind, stage.name(), stage.name()),
        ));
    }
    if !raw.kind.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.') {
        return Err(err(Code::BadStage, format!("kind name `{}` may hold only letters, digits, `_` and `.`", raw.kind)));
    }
    let mut diags = Diagnostics::default();
    let mut params = Vec::new();
    for (name, rp) in raw.params {
        if !is_ident(&name) {
            diags.push(Diagnostic::new(Code::BadParamDecl, path, format!("parameter name `{name}` is not a WGSL identifier")));
            continue;
        }
        let ty = match ParamType::parse(&rp.ty, rp.choices) {
            Ok(t) => t,
            Err(e) => {
                diags.push(Diagnostic::new(Code::BadParamDecl, path, format!("parameter `{name}`: {e}")));
                continue;
            }
        };
        let default = match rp.default.as_ref().map(Value::from_toml).transpose() {
            Ok(d) => d,
            Err(e) => {
                diags.push(Diagnostic::new(Code::BadParamDecl, path, format!("parameter `{name}`: default: {e}")));
                continue;
            }
        };
        let spec = ParamSpec { name: name.clone(), ty, default, range: rp.range.map(|[a, b]| (a, b)), unit: rp.unit, doc: rp.doc };
        if let Some(d) = &spec.default
            && let Err((_, e)) = spec.check(d)
        {
            diags.push(Diagnostic::new(Code::BadParamDecl, path, format!("parameter `{name}`: default: {e}")));
            continue;
        }
        params.push(spec);
    }
    let mut resources = Vec::new();
    for (name, rr) in raw.resources {
        let ty = match rr.ty.as_str() {
            "lut1d" => ResourceType::Lut1d,
            "lut2d" => ResourceType::Lut2d,
            "objects" => ResourceType::Objects,
            other => {
                diags.push(Diagnostic::new(
                    Code::BadResourceDecl,
                    path,
                    format!("resource `{name}`: unknown type `{other}` (expected lut1d, lut2d or objects)"),
                ));
                continue;
            }
        };
        let want = match ty {
            ResourceType::Lut1d => ParamType::Tf,
            ResourceType::Lut2d => ParamType::Tf2d,
            ResourceType::Objects => ParamType::Objects,
        };
        let from = rr.param.as_ref().and_then(|p| params.iter().find(|s| &s.name == p)).map(|s| s.ty == want);
        if from != Some(true) {
            let what = match ty {
                ResourceType::Lut1d => "a lut1d needs `param` naming a tf",
                ResourceType::Lut2d => "a lut2d needs `param` naming a tf2d",
                ResourceType::Objects => "an objects resource needs `param` naming an objects",
            };
            diags.push(Diagnostic::new(Code::BadResourceDecl, path, format!("resource `{name}`: {what} parameter of this kind")));
            continue;
        }
        if params.iter().any(|p| p.name == name) || !is_ident(&name) {
            diags.push(Diagnostic::new(
                Code::BadResourceDecl,
                path,
                format!("resource name `{name}` must be a WGSL identifier unlike any parameter name"),
            ));
            continue;
        }
        resources.push(ResourceSpec { name, ty, param: rr.param, doc: rr.doc });
    }
    if params.iter().filter(|p| p.ty == ParamType::Objects).count() > 1 {
        diags.push(Diagnostic::new(Code::BadParamDecl, path, "a kind takes at most one `objects` parameter"));
    }
    let mut needs_gradient = false;
    let mut input_handle = false;
    for n in &raw.needs {
        match n.as_str() {
            "gradient" => needs_gradient = true,
            "input_handle" if stage == Stage::Classify => input_handle = true,
            other => diags.push(Diagnostic::new(
                Code::UnknownNeeds,
                path,
                format!("unknown need `{other}` (expected gradient, or input_handle for classify kinds)"),
            )),
        }
    }
    let (body, body_path) = match (&raw.body, stage) {
        (None, Stage::Volume | Stage::Control) => (String::new(), path.to_path_buf()),
        (Some(_), Stage::Volume | Stage::Control) => {
            diags.push(Diagnostic::new(Code::BodyFile, path, "volume and control kinds have no body: their code is generated"));
            (String::new(), path.to_path_buf())
        }
        (None, _) => {
            diags.push(Diagnostic::new(Code::BodyFile, path, "missing `body = \"file.wgsl\"`"));
            (String::new(), path.to_path_buf())
        }
        (Some(b), _) => {
            // Several files (shared helpers first) are concatenated; the last
            // one names the body in messages.
            let files = match b {
                RawBody::One(f) => vec![f.clone()],
                RawBody::Files(f) => f.clone(),
            };
            let mut text = String::new();
            let mut body_path = path.to_path_buf();
            if files.is_empty() {
                diags.push(Diagnostic::new(Code::BodyFile, path, "`body` lists no file"));
            }
            for f in &files {
                body_path = path.parent().unwrap_or(Path::new("")).join(f);
                match bodies.get(body_path.as_path()) {
                    Some(t) => {
                        text.push_str(t);
                        if !t.ends_with('\n') {
                            text.push('\n');
                        }
                    }
                    None => diags.push(Diagnostic::new(
                        Code::BodyFile,
                        path,
                        format!("body file `{}` not found next to the manifest", body_path.display()),
                    )),
                }
            }
            if files.len() == 1 {
                text = bodies.get(body_path.as_path()).map(|t| t.to_string()).unwrap_or_default();
            }
            (text, body_path)
        }
    };
    if !diags.is_empty() {
        return Err(diags);
    }
    let (mut inputs, mut output) = stage.ports();
    for (name, ri) in raw.inputs {
        let ty = match PortType::parse(&ri.ty) {
            Some(t) if t.arg_type(stage).is_some() => t,
            _ => {
                diags.push(Diagnostic::new(
                    Code::BadInputDecl,
                    path,
                    format!("input `{name}`: type `{}` cannot be an extra input here (expected field, plane or point; intervals for interval kinds; rgba for composite kinds)", ri.ty),
                ));
                continue;
            }
        };
        if !matches!(
            stage,
            Stage::Clip
                | Stage::Classify
                | Stage::Shade
                | Stage::Modulate
                | Stage::Interval
                | Stage::Ray
                | Stage::Section
                | Stage::Composite
                | Stage::Pass
        ) {
            diags.push(Diagnostic::new(
                Code::BadInputDecl,
                path,
                format!(
                    "input `{name}`: only clip, classify, shade, modulate, composite, interval, ray, section and pass kinds take extra inputs"
                ),
            ));
            continue;
        }
        if !is_ident(&name) || inputs.iter().any(|p| p.name == name) {
            diags.push(Diagnostic::new(
                Code::BadInputDecl,
                path,
                format!("input `{name}` must be a WGSL identifier unlike the stage's own ports"),
            ));
            continue;
        }
        let per_sample = matches!(stage, Stage::Clip | Stage::Classify | Stage::Shade | Stage::Modulate);
        if ri.handle && !(per_sample && ty == PortType::Field) {
            diags.push(Diagnostic::new(
                Code::BadInputDecl,
                path,
                format!("input `{name}`: `handle = true` is for field inputs of clip, classify, shade and modulate kinds (per-ray kinds always get a FieldRef)"),
            ));
            continue;
        }
        if ri.optional && !ri.handle {
            diags.push(Diagnostic::new(
                Code::BadInputDecl,
                path,
                format!(
                    "input `{name}`: only `handle = true` field inputs may be optional (an unconnected one arrives as a null FieldRef)"
                ),
            ));
            continue;
        }
        let derive = match ri.derive.as_deref() {
            None => None,
            Some(d) => match Derivation::ALL.into_iter().find(|x| x.name() == d) {
                Some(x) if x.requires().0 == stage && ty == PortType::Field => {
                    for (param, wgsl) in x.requires().1 {
                        if !params.iter().any(|p| p.name == *param && p.ty.wgsl() == Some(*wgsl)) {
                            diags.push(Diagnostic::new(
                                Code::BadInputDecl,
                                path,
                                format!("input `{name}`: `derive = \"{d}\"` reads a `{wgsl}` parameter `{param}`, which the kind does not declare"),
                            ));
                        }
                    }
                    Some(x)
                }
                Some(x) => {
                    diags.push(Diagnostic::new(
                        Code::BadInputDecl,
                        path,
                        format!("input `{name}`: `derive = \"{d}\"` is for field inputs of {} kinds", x.requires().0.name()),
                    ));
                    continue;
                }
                None => {
                    let known: Vec<&str> = Derivation::ALL.iter().map(|x| x.name()).collect();
                    diags.push(Diagnostic::new(
                        Code::BadInputDecl,
                        path,
                        format!("input `{name}`: unknown derivation `{d}` (known: {})", known.join(", ")),
                    ));
                    continue;
                }
            },
        };
        inputs.push(PortSpec { name, ty, multi: false, required: !ri.optional, extra: true, handle: ri.handle, derive, doc: ri.doc });
    }
    match (stage, raw.output.as_deref()) {
        (Stage::Control, Some(o)) => match PortType::parse(o).and_then(|t| t.control_struct().map(|s| (t, s))) {
            Some((t, (_, fields))) => {
                for (f, ty) in fields {
                    if !params.iter().any(|p| p.name == *f && p.ty.wgsl() == Some(*ty)) {
                        diags.push(Diagnostic::new(
                            Code::BadControlOutput,
                            path,
                            format!("a control node providing `{o}` needs a `{ty}` parameter `{f}`"),
                        ));
                    }
                }
                output = Some(t);
            }
            None => {
                diags.push(Diagnostic::new(Code::BadControlOutput, path, format!("a control node provides `plane` or `point`, not `{o}`")))
            }
        },
        (Stage::Control, None) => {
            diags.push(Diagnostic::new(Code::BadControlOutput, path, "a control node needs `output = \"plane\"` or `\"point\"`"))
        }
        (_, Some(_)) => diags.push(Diagnostic::new(
            Code::BadControlOutput,
            path,
            "only control nodes declare `output`; other stages' outputs are fixed",
        )),
        (_, None) => {}
    }
    match (stage, &raw.grid) {
        (Stage::Pass, Some(gname)) => {
            if !inputs.iter().any(|p| &p.name == gname && p.ty == PortType::Field) {
                diags.push(Diagnostic::new(
                    Code::BadPassGrid,
                    path,
                    format!("`grid = \"{gname}\"` must name one of this kind's field inputs"),
                ));
            }
        }
        (Stage::Pass, None) => diags.push(Diagnostic::new(
            Code::BadPassGrid,
            path,
            "a pass kind needs `grid = \"<input>\"`: the field input whose grid its volume takes",
        )),
        (_, Some(_)) => diags.push(Diagnostic::new(Code::BadPassGrid, path, "only pass kinds declare a `grid`")),
        (_, None) => {}
    }
    let arity = match (raw.arity, stage) {
        (None, _) => None,
        (Some([lo, hi]), Stage::Combine) if lo >= 1 && lo <= hi => Some((lo, hi)),
        (Some(_), Stage::Combine) => {
            diags.push(Diagnostic::new(Code::BadArityDecl, path, "arity must be [min, max] with 1 <= min <= max"));
            None
        }
        (Some(_), _) => {
            diags.push(Diagnostic::new(Code::BadArityDecl, path, "only combine kinds declare an arity"));
            None
        }
    };
    if !diags.is_empty() {
        return Err(diags);
    }
    let has_clip_range = stage == Stage::Clip && super::contract::declared_names(&body).contains("clip_range");
    let has_focal = stage == Stage::Ray && super::contract::declared_names(&body).contains("ray_focal");
    let has_pass = stage == Stage::Interval && super::contract::declared_names(&body).contains("pre_pass");
    let has_object = stage == Stage::Classify && super::contract::declared_names(&body).contains("classify_object");
    Ok(NodeKind {
        input_handle,
        has_object,
        has_clip_range,
        has_focal,
        has_pass,
        grid: raw.grid,
        arity,
        name: raw.kind,
        stage,
        doc: raw.doc,
        params,
        resources,
        inputs,
        output,
        needs_gradient,
        body,
        manifest_path: path.to_path_buf(),
        body_path,
    })
}

pub(crate) fn is_ident(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        && s != "_"
}
