//! The graph (case) file: TOML, chosen because its parser reports the span
//! of every value, so each diagnostic can point at its line and column.
//!
//! ```toml
//! [scene]
//! size = [256, 256]                 # output pixels
//! background = [0.0, 0.0, 0.0, 1.0] # straight RGBA
//! step = 0.5                        # sample distance ...
//! step_unit = "voxel"               # ... in "mm" or as a fraction of the smallest voxel
//! opacity_unit = 1.0                # mm over which a TF's opacity is reached
//! light = [0.3, -1.0, 0.6]          # fixed light direction (world)
//! jitter = true                     # per-pixel sample offset (no wood-grain rings); false: a + (k + ½)·step
//! skip = true                       # empty-space skipping (the same image, faster)
//! stereo = "off"                    # or "side-by-side", "anaglyph" (red left, cyan right)
//! eye_separation = 64.0             # mm between the stereo eyes
//! convergence = 600.0               # mm to the zero-parallax plane (optional, else the eye–target distance)
//!
//! [camera]
//! projection = "perspective"        # or "orthographic"
//! eye = [0.0, -600.0, 0.0]          # world mm (RAS)
//! target = [0.0, 0.0, 0.0]
//! up = [0.0, 0.0, 1.0]
//! fov_y = 30.0                      # degrees (perspective)
//! ortho_height = 250.0              # mm (orthographic)
//! ortho_width = 197.0               # mm (orthographic; optional, else from the aspect ratio)
//! near = 1.0                        # mm from the eye to where rays start
//! shift = [0.0, 0.0]                # lens shift, fractions of the half image (optional)
//! navigation = "orbit"              # or "fly": the viewer's W/A/S/D and mouse-look
//! fly_speed = 25.0                  # mm/s (optional, else a tenth of the scene per second)
//!
//! [[node]]
//! id = 1
//! kind = "volume"
//! params = { file = "../data/mni_icbm152_t1.nii.gz", modality = "mr-t1" }
//!
//! [[node]]
//! id = 2
//! kind = "classify.lut1d"
//! inputs = { in = 1 }               # port = source id, or [ids] for ports taking several
//! [node.params]
//! tf = "gray"
//! ```
//!
//! Saving writes the same layout, nodes in id order and keys sorted, so
//! saving is deterministic and load → save → load gives an equal graph.
//! Saves go to a temporary file that is then renamed over the target.

