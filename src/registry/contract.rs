//! Stage contracts: the fixed WGSL signature each stage's body must define,
//! the prelude every body sees, and the namespacing that turns a kind's body
//! into one instance's code (`classify` → `n12_classify`).
//!
//! | stage | the body defines |
//! |---|---|
//! | transform | `fn transform(p: Params) -> mat4x4f` — registration matrix, world ← file world |
//! | clip | `fn clip(pos: vec3f, p: Params) -> Clip` |
//! | classify | `fn classify(s: Sample, p: Params) -> vec4f` — straight RGBA |
//! | shade | `fn shade(c: vec4f, s: Sample, view_dir: vec3f, p: Params) -> vec4f` |
//! | modulate | `fn modulate(c: vec4f, s: Sample, p: Params) -> vec4f` |
//! | combine | `fn combine(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f` (N = number of inputs) |
//! | composite | `struct State`, `fn composite_init(p: Params) -> State`, `fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool` (false stops the ray), `fn composite_finish(st: State, p: Params) -> vec4f` (premultiplied RGBA) |
//! | ray | `fn ray(pixel: vec2f, p: Params) -> Ray`; optionally `fn ray_focal(ray: Ray, ivs: Intervals, p: Params) -> vec4f` for rays marked `focal` |
//! | interval | `fn interval(ray: Ray, ivs: Intervals, p: Params) -> Intervals` — restricts the ray's sampling intervals |
//! | section | `fn section_t(ray: Ray, p: Params) -> f32` (where the ray meets the surface; < 0 misses) and `fn section(ray: Ray, t: f32, p: Params) -> vec4f` (its straight RGBA) |
//! | pass | `fn pass_depth(ray: Ray, ivs: Intervals, p: Params) -> f32` — per pixel of the node's own capture view, the ray parameter (mm) of the first sample it keeps (`T_FAR`: none); the compiler voxelizes those depths into a volume (see [`crate::mask`]) |
//!
//! Extra inputs a manifest declares arrive after `p`, in name order: a field
//! as the chain's `Sample` at the point (per-sample stages) or as a
//! `FieldRef` the body samples itself with `field_value` (interval, ray and
//! section and pass stages); a plane or point from a control node; for interval kinds,
//! another interval node's `Intervals` (evaluated on the same incoming `ivs`).
//!
//! `Params` is the struct the compiler declares from the kind's uniform
//! parameters (bool and enum arrive as `u32`, a `lut1d` resource as its atlas
//! row `u32`). Types such as `Sample`, `Clip`, `Ray`, `Intervals` and helpers
//! such as `lut_lookup` come from the prelude (`src/wgsl/prelude.wgsl`).
//! The `volume` stage has no body: its sampling code is generated per volume.

use super::manifest::{NodeKind, is_ident};
use super::ports::{PortSpec, PortType};
use crate::diag::{Code, Diagnostic, Diagnostics, line_col};
use std::collections::BTreeSet;

/// The fixed prelude (types and helpers) every body may use. A compiled
/// shader holds the items of it that its code reaches
/// (`crate::compile::prelude`); a body's contract check sees all of it.
pub const PRELUDE: &str = include_str!("../wgsl/prelude.wgsl");

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    Volume,
    Transform,
    Clip,
    Classify,
    Shade,
    Modulate,
    Combine,
    Composite,
    Ray,
    Interval,
    /// An opaque surface embedded in the volume (a section of raw data).
    Section,
    /// Shared parameters (a master plane, a focus point) other nodes read
    /// through an edge; no body.
    Control,
    /// A volume computed on the GPU before the frame, from a view of the
    /// node's own (a view-independent skull mask): its output is a field.
    Pass,
}

