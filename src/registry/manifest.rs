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
//!
//! Empty-space skipping (`crate::encoding::skip`) asks two things of kinds:
//!
//! ```toml
//! [empty_space]                         # classify kinds: when a sample is transparent
//! window = ["window_center", "window_width"]   # the table's x spans this window of values
//! tables = [{ table = "lut", opacity = "opacity" }]   # lut1d/lut2d resources, and the param scaling their alpha
//! transparent_noop = true               # shade, modulate, combine, composite kinds: a transparent
//!                                       # sample leaves the result as it was (skipping may jump it)
//! ```
//!
//! A plan skips only where the classify of every chain declares
//! `[empty_space]` and every other stage on the way to the pixel is a
//! `transparent_noop`; a kind that says neither is never skipped over.

use super::contract::Stage;
use super::params::{ParamSpec, ParamType, ResourceSpec, ResourceType};
use super::ports::{Derivation, PortSpec, PortType};
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::value::Value;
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
    /// A classify kind whose opacity is a table of the windowed value (scaled
    /// by an opacity parameter): the ray caster may skip a brick whose value
    /// range every listed table is transparent over (`[empty_space]`).
    pub empty_space: Option<EmptySpace>,
    /// Shade and modulate kinds: a transparent colour stays transparent;
    /// combine kinds: transparent inputs combine to a transparent colour;
    /// composite kinds: a transparent sample changes nothing. Empty-space
    /// skipping needs it of every such node on the way to the pixel.
    pub transparent_noop: bool,
    /// WGSL source of the body (empty for the `volume` source, whose sampling
    /// code is generated).
    pub body: String,
    pub manifest_path: PathBuf,
    pub body_path: PathBuf,
}

/// What `[empty_space]` declares: the sample's windowed value
/// x = window01(value, centre, width) picks texels of each table, and its
/// opacity is the table's alpha there times the opacity parameter (1 without
/// one). Where every table has zero alpha over a value range, every sample
/// in that range is transparent.
#[derive(Debug, Clone, PartialEq)]
pub struct EmptySpace {
    /// The window's centre and width parameters.
    pub window: (String, String),
    /// (LUT resource, opacity parameter).
    pub tables: Vec<(String, Option<String>)>,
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
    /// Classify kinds: how a value range tells that every sample is transparent.
    empty_space: Option<RawEmptySpace>,
    /// Shade, modulate, combine and composite kinds: a transparent sample
    /// passes through unchanged (see `NodeKind::transparent_noop`).
    #[serde(default)]
    transparent_noop: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEmptySpace {
    window: [String; 2],
    tables: Vec<RawEmptyTable>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEmptyTable {
    table: String,
    opacity: Option<String>,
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
        if matches!(ty, ParamType::I32 | ParamType::U32) && rp.range.is_none() {
            // Bodies may loop over an integer parameter: its bound is the range.
            diags.push(Diagnostic::new(
                Code::BadParamDecl,
                path,
                format!("parameter `{name}`: integer parameters declare a `range` (a body may loop over them)"),
            ));
            continue;
        }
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
        (Some([lo, hi]), Stage::Combine) if lo >= 1 && lo <= hi && hi <= crate::limits::MAX_COMBINE_INPUTS => Some((lo, hi)),
        (Some(_), Stage::Combine) => {
            let max = crate::limits::MAX_COMBINE_INPUTS;
            diags.push(Diagnostic::new(Code::BadArityDecl, path, format!("arity must be [min, max] with 1 <= min <= max <= {max}")));
            None
        }
        (Some(_), _) => {
            diags.push(Diagnostic::new(Code::BadArityDecl, path, "only combine kinds declare an arity"));
            None
        }
    };
    let empty_space = match raw.empty_space {
        None => None,
        Some(_) if stage != Stage::Classify => {
            diags.push(Diagnostic::new(Code::BadSkipDecl, path, "only classify kinds declare `[empty_space]`"));
            None
        }
        Some(es) => {
            let f32_param = |name: &str| params.iter().any(|p| p.name == name && p.ty == ParamType::F32);
            for w in &es.window {
                if !f32_param(w) {
                    diags.push(Diagnostic::new(Code::BadSkipDecl, path, format!("`[empty_space]` window `{w}` is not an f32 parameter")));
                }
            }
            if es.tables.is_empty() {
                diags.push(Diagnostic::new(Code::BadSkipDecl, path, "`[empty_space]` lists no tables"));
            }
            for t in &es.tables {
                if !resources.iter().any(|r| r.name == t.table && matches!(r.ty, ResourceType::Lut1d | ResourceType::Lut2d)) {
                    diags.push(Diagnostic::new(
                        Code::BadSkipDecl,
                        path,
                        format!("`[empty_space]` table `{}` is not a lut1d or lut2d resource", t.table),
                    ));
                }
                if let Some(o) = &t.opacity
                    && !f32_param(o)
                {
                    diags.push(Diagnostic::new(Code::BadSkipDecl, path, format!("`[empty_space]` opacity `{o}` is not an f32 parameter")));
                }
            }
            let [c, w] = es.window;
            Some(EmptySpace { window: (c, w), tables: es.tables.into_iter().map(|t| (t.table, t.opacity)).collect() })
        }
    };
    if raw.transparent_noop && !matches!(stage, Stage::Shade | Stage::Modulate | Stage::Combine | Stage::Composite) {
        diags.push(Diagnostic::new(
            Code::BadSkipDecl,
            path,
            "only shade, modulate, combine and composite kinds declare `transparent_noop`",
        ));
    }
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
        empty_space,
        transparent_noop: raw.transparent_noop,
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