use super::{Camera, Navigation, Node, NodeSpans, Projection, SceneGraph, SettingSpans, StepUnit, Stereo, StereoMode};
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::value::Value;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGraph {
    #[serde(default)]
    scene: BTreeMap<String, Spanned<toml::Value>>,
    #[serde(default)]
    camera: BTreeMap<String, Spanned<toml::Value>>,
    #[serde(default)]
    node: Vec<Spanned<RawNode>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNode {
    id: Spanned<i64>,
    kind: Spanned<String>,
    label: Option<String>,
    #[serde(default)]
    inputs: BTreeMap<String, Spanned<toml::Value>>,
    #[serde(default)]
    params: BTreeMap<String, Spanned<toml::Value>>,
}

/// Reads and parses a graph file. Syntax errors fail here; everything else
/// (unknown kinds, bad values, missing inputs…) is found by `check`.
pub fn load(path: &Path) -> Result<SceneGraph, Diagnostics> {
    let text = read_limited(path).map_err(|d| Diagnostics(vec![d]))?;
    parse(path, &text)
}

/// Parses graph-file text; `path` names it in diagnostics and anchors relative paths.
pub fn parse(path: &Path, text: &str) -> Result<SceneGraph, Diagnostics> {
    let raw: RawGraph = toml::from_str(text).map_err(|e| {
        Diagnostics(vec![
            Diagnostic::new(Code::GraphSyntax, path, format!("invalid graph file: {}", e.message().trim())).at(e.span(), "here"),
        ])
    })?;
    let mut g = SceneGraph::new(path);
    g.source = Some(text.to_string());
    let mut problems = Vec::new();
    let mut spans = SettingSpans::default();
    apply_settings(&mut g, path, &raw.scene, &raw.camera, &mut spans, &mut problems);
    g.setting_spans = spans;

    // Nodes first, then edges, so an input may name a node defined later.
    let mut pending_edges = Vec::new();
    for rn in &raw.node {
        let span = rn.span();
        let rn = rn.get_ref();
        let id = match u32::try_from(*rn.id.get_ref()) {
            Ok(id) => id,
            Err(_) => {
                problems.push(
                    Diagnostic::new(
                        Code::BadNodeId,
                        path,
                        format!("node id {} must be a non-negative integer below 2^32", rn.id.get_ref()),
                    )
                    .at(Some(rn.id.span()), "bad id"),
                );
                continue;
            }
        };
        let mut params = BTreeMap::new();
        let mut node_spans = NodeSpans { node: Some(span.clone()), kind: Some(rn.kind.span()), ..Default::default() };
        for (name, v) in &rn.params {
            node_spans.params.insert(name.clone(), v.span());
            if let Some(items) = item_spans(text, v.span()) {
                node_spans.items.insert(name.clone(), items);
            }
            match Value::from_toml(v.get_ref()) {
                Ok(val) => {
                    params.insert(name.clone(), val);
                }
                Err(e) => problems.push(
                    Diagnostic::new(Code::BadParamValue, path, format!("parameter `{name}`: {e}"))
                        .at(Some(v.span()), "not a parameter value")
                        .node(id),
                ),
            }
        }
        let mut node_edges = Vec::new();
        for (port, v) in &rn.inputs {
            node_spans.inputs.insert(port.clone(), v.span());
            let sources: Option<Vec<i64>> = match v.get_ref() {
                toml::Value::Integer(i) => Some(vec![*i]),
                toml::Value::Array(a) => a.iter().map(|x| x.as_integer()).collect(),
                _ => None,
            };
            match sources {
                Some(s) => {
                    for (slot, src) in s.into_iter().enumerate() {
                        node_edges.push((id, port.clone(), slot as u32, src, v.span()));
                    }
                }
                None => problems.push(
                    Diagnostic::new(Code::MissingNode, path, format!("input `{port}` must be a node id or a list of node ids"))
                        .at(Some(v.span()), "expected node ids")
                        .node(id),
                ),
            }
        }
        let node = Node { id, kind: rn.kind.get_ref().clone(), label: rn.label.clone(), params, spans: node_spans };
        match g.add_node(node) {
            Ok(_) => pending_edges.extend(node_edges),
            Err(dup) => {
                let first = g.node(id).and_then(|n| n.spans.node.clone());
                let mut d = Diagnostic::new(Code::DuplicateNodeId, path, format!("duplicate node id {id}"))
                    .at(Some(rn.id.span()), "this id is already used")
                    .node(dup.id);
                if let (Some(first), Some(src)) = (first, g.source.as_deref()) {
                    let (l, c) = crate::diag::line_col(src, first.start);
                    d = d.note(format!("first defined at line {l}, column {c}"));
                }
                problems.push(d);
            }
        }
    }
    for (to, port, slot, src, span) in pending_edges {
        let ok = u32::try_from(src).ok().filter(|s| g.node(*s).is_some());
        match ok {
            Some(from) => {
                let (a, b) = (g.index(from).expect("checked above"), g.index(to).expect("node was added"));
                g.graph.add_edge(a, b, super::Edge { port, slot });
            }
            None => problems.push(
                Diagnostic::new(Code::MissingNode, path, format!("input `{port}` names node {src}, which does not exist"))
                    .at(Some(span), "no such node")
                    .node(to),
            ),
        }
    }
    g.build_problems = problems;
    Ok(g)
}

/// The spans of the entries of an inline list written at `span` of `text`
/// (toml's own values carry no spans below the parameter).
fn item_spans(text: &str, span: std::ops::Range<usize>) -> Option<Vec<std::ops::Range<usize>>> {
    let sub = text.get(span.clone())?;
    if !sub.trim_start().starts_with('[') {
        return None;
    }
    let parsed = toml::de::DeValue::parse(sub).ok()?;
    match parsed.get_ref() {
        toml::de::DeValue::Array(items) => Some(items.iter().map(|it| it.span().start + span.start..it.span().end + span.start).collect()),
        _ => None,
    }
}

fn apply_settings(
    g: &mut SceneGraph,
    path: &Path,
    scene: &BTreeMap<String, Spanned<toml::Value>>,
    camera: &BTreeMap<String, Spanned<toml::Value>>,
    spans: &mut SettingSpans,
    problems: &mut Vec<Diagnostic>,
) {
    for (table, map) in [("scene", scene), ("camera", camera)] {
        for (key, v) in map {
            let name = format!("{table}.{key}");
            spans.0.insert(name.clone(), v.span());
            let result = Value::from_toml(v.get_ref()).and_then(|val| set_setting(g, &name, &val));
            if let Err(e) = result {
                problems.push(Diagnostic::new(Code::BadSetting, path, format!("`{name}`: {e}")).at(Some(v.span()), "bad setting"));
            }
        }
    }
}

/// `x` as the f32 a setting holds, when it is finite there too (1e99 is a
/// finite f64 but an infinite f32, which a save would write as `inf`).
fn finite_f32(x: f64) -> Option<f32> {
    let y = x as f32;
    y.is_finite().then_some(y)
}

fn floats<const N: usize>(v: &Value) -> Result<[f32; N], String> {
    match v.as_f64_list() {
        Some(l) if l.len() == N && l.iter().all(|x| finite_f32(*x).is_some()) => Ok(std::array::from_fn(|i| l[i] as f32)),
        _ => Err(format!("expected a list of {N} finite numbers (within ±3.4e38), found {v}")),
    }
}

fn boolean(v: &Value) -> Result<bool, String> {
    match v {
        Value::Bool(b) => Ok(*b),
        _ => Err(format!("expected true or false, found {v}")),
    }
}

fn positive(v: &Value) -> Result<f32, String> {
    match v.as_f64().and_then(finite_f32) {
        Some(x) if x > 0.0 => Ok(x),
        _ => Err(format!("expected a positive number (up to 3.4e38), found {v}")),
    }
}

/// The text of a graph or camera-path file: refused (G001) past
/// [`crate::limits::MAX_GRAPH_FILE_BYTES`] before it is read, or when it
/// cannot be read or is not UTF-8.
pub fn read_limited(path: &Path) -> Result<String, Diagnostic> {
    let max = crate::limits::MAX_GRAPH_FILE_BYTES;
    let fail = |m: String| Diagnostic::new(Code::GraphUnreadable, path, m);
    if let Ok(meta) = std::fs::metadata(path)
        && meta.is_file()
        && meta.len() > max
    {
        return Err(fail(format!("file is {} bytes; graph files are at most {max} bytes (16 MiB)", meta.len())));
    }
    let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read file: {e}")))?;
    String::from_utf8(bytes).map_err(|_| fail("file is not UTF-8 text".into()))
}

/// Sets a scene or camera value by its dotted name (`scene.step`, `camera.eye`).
pub fn set_setting(g: &mut SceneGraph, name: &str, v: &Value) -> Result<(), String> {
    match name {
        "scene.size" => {
            let [w, h] = floats::<2>(v)?;
            let max = crate::limits::MAX_IMAGE_SIDE as f32;
            if !(w >= 1.0 && h >= 1.0 && w <= max && h <= max && w.fract() == 0.0 && h.fract() == 0.0) {
                return Err(format!("size must be two whole numbers between 1 and {max}"));
            }
            g.scene.size = [w as u32, h as u32];
        }
        "scene.background" => {
            let c = floats::<4>(v)?;
            if c.iter().any(|x| !(0.0..=1.0).contains(x)) {
                return Err("background components must lie in [0, 1]".into());
            }
            g.scene.background = c;
        }
        "scene.step" => g.scene.step = positive(v)?,
        "scene.step_unit" => {
            g.scene.step_unit = match v {
                Value::Str(s) if s == "mm" => StepUnit::Mm,
                Value::Str(s) if s == "voxel" => StepUnit::Voxel,
                _ => return Err(format!("expected \"mm\" or \"voxel\", found {v}")),
            }
        }
        "scene.opacity_unit" => g.scene.opacity_unit = positive(v)?,
        "scene.light" => g.scene.light = nonzero(floats::<3>(v)?)?,
        "scene.jitter" => g.scene.jitter = boolean(v)?,
        "scene.skip" => g.scene.skip = boolean(v)?,
        "scene.stereo" => {
            g.scene.stereo.mode = match v {
                Value::Str(s) => StereoMode::ALL.into_iter().find(|m| m.name() == s),
                _ => None,
            }
            .ok_or_else(|| format!("expected \"off\", \"side-by-side\" or \"anaglyph\", found {v}"))?
        }
        "scene.eye_separation" => {
            let s = positive(v)?;
            if s > crate::limits::MAX_EYE_SEPARATION_MM {
                return Err(format!("eye_separation must be at most {} mm", crate::limits::MAX_EYE_SEPARATION_MM));
            }
            g.scene.stereo.eye_separation = s;
        }
        "scene.convergence" => g.scene.stereo.convergence = Some(positive(v)?),
        "camera.projection" => {
            g.camera.projection = match v {
                Value::Str(s) if s == "perspective" => Projection::Perspective,
                Value::Str(s) if s == "orthographic" => Projection::Orthographic,
                _ => return Err(format!("expected \"perspective\" or \"orthographic\", found {v}")),
            }
        }
        "camera.eye" => g.camera.eye = floats::<3>(v)?,
        "camera.target" => g.camera.target = floats::<3>(v)?,
        "camera.up" => g.camera.up = nonzero(floats::<3>(v)?)?,
        "camera.fov_y" => {
            let f = positive(v)?;
            if f >= 179.0 {
                return Err("fov_y must be below 179 degrees".into());
            }
            g.camera.fov_y = f;
        }
        "camera.ortho_height" => g.camera.ortho_height = positive(v)?,
        "camera.ortho_width" => g.camera.ortho_width = Some(positive(v)?),
        "camera.near" => {
            let n = positive(v)?;
            if n > crate::limits::MAX_NEAR_MM {
                return Err(format!("near must be at most {} mm", crate::limits::MAX_NEAR_MM));
            }
            g.camera.near = n;
        }
        "camera.shift" => {
            let s = floats::<2>(v)?;
            if s.iter().any(|x| x.abs() > crate::limits::MAX_LENS_SHIFT) {
                return Err(format!("shift components must lie in [-{0}, {0}]", crate::limits::MAX_LENS_SHIFT));
            }
            g.camera.shift = s;
        }
        "camera.navigation" => {
            g.camera.navigation = match v {
                Value::Str(s) if s == "orbit" => Navigation::Orbit,
                Value::Str(s) if s == "fly" => Navigation::Fly,
                _ => return Err(format!("expected \"orbit\" or \"fly\", found {v}")),
            }
        }
        "camera.fly_speed" => g.camera.fly_speed = Some(positive(v)?),
        _ => return Err(format!("unknown setting `{name}`")),
    }
    Ok(())
}

fn nonzero(v: [f32; 3]) -> Result<[f32; 3], String> {
    if v.iter().all(|x| *x == 0.0) { Err("a direction cannot be zero".into()) } else { Ok(v) }
}

fn f3(v: [f32; 3]) -> String {
    Value::List(v.iter().map(|x| Value::Float(*x as f64)).collect()).to_string()
}

/// The graph as graph-file text (deterministic).
pub fn to_string(g: &SceneGraph) -> String {
    let mut s = String::from("# volgraph case file\n\n[scene]\n");
    let sc = &g.scene;
    s.push_str(&format!("size = [{}, {}]\n", sc.size[0], sc.size[1]));
    s.push_str(&format!("background = {}\n", Value::List(sc.background.iter().map(|x| Value::Float(*x as f64)).collect())));
    s.push_str(&format!("step = {}\n", Value::Float(sc.step as f64)));
    s.push_str(&format!(
        "step_unit = \"{}\"\n",
        match sc.step_unit {
            StepUnit::Mm => "mm",
            StepUnit::Voxel => "voxel",
        }
    ));
    s.push_str(&format!("opacity_unit = {}\n", Value::Float(sc.opacity_unit as f64)));
    s.push_str(&format!("light = {}\n", f3(sc.light)));
    s.push_str(&format!("jitter = {}\nskip = {}\n", sc.jitter, sc.skip));
    // Stereo keys only where they say something, so mono cases keep their text.
    if sc.stereo != Stereo::default() {
        s.push_str(&format!(
            "stereo = \"{}\"\neye_separation = {}\n",
            sc.stereo.mode.name(),
            Value::Float(sc.stereo.eye_separation as f64)
        ));
        if let Some(c) = sc.stereo.convergence {
            s.push_str(&format!("convergence = {}\n", Value::Float(c as f64)));
        }
    }
    let c: &Camera = &g.camera;
    s.push_str("\n[camera]\n");
    s.push_str(&format!(
        "projection = \"{}\"\n",
        match c.projection {
            Projection::Perspective => "perspective",
            Projection::Orthographic => "orthographic",
        }
    ));
    s.push_str(&format!("eye = {}\ntarget = {}\nup = {}\n", f3(c.eye), f3(c.target), f3(c.up)));
    s.push_str(&format!("fov_y = {}\northo_height = {}\n", Value::Float(c.fov_y as f64), Value::Float(c.ortho_height as f64)));
    if let Some(w) = c.ortho_width {
        s.push_str(&format!("ortho_width = {}\n", Value::Float(w as f64)));
    }
    if c.near != 1.0 {
        s.push_str(&format!("near = {}\n", Value::Float(c.near as f64)));
    }
    if c.shift != [0.0; 2] {
        s.push_str(&format!("shift = {}\n", Value::List(c.shift.iter().map(|x| Value::Float(*x as f64)).collect())));
    }
    if c.navigation == Navigation::Fly {
        s.push_str("navigation = \"fly\"\n");
    }
    if let Some(v) = c.fly_speed {
        s.push_str(&format!("fly_speed = {}\n", Value::Float(v as f64)));
    }
    for n in g.nodes() {
        s.push_str(&format!("\n[[node]]\nid = {}\nkind = {}\n", n.id, Value::Str(n.kind.clone())));
        if let Some(l) = &n.label {
            s.push_str(&format!("label = {}\n", Value::Str(l.clone())));
        }
        let inputs = g.input_map(n.id);
        if !inputs.is_empty() {
            let parts: Vec<String> = inputs
                .iter()
                .map(|(port, src)| {
                    let v = if src.len() == 1 {
                        src[0].to_string()
                    } else {
                        format!("[{}]", src.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", "))
                    };
                    format!("{} = {v}", key(port))
                })
                .collect();
            s.push_str(&format!("inputs = {{ {} }}\n", parts.join(", ")));
        }
        if !n.params.is_empty() {
            s.push_str("[node.params]\n");
            for (k, v) in &n.params {
                s.push_str(&format!("{} = {v}\n", key(k)));
            }
        }
    }
    s
}