impl Stage {
    pub const ALL: [Stage; 13] = [
        Stage::Volume,
        Stage::Transform,
        Stage::Clip,
        Stage::Classify,
        Stage::Shade,
        Stage::Modulate,
        Stage::Combine,
        Stage::Composite,
        Stage::Ray,
        Stage::Interval,
        Stage::Section,
        Stage::Control,
        Stage::Pass,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Volume => "volume",
            Stage::Transform => "transform",
            Stage::Clip => "clip",
            Stage::Classify => "classify",
            Stage::Shade => "shade",
            Stage::Modulate => "modulate",
            Stage::Combine => "combine",
            Stage::Composite => "composite",
            Stage::Ray => "ray",
            Stage::Interval => "interval",
            Stage::Section => "section",
            Stage::Control => "control",
            Stage::Pass => "pass",
        }
    }

    pub fn parse(s: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|st| st.name() == s)
    }

    /// Input ports and output type, fixed per stage.
    pub fn ports(self) -> (Vec<PortSpec>, Option<PortType>) {
        let port = |name: &str, ty, multi, required| PortSpec {
            name: name.into(),
            ty,
            multi,
            required,
            extra: false,
            handle: false,
            derive: None,
            doc: String::new(),
        };
        match self {
            Stage::Volume => (vec![], Some(PortType::Field)),
            Stage::Transform | Stage::Clip => (vec![port("in", PortType::Field, false, true)], Some(PortType::Field)),
            Stage::Classify => (vec![port("in", PortType::Field, false, true)], Some(PortType::Rgba)),
            Stage::Shade | Stage::Modulate => (vec![port("in", PortType::Rgba, false, true)], Some(PortType::Rgba)),
            Stage::Combine => (vec![port("in", PortType::Rgba, true, true)], Some(PortType::Rgba)),
            Stage::Composite => (
                vec![
                    port("in", PortType::Rgba, false, true),
                    port("ray", PortType::Ray, false, false),
                    port("intervals", PortType::Intervals, true, false),
                    port("sections", PortType::Section, true, false),
                ],
                None,
            ),
            Stage::Ray => (vec![], Some(PortType::Ray)),
            // `apply_to` names the volumes the cut applies to; none means all.
            Stage::Interval => (vec![port("apply_to", PortType::Field, true, false)], Some(PortType::Intervals)),
            Stage::Section => (vec![], Some(PortType::Section)),
            // A control node's output type comes from its manifest.
            Stage::Control => (vec![], None),
            // A pass's inputs are its manifest's (the volumes it reads).
            Stage::Pass => (vec![], Some(PortType::Field)),
        }
    }

    /// The functions a body of this stage must define, in call order.
    pub fn entry_points(self) -> &'static [&'static str] {
        match self {
            Stage::Volume | Stage::Control => &[],
            Stage::Transform => &["transform"],
            Stage::Clip => &["clip"],
            Stage::Classify => &["classify"],
            Stage::Shade => &["shade"],
            Stage::Modulate => &["modulate"],
            Stage::Combine => &["combine"],
            Stage::Composite => &["composite_init", "composite", "composite_finish"],
            Stage::Ray => &["ray"],
            Stage::Interval => &["interval"],
            Stage::Section => &["section_t", "section"],
            Stage::Pass => &["pass_depth"],
        }
    }

    /// The signature(s) a body must define, as shown in error messages.
    pub fn signature(self) -> &'static str {
        match self {
            Stage::Volume | Stage::Control => "(none: generated)",
            Stage::Transform => "fn transform(p: Params) -> mat4x4f",
            Stage::Clip => "fn clip(pos: vec3f, p: Params) -> Clip",
            Stage::Classify => "fn classify(s: Sample, p: Params) -> vec4f",
            Stage::Shade => "fn shade(c: vec4f, s: Sample, view_dir: vec3f, p: Params) -> vec4f",
            Stage::Modulate => "fn modulate(c: vec4f, s: Sample, p: Params) -> vec4f",
            Stage::Combine => "fn combine(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f",
            Stage::Composite => {
                "struct State; fn composite_init(p: Params) -> State; fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool; fn composite_finish(st: State, p: Params) -> vec4f"
            }
            Stage::Ray => "fn ray(pixel: vec2f, p: Params) -> Ray",
            Stage::Interval => "fn interval(ray: Ray, ivs: Intervals, p: Params) -> Intervals",
            Stage::Section => "fn section_t(ray: Ray, p: Params) -> f32; fn section(ray: Ray, t: f32, p: Params) -> vec4f",
            Stage::Pass => "fn pass_depth(ray: Ray, ivs: Intervals, p: Params) -> f32",
        }
    }

    /// Names the compiler provides to a body of this stage and namespaces
    /// with the body's own (`Params`, and `N` for combine, `State` for composite).
    fn provided_names(self) -> &'static [&'static str] {
        match self {
            Stage::Combine => &["Params", "N"],
            _ => &["Params"],
        }
    }

    /// A WGSL function that calls the body the way the compiled shader will;
    /// naga validating it proves the body matches the contract.
    fn contract_call(self) -> &'static str {
        match self {
            Stage::Volume | Stage::Control => "",
            Stage::Transform => "fn vg_contract(p: Params) -> mat4x4f { return transform(p); }",
            Stage::Clip => "fn vg_contract(pos: vec3f, p: Params) -> Clip { return clip(pos, p); }",
            Stage::Classify => "fn vg_contract(s: Sample, p: Params) -> vec4f { return classify(s, p); }",
            Stage::Shade => "fn vg_contract(c: vec4f, s: Sample, v: vec3f, p: Params) -> vec4f { return shade(c, s, v, p); }",
            Stage::Modulate => "fn vg_contract(c: vec4f, s: Sample, p: Params) -> vec4f { return modulate(c, s, p); }",
            Stage::Combine => {
                "fn vg_contract(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f { return combine(cs, ss, p); }"
            }
            Stage::Composite => {
                "fn vg_contract(c: vec4f, ctx: SampleCtx, p: Params) -> vec4f { var st: State = composite_init(p); let go: bool = composite(&st, c, ctx, p); return composite_finish(st, p); }"
            }
            Stage::Ray => "fn vg_contract(pixel: vec2f, p: Params) -> Ray { return ray(pixel, p); }",
            Stage::Interval => "fn vg_contract(r: Ray, ivs: Intervals, p: Params) -> Intervals { return interval(r, ivs, p); }",
            // `section_t` is geometry only: extra inputs go to `section`.
            Stage::Section => {
                "fn vg_contract(r: Ray, t: f32, p: Params) -> vec4f { return section(r, t, p); }\nfn vg_contract_t(r: Ray, q: Params) -> f32 { return section_t(r, q); }"
            }
            Stage::Pass => "fn vg_contract(r: Ray, ivs: Intervals, p: Params) -> f32 { return pass_depth(r, ivs, p); }",
        }
    }
}

/// The functions through which a body reads its `objects` table straight
/// from the uniform (`uniform` is the node's member of it, e.g. `params.n7`);
/// a dynamic index into the by-value `p` would copy the whole table.
pub fn object_accessors(uniform: &str, param: &str, record: &str, component: &str) -> String {
    format!(
        "fn {record}(o: u32) -> ObjectRecord {{ return {uniform}.{param}.objects[min(o, MAX_OBJECTS - 1u)]; }}\n\
         fn {component}(i: u32) -> ComponentRecord {{ return {uniform}.{param}.components[min(i, MAX_COMPONENTS - 1u)]; }}\n"
    )
}

/// The declaration of a kind's `Params` struct under `struct_name`.
pub fn params_struct(kind: &NodeKind, struct_name: &str) -> String {
    let mut s = format!("struct {struct_name} {{\n");
    let mut any = false;
    for p in kind.uniform_params() {
        s.push_str(&format!("    {}: {},\n", p.name, p.ty.wgsl().unwrap_or("u32")));
        any = true;
    }
    for r in &kind.resources {
        s.push_str(&format!("    {}: u32,\n", r.name));
        any = true;
    }
    if !any {
        // WGSL has no empty structs.
        s.push_str("    unused: u32,\n");
    }
    s.push_str("}\n");
    s
}

/// Precomputed-gradient texture bindings for these volume slots (group 2).
pub fn gradient_globals(slots: &[usize]) -> String {
    slots.iter().map(|k| format!("@group(2) @binding({k}) var grad{k}: texture_3d<f32>;\n")).collect()
}

/// The module-scope bindings every shader (and every contract check) has.
pub fn globals(volume_slots: usize) -> String {
    globals_for(&(0..volume_slots).collect::<Vec<_>>())
}

/// Edge of a skipping brick, in voxels: the grid the CPU side
/// (`crate::encoding::skip`) builds and `empty_until` walks.
pub const SKIP_BRICK: usize = 4;