/// Removes `prefix<pid>` files in `dir` left by saves that were killed
/// before their rename: those whose process no longer runs. Where process
/// ids cannot be looked up (no `/proc`), nothing is removed.
fn remove_stale_temps(dir: &Path, prefix: &str) {
    let proc_fs = Path::new("/proc");
    if !proc_fs.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(prefix)).and_then(|p| p.parse::<u32>().ok()) else { continue };
        if pid != std::process::id() && !proc_fs.join(pid.to_string()).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// A TOML key, quoted when it is not a bare key.
fn key(k: &str) -> String {
    if !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        k.to_string()
    } else {
        Value::Str(k.to_string()).to_string()
    }
}

/// Saves atomically: writes a temporary file beside `path`, syncs it, then
/// renames it over `path`, so a failed save never leaves a half-written case.
///
/// A graph loaded with problems its model cannot hold (an input naming a
/// node that does not exist, a duplicate or bad node id, a value that is no
/// parameter value, a bad setting: the G/E diagnostics `parse` records) is
/// refused with them listed: [`to_string`] would drop what they concern,
/// and the saved case would mean something else (a combine's inputs
/// renumbered, say) without a word.
pub fn save(g: &SceneGraph, path: &Path) -> std::io::Result<()> {
    if !g.build_problems.is_empty() {
        let problems: Vec<String> = g.build_problems.iter().map(|d| format!("{}: {}", d.code.as_str(), d.message)).collect();
        return Err(std::io::Error::other(format!(
            "the case was loaded with problems a save would lose; fix them in the file first: {}",
            problems.join("; ")
        )));
    }
    // Case folders are small; a batch's output folder is not, so only case
    // saves look for temporary files of killed saves.
    let (dir, prefix) = temp_location(path);
    remove_stale_temps(dir, &prefix);
    write_atomic(path, to_string(g).as_bytes())
}

/// Where [`write_atomic`] puts its temporary file for `path`: the folder,
/// and the file name less the process id that ends it.
fn temp_location(path: &Path) -> (&Path, String) {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    (dir, format!(".{name}.tmp"))
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let (dir, prefix) = temp_location(path);
    let tmp = dir.join(format!("{prefix}{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