/// The empty-space skipping grid and its lookup, for shaders whose plan
/// skips (see `crate::encoding::skip` for the data and what it guarantees).
pub fn skip_globals() -> String {
    let brick = SKIP_BRICK;
    let inv = 1.0 / SKIP_BRICK as f32;
    format!(
        r#"@group(0) @binding(3) var<storage, read> skip_grid: array<u32>;

// Up to which t the samples of chain `c` (ray o + t·d in its voxel space,
// `box` its entry and exit of the chain's box of `dims` voxels) are all
// transparent, from the sample at t; t itself when that sample may be visible.
fn empty_until(c: u32, o: vec3f, d: vec3f, t: f32, box: vec2f, dims: vec3f) -> f32 {{
    if (t < box.x) {{ return box.x; }}
    if (t > box.y) {{ return T_FAR; }}
    let v = o + t * d;
    if (any(v < vec3f(-0.5)) || any(v > dims - vec3f(0.5))) {{ return t; }}
    let bricks = (vec3u(dims) + vec3u({brick}u - 1u)) / {brick}u;
    let b = min(vec3u(max(floor(v * {inv:?}), vec3f(0.0))), bricks - vec3u(1u));
    let i = b.x + bricks.x * (b.y + bricks.y * b.z);
    let dist = (skip_grid[skip_grid[c] + i / 4u] >> (8u * (i % 4u))) & 255u;
    if (dist == 0u) {{ return t; }}
    // Every brick within dist − 1 of b is empty: the ray may cross that cube.
    let r = f32(dist - 1u);
    let lo = (vec3f(b) - vec3f(r)) * {brick}.0;
    let hi = (vec3f(b) + vec3f(r + 1.0)) * {brick}.0;
    let exit = select(vec3f(T_FAR), max((lo - o) / d, (hi - o) / d), abs(d) > vec3f(1e-20));
    return min(exit.x, min(exit.y, exit.z));
}}
"#
    )
}

/// [`globals`] declaring only the volume slots `slots` (a pass module must
/// not see the volume it writes as a sampled texture).
pub fn globals_for(slots: &[usize]) -> String {
    texture_globals_for(slots) + &field_fetch_fn(slots)
}

/// The frame, LUT atlas and volume texture bindings of these slots.
pub fn texture_globals_for(slots: &[usize]) -> String {
    let mut s = String::from(
        "@group(0) @binding(0) var<uniform> frame: Frame;\n\
         @group(0) @binding(2) var lut_atlas: texture_2d<f32>;\n",
    );
    for k in slots {
        s.push_str(&format!("@group(1) @binding({k}) var vol{k}: texture_3d<f32>;\n"));
    }
    s
}

/// `expr` (a value read from slot `k`'s texture) as a real value: the
/// slot's texel decode, `VolumeInfo.range.zw` (see `encoding::texels`).
pub fn decoded(expr: &str, k: usize) -> String {
    format!("{expr} * frame.volumes[{k}].range.z + frame.volumes[{k}].range.w")
}

/// `field_fetch`, which the prelude's field helpers call: per-ray stages
/// read volumes through a slot number, and WGSL cannot index an array of 3D
/// textures, so the slot picks its texture here, and its texel decode
/// (`VolumeInfo.range.zw`) makes the texel a real value.
pub fn field_fetch_fn(slots: &[usize]) -> String {
    let mut s = String::from("fn field_fetch(slot: u32, v: vec3f, nearest: bool) -> f32 {\n    switch slot {\n");
    for k in slots {
        s.push_str(&format!(
            "        case {k}u: {{ if (nearest) {{ return {}; }} return {}; }}\n",
            decoded(&format!("voxel_nearest(vol{k}, v)"), *k),
            decoded(&format!("voxel_trilinear(vol{k}, v)"), *k)
        ));
    }
    s.push_str("        default: { return 0.0; }\n    }\n}\n");
    s
}

/// Checks a kind's body against its stage contract with naga.
/// The stage signature with the kind's extra inputs appended, for messages.
pub fn kind_signature(kind: &NodeKind) -> String {
    let base = kind.stage.signature();
    let mut extras: Vec<String> = kind.extra_inputs().map(|i| format!("{}: {}", i.name, i.arg_type(kind.stage).unwrap_or("?"))).collect();
    if kind.input_handle {
        extras.push("input: FieldRef".into());
    }
    if extras.is_empty() {
        return base.to_string();
    }
    // A composite's extras go to `composite`, after the sample context.
    let anchor = if kind.stage == Stage::Composite { "ctx: SampleCtx, p: Params)" } else { "p: Params)" };
    match base.find(anchor) {
        Some(at) => format!("{}{}, {}){}", &base[..at], &anchor[..anchor.len() - 1], extras.join(", "), &base[at + anchor.len()..]),
        None => base.to_string(),
    }
}

/// The contract check call with the kind's extra inputs added after `p`.
fn contract_call_for(kind: &NodeKind) -> String {
    let call = kind.stage.contract_call().to_string();
    let extras: Vec<&crate::registry::PortSpec> = kind.extra_inputs().collect();
    if kind.stage == Stage::Ray {
        // A ray kind's extra inputs go to `ray_focal`, which renders focal rays.
        if !kind.has_focal {
            return call;
        }
        let params: String = extras.iter().map(|i| format!(", x_{}: {}", i.name, i.arg_type(kind.stage).unwrap_or("f32"))).collect();
        let args: String = extras.iter().map(|i| format!(", x_{}", i.name)).collect();
        return format!(
            "{call}\nfn vg_contract_focal(r: Ray, ivs: Intervals, p: Params{params}) -> vec4f {{ return ray_focal(r, ivs, p{args}); }}"
        );
    }
    if extras.is_empty() && !kind.has_pass && !kind.input_handle && !kind.has_object {
        return call;
    }
    let mut params: String = extras.iter().map(|i| format!(", x_{}: {}", i.name, i.arg_type(kind.stage).unwrap_or("f32"))).collect();
    let mut args: String = extras.iter().map(|i| format!(", x_{}", i.name)).collect();
    if kind.input_handle {
        params.push_str(", vg_input: FieldRef");
        args.push_str(", vg_input");
    }
    let object_call =
        format!("\nfn vg_contract_object(s: Sample, p: Params{params}) -> ObjectHit {{ return classify_object(s, p{args}); }}");
    let pass_call =
        format!("\nfn vg_contract_pass(r: Ray, ivs: Intervals, p: Params{params}) -> vec4f {{ return pre_pass(r, ivs, p{args}); }}");
    if kind.has_pass {
        params.push_str(", vg_pass: texture_2d<f32>");
        args.push_str(", vg_pass");
    }
    // Declared parameters end with `p: Params)`; the call ends with `p)`.
    let call = call.replacen("p: Params)", &format!("p: Params{params})"), 1).replacen(", p)", &format!(", p{args})"), 1);
    let call = if kind.has_object { call + &object_call } else { call };
    if kind.has_pass { call + &pass_call } else { call }
}

pub fn check_body(kind: &NodeKind) -> Result<(), Diagnostics> {
    if matches!(kind.stage, Stage::Volume | Stage::Control) {
        return Ok(());
    }
    let file = &kind.body_path;
    let fail = |msg: String, span: Option<std::ops::Range<usize>>| {
        Diagnostics(vec![Diagnostic::new(Code::ContractMismatch, file, msg).at(span, "here").note(format!(
            "the {} contract is `{}`",
            kind.stage.name(),
            kind.stage.signature()
        ))])
    };
    let names = declared_names(&kind.body);
    if let Some(bad) = names.iter().find(|n| reserved(n)) {
        return Err(fail(format!("body of `{}` declares `{bad}`: names starting `vg_` or `n<digits>_` are reserved", kind.name), None));
    }
    for p in kind.stage.provided_names() {
        if names.contains(*p) {
            return Err(fail(format!("body of `{}` declares `{p}`, which the compiler provides", kind.name), None));
        }
    }
    for entry in kind.stage.entry_points() {
        if !names.contains(*entry) {
            return Err(fail(format!("body of `{}` does not define `{entry}`", kind.name), None));
        }
    }
    if kind.body.contains("@group") || kind.body.contains("@binding") {
        return Err(fail(format!("body of `{}` declares a binding: resources are declared in the manifest", kind.name), None));
    }
    let mut head = format!("const NV: u32 = 1u;\n{}{PRELUDE}\n", globals(1));
    head.push_str(&params_struct(kind, "Params"));
    if let Some(obj) = kind.objects_param() {
        // What the compiler provides per instance (see `object_accessors`).
        head.push_str("@group(0) @binding(1) var<uniform> vg_params: Params;\n");
        head.push_str(&object_accessors("vg_params", &obj.name, "object_record", "object_component"));
    }
    if kind.stage == Stage::Combine {
        head.push_str("const N: u32 = 2u;\n");
    }
    let body_start = head.len();
    let mut calls = contract_call_for(kind);
    if kind.has_clip_range {
        if kind.extra_inputs().any(|i| i.ty == crate::registry::PortType::Field) {
            return Err(fail(
                format!("body of `{}` defines clip_range, which a clip with field inputs cannot (they exist per sample)", kind.name),
                None,
            ));
        }
        let params: String = kind.extra_inputs().map(|i| format!(", x_{}: {}", i.name, i.arg_type(kind.stage).unwrap_or("f32"))).collect();
        let args: String = kind.extra_inputs().map(|i| format!(", x_{}", i.name)).collect();
        calls.push_str(&format!("\nfn vg_contract_range(r: Ray, p: Params{params}) -> vec2f {{ return clip_range(r, p{args}); }}"));
    }
    let source = format!("{head}{}\n{}\n", kind.body, calls);
    let to_body = |span: std::ops::Range<usize>| -> Option<std::ops::Range<usize>> {
        (span.start >= body_start && span.end <= body_start + kind.body.len()).then(|| span.start - body_start..span.end - body_start)
    };
    let module = naga::front::wgsl::parse_str(&source).map_err(|e| {
        let span = e.labels().next().and_then(|(s, _)| s.to_range()).and_then(to_body);
        fail(format!("body of `{}` does not parse: {}", kind.name, e.message()), span)
    })?;
    for entry in kind.stage.entry_points() {
        if !module.functions.iter().any(|(_, f)| f.name.as_deref() == Some(*entry)) {
            return Err(fail(format!("body of `{}` does not define `{entry}`", kind.name), None));
        }
    }
    let mut validator = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty());
    validator.validate(&module).map_err(|e| {
        let span = e.spans().filter_map(|(s, _)| s.to_range().and_then(to_body)).min_by_key(|r| r.len());
        let mut msg = format!("body of `{}` does not match its contract: {}", kind.name, error_chain(e.as_inner()));
        if let Some(s) = &span {
            let (l, c) = line_col(&kind.body, s.start);
            msg.push_str(&format!(" (body line {l}, column {c})"));
        }
        fail(msg, span)
    })?;
    Ok(())
}

/// An error and its sources, on one line.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(inner) = src {
        s.push_str(": ");
        s.push_str(&inner.to_string());
        src = inner.source();
    }
    s
}

fn reserved(name: &str) -> bool {
    name.starts_with("vg_")
        || (name.starts_with('n') && {
            let digits: String = name[1..].chars().take_while(|c| c.is_ascii_digit()).collect();
            !digits.is_empty() && name[1 + digits.len()..].starts_with('_')
        })
}

/// A WGSL token as far as renaming cares: identifiers, and everything else.
#[derive(Debug, PartialEq)]
pub enum Token<'a> {
    Ident(&'a str),
    Comment(&'a str),
    Other(&'a str),
}

/// Splits WGSL into identifiers and other text (comments, numbers,
/// punctuation and whitespace are `Other`), so renaming never touches a
/// comment or a number such as `1e5`. The tokens are consecutive slices
/// of `src` and cover all of it.
/// Whether `src` names identifier `name` (as a whole token, outside comments).
pub fn names_ident(src: &str, name: &str) -> bool {
    tokens(src).iter().any(|t| matches!(t, Token::Ident(n) if *n == name))
}

pub fn tokens(src: &str) -> Vec<Token<'_>> {
    let bytes = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let mut other_start = 0;
    while i < bytes.len() {
        let c = bytes[i];
        if c == b'/' && matches!(bytes.get(i + 1), Some(b'/' | b'*')) {
            if other_start < i {
                out.push(Token::Other(&src[other_start..i]));
            }
            let start = i;
            skip_comment(bytes, &mut i);
            out.push(Token::Comment(&src[start..i]));
            other_start = i;
        } else if c.is_ascii_digit() {
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_' || bytes[i] == b'.') {
                // an exponent sign belongs to the number
                if (bytes[i] == b'e' || bytes[i] == b'E') && matches!(bytes.get(i + 1), Some(b'+' | b'-')) {
                    i += 1;
                }
                i += 1;
            }
        } else if c.is_ascii_alphabetic() || c == b'_' {
            if other_start < i {
                out.push(Token::Other(&src[other_start..i]));
            }
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            out.push(Token::Ident(&src[start..i]));
            other_start = i;
        } else {
            i += 1;
        }
    }
    if other_start < bytes.len() {
        out.push(Token::Other(&src[other_start..]));
    }
    out
}

fn skip_comment(bytes: &[u8], i: &mut usize) {
    if bytes.get(*i + 1) == Some(&b'/') {
        while *i < bytes.len() && bytes[*i] != b'\n' {
            *i += 1;
        }
        return;
    }
    // Block comments nest in WGSL.
    let mut depth = 0usize;
    while *i < bytes.len() {
        if bytes[*i] == b'/' && bytes.get(*i + 1) == Some(&b'*') {
            depth += 1;
            *i += 2;
        } else if bytes[*i] == b'*' && bytes.get(*i + 1) == Some(&b'/') {
            depth -= 1;
            *i += 2;
            if depth == 0 {
                return;
            }
        } else {
            *i += 1;
        }
    }
}

/// Names a body declares at module scope (`fn`, `struct`, `const`, `alias`,
/// `var`, `override`).
pub fn declared_names(body: &str) -> BTreeSet<String> {
    let toks = tokens(body);
    let mut names = BTreeSet::new();
    let mut depth = 0i32;
    for (i, t) in toks.iter().enumerate() {
        match t {
            Token::Other(text) => {
                depth += text.matches('{').count() as i32 - text.matches('}').count() as i32;
            }
            Token::Ident(kw) if depth == 0 && matches!(*kw, "fn" | "struct" | "const" | "alias" | "override") => {
                if let Some(Token::Ident(name)) = toks[i + 1..].iter().find(|t| matches!(t, Token::Ident(_))) {
                    names.insert(name.to_string());
                }
            }
            Token::Ident("var") if depth == 0 => {
                // `var<private> name` or `var name`
                if let Some(Token::Ident(name)) =
                    toks[i + 1..].iter().find(|t| matches!(t, Token::Ident(n) if *n != "private" && *n != "workgroup"))
                {
                    names.insert(name.to_string());
                }
            }
            _ => {}
        }
    }
    names
}

/// Rewrites a body for node instance `id`: every name it declares and every
/// compiler-provided name gets the reversible prefix `n{id}_`; member
/// accesses (`p.opacity`) and everything else stay as written.
pub fn namespace_body(body: &str, stage: Stage, id: u32) -> String {
    namespace_body_with(body, stage, id, &[])
}

/// [`namespace_body`], with more compiler-provided names (a kind's object accessors).
pub fn namespace_body_with(body: &str, stage: Stage, id: u32, provided: &[&str]) -> String {
    let mut names = declared_names(body);
    names.extend(stage.provided_names().iter().map(|s| s.to_string()));
    names.extend(provided.iter().map(|s| s.to_string()));
    let toks = tokens(body);
    let mut out = String::with_capacity(body.len() + 64);
    for (i, t) in toks.iter().enumerate() {
        match t {
            Token::Other(text) | Token::Comment(text) => out.push_str(text),
            Token::Ident(name) => {
                let member = i > 0 && matches!(&toks[i - 1], Token::Other(prev) if prev.trim_end().ends_with('.'));
                if !member && names.contains(*name) && is_ident(name) {
                    out.push_str(&instance_name(id, name));
                } else {
                    out.push_str(name);
                }
            }
        }
    }
    out
}

/// `n12_classify` for node 12's `classify`; [`parse_instance_name`] reverses it.
pub fn instance_name(id: u32, name: &str) -> String {
    format!("n{id}_{name}")
}

/// Splits `n12_classify` into (12, "classify").
pub fn parse_instance_name(s: &str) -> Option<(u32, &str)> {
    let rest = s.strip_prefix('n')?;
    let (digits, name) = rest.split_once('_')?;
    Some((digits.parse().ok()?, name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renaming_skips_members_comments_and_numbers() {
        let body = "// classify here\nfn helper(x: f32) -> f32 { return x * 1e5; }\nfn classify(s: Sample, p: Params) -> vec4f { let helper2 = p.helper; return vec4f(helper(s.value)); }";
        let out = namespace_body(body, Stage::Classify, 7);
        assert!(out.contains("// classify here"));
        assert!(out.contains("fn n7_helper(x: f32)"));
        assert!(out.contains("fn n7_classify(s: Sample, p: n7_Params)"));
        assert!(out.contains("p.helper;"), "member access must not be renamed: {out}");
        assert!(out.contains("n7_helper(s.value)"));
        assert!(out.contains("1e5"));
        assert_eq!(parse_instance_name("n7_classify"), Some((7, "classify")));
    }

    #[test]
    fn reserved_names() {
        assert!(reserved("n3_x"));
        assert!(reserved("vg_main"));
        assert!(!reserved("normal"));
        assert!(!reserved("n_x"));
    }
}
