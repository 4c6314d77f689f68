//! What the viewer reads out of a scene graph: the volume chains, their
//! windows and tables, a segmented chain's objects as slice colours, the
//! structure key that tells a parameter edit from a structural one, and
//! parameter edits themselves.

use crate::graph::SceneGraph;
use crate::registry::{Registry, Stage};
use crate::value::Value;

/// Nodes and edges, without parameter values: when this changes the shader
/// may change (recompile); otherwise an edit is a uniform write.
pub type StructureKey = (Vec<(u32, String)>, Vec<(u32, u32, String, u32)>);

pub fn structure_key(g: &SceneGraph) -> StructureKey {
    (g.nodes().map(|n| (n.id, n.kind.clone())).collect(), g.edge_list())
}

pub fn stage_of(g: &SceneGraph, reg: &Registry, id: u32) -> Option<Stage> {
    g.node(id).and_then(|n| reg.kind(&n.kind)).map(|k| k.stage)
}

/// A volume and the per-volume nodes below it (transform, clip, classify,
/// shade, modulate), following the first consumer of each stage through its
/// main `in` port: a volume read as a field (a mask, a segmented object's
/// data volume) is its own chain, not the chain of the node reading it.
#[derive(Debug, Clone)]
pub struct Chain {
    pub volume: u32,
    pub nodes: Vec<u32>,
    /// The chain's `classify.lut1d`, if it has one (TF editor, windows).
    pub lut1d: Option<u32>,
}

pub fn chains(g: &SceneGraph, reg: &Registry) -> Vec<Chain> {
    let mut out = Vec::new();
    for v in g.nodes().filter(|n| stage_of(g, reg, n.id) == Some(Stage::Volume)) {
        let mut nodes = Vec::new();
        let mut at = v.id;
        // Bounded: a cycle (reported by check) must not hang the UI.
        for _ in 0..64 {
            let next = g.consumers(at).into_iter().filter(|(_, port)| port == "in").map(|(c, _)| c).find(|c| {
                matches!(stage_of(g, reg, *c), Some(Stage::Transform | Stage::Clip | Stage::Classify | Stage::Shade | Stage::Modulate))
                    && !nodes.contains(c)
            });
            match next {
                Some(c) => {
                    nodes.push(c);
                    at = c;
                }
                None => break,
            }
        }
        let lut1d = nodes.iter().copied().find(|id| g.node(*id).is_some_and(|n| n.kind == "classify.lut1d"));
        out.push(Chain { volume: v.id, nodes, lut1d });
    }
    out
}

/// The chain's registration, world ← the volume file's world: its
/// `transform` nodes from the volume outwards, as the oracle (and so the ray
/// caster) composes them. Identity without transforms, and for parameters
/// `check` refuses (the 3D view shows the error then).
pub fn registration(g: &SceneGraph, reg: &Registry, ch: &Chain) -> glam::DMat4 {
    let transforms: Vec<u32> = ch.nodes.iter().copied().filter(|id| stage_of(g, reg, *id) == Some(Stage::Transform)).collect();
    crate::reference::registration(g, reg, &transforms).map_or(glam::DMat4::IDENTITY, |m| m.as_dmat4())
}

/// A parameter's value: the node's, else the kind's default.
pub fn param(g: &SceneGraph, reg: &Registry, id: u32, name: &str) -> Option<Value> {
    let n = g.node(id)?;
    n.params.get(name).cloned().or_else(|| reg.kind(&n.kind)?.param(name)?.default.clone())
}

pub fn param_f64(g: &SceneGraph, reg: &Registry, id: u32, name: &str) -> Option<f64> {
    param(g, reg, id, name).and_then(|v| v.as_f64())
}

/// Sets a parameter (dropping its file span, which no longer describes it).
/// Parameters switched off while the view is dragged (the way the view drops
/// resolution): expensive per-sample refinements whose `false` is a uniform
/// write, never a pipeline build.
const OFF_WHILE_INTERACTING: &[(&str, &str)] = &[("classify.smooth_boundaries", "enabled")];

/// `g` as the view draws it while the user interacts: every parameter of
/// [`OFF_WHILE_INTERACTING`] false (smooth boundaries, Beyer §5.5, cost a
/// gradient and a label search per sample). `None` when nothing changes.
pub fn while_interacting(g: &SceneGraph) -> Option<SceneGraph> {
    let ids: Vec<(u32, &str)> =
        g.nodes().filter_map(|n| OFF_WHILE_INTERACTING.iter().find(|(k, _)| *k == n.kind).map(|(_, p)| (n.id, *p))).collect();
    if ids.is_empty() {
        return None;
    }
    let mut out = g.clone();
    for (id, p) in ids {
        set_param(&mut out, id, p, Value::Bool(false));
    }
    Some(out)
}

pub fn set_param(g: &mut SceneGraph, id: u32, name: &str, v: Value) -> bool {
    let Some(n) = g.node_mut(id) else { return false };
    if n.params.get(name) == Some(&v) {
        return false;
    }
    n.params.insert(name.to_string(), v);
    n.spans.params.remove(name);
    true
}

/// The first node of a kind, e.g. the master `control.plane`.
pub fn first_of_kind(g: &SceneGraph, kind: &str) -> Option<u32> {
    g.nodes().find(|n| n.kind == kind).map(|n| n.id)
}

pub fn vec3(v: Option<Value>) -> Option<[f32; 3]> {
    let l = v?.as_f64_list()?;
    (l.len() == 3).then(|| [l[0] as f32, l[1] as f32, l[2] as f32])
}

pub fn vec3_value(v: [f32; 3]) -> Value {
    Value::List(v.iter().map(|x| Value::Float(*x as f64)).collect())
}

/// The (centre, width) window of a chain: its lut1d's, else the volume's
/// modality preset's, else the data range.
pub fn window(g: &SceneGraph, reg: &Registry, chain: &Chain, range: (f32, f32)) -> (f64, f64) {
    if let Some(id) = chain.lut1d
        && let (Some(c), Some(w)) = (param_f64(g, reg, id, "window_center"), param_f64(g, reg, id, "window_width"))
    {
        return (c, w.max(1e-9));
    }
    volume_window(g, reg, chain.volume, range)
}

/// The (centre, width) window of volume node `volume` with data range
/// `range`: its modality preset's (a fixed one), else the data range.
pub fn volume_window(g: &SceneGraph, reg: &Registry, volume: u32, range: (f32, f32)) -> (f64, f64) {
    if let Some(Value::Str(m)) = param(g, reg, volume, "modality")
        && let Some(p) = reg.preset(&m)
        && p.auto_window.is_none()
    {
        return p.window;
    }
    let (lo, hi) = (range.0 as f64, range.1 as f64);
    ((lo + hi) * 0.5, (hi - lo).max(1e-9))
}

/// The chain's transfer-function points (its lut1d's `tf`), if it has any.
pub fn tf_points(g: &SceneGraph, reg: &Registry, chain: &Chain) -> Option<Vec<crate::registry::presets::TfPoint>> {
    reg.resolve_tf(&tf_source(&param(g, reg, chain.lut1d?, "tf")?)?)
}

/// A `tf` value as a table source: a colour map or preset name, or points.
pub fn tf_source(v: &Value) -> Option<crate::registry::presets::TfSource> {
    Some(match v {
        Value::Str(s) => crate::registry::presets::TfSource::Named(s.clone()),
        other => crate::registry::presets::TfSource::Points(crate::value::tf_points(other).ok()?),
    })
}

/// A segmented chain: its classify node holds an object list (`type =
/// "objects"`, e.g. `classify.objects`) that maps the chain's label volume
/// to objects, each drawn from one of the node's data volumes.
pub struct Segmented {
    pub node: u32,
    /// The node's `objects` parameter.
    pub param: String,
    pub table: crate::value::objects::ObjectTable,
    /// The volume node on each `volume{k}` input, if one is connected.
    pub inputs: Vec<Option<u32>>,
}

/// The chain's segmented classify node and its parsed object list; none when
/// the chain has none or its list does not parse (the check reports that).
pub fn segmented(g: &SceneGraph, reg: &Registry, chain: &Chain) -> Option<Segmented> {
    chain.nodes.iter().find_map(|&id| {
        let spec = reg.kind(&g.node(id)?.kind)?.objects_param()?;
        let table = crate::value::objects::ObjectTable::parse(&param(g, reg, id, &spec.name)?).ok()?;
        let inputs = (0..crate::value::objects::MAX_VOLUMES).map(|k| g.inputs(id, &format!("volume{k}")).first().copied()).collect();
        Some(Segmented { node: id, param: spec.name.clone(), table, inputs })
    })
}

impl Segmented {
    /// The slice colour of each visible object's labels: its (first)
    /// table's colour where that table is most opaque, filled at half the
    /// object's opacity, as 3D Slicer fills segments. Hidden objects and the
    /// background object (every label not listed) are not drawn; objects
    /// never share a label (`ObjectTable::parse` refuses it).
    pub fn label_colours(&self, reg: &Registry) -> Vec<crate::viewer::slices::LabelColour> {
        let mut out = Vec::new();
        for o in self.table.objects.iter().skip(1).filter(|o| o.visible && o.opacity > 0.0) {
            let Some(rgba) = o.components.first().and_then(|c| most_opaque(reg, &c.tf)) else { continue };
            for &(lo, hi) in &o.labels {
                out.push(crate::viewer::slices::LabelColour { lo, hi, rgba: [rgba[0], rgba[1], rgba[2], 0.5 * o.opacity] });
            }
        }
        out
    }

    /// The anatomy under the labels in the slices: the volume node of the
    /// first object's first component (the first entry, even when hidden, so
    /// that hiding objects does not swap the anatomy).
    pub fn base(&self) -> Option<u32> {
        let c = self.table.objects.iter().skip(1).find_map(|o| o.components.first())?;
        *self.inputs.get(c.volume as usize)?
    }
}

/// The colour of a table (1D points or 2D boxes) where it is most opaque.
fn most_opaque(reg: &Registry, tf: &crate::value::objects::ObjectTf) -> Option<[f32; 4]> {
    let colours: Vec<[f32; 4]> = match tf {
        crate::value::objects::ObjectTf::D1(src) => reg.resolve_tf(src)?.iter().map(|p| p.rgba).collect(),
        crate::value::objects::ObjectTf::D2(boxes) => boxes.iter().map(|b| b.rgba).collect(),
    };
    colours.into_iter().filter(|c| c[3] > 0.0).max_by(|a, b| a[3].total_cmp(&b[3]))
}

/// A polygon parameter's vertices (normalized image coordinates); none
/// when it is unset or not a list of [x, y] pairs.
pub fn polygon(g: &SceneGraph, reg: &Registry, id: u32, name: &str) -> Vec<[f64; 2]> {
    let Some(Value::List(items)) = param(g, reg, id, name) else { return Vec::new() };
    items.iter().filter_map(|v| v.as_f64_list().filter(|l| l.len() == 2).map(|l| [l[0], l[1]])).collect()
}

pub fn polygon_value(pts: &[[f64; 2]]) -> Value {
    Value::List(pts.iter().map(|p| Value::List(vec![Value::Float(p[0]), Value::Float(p[1])])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slice fills: a visible object's labels in its table's most opaque
    /// colour at half its opacity; a hidden object's and unlisted labels
    /// not at all.
    #[test]
    fn label_fills_follow_visibility_and_opacity() {
        let reg = Registry::builtin().expect("registry");
        let text = r#"objects = [
            { name = "a", labels = [[1, 3]], tf = [[0.0, 1.0, 0.0, 0.0, 0.2], [1.0, 0.0, 0.0, 1.0, 0.9]], opacity = 0.8 },
            { name = "b", labels = [7], tf = "green", visible = false },
        ]"#;
        let v = Value::from_toml(&toml::from_str::<toml::Table>(text).unwrap()["objects"]).unwrap();
        let seg =
            Segmented { node: 1, param: "objects".into(), table: crate::value::objects::ObjectTable::parse(&v).unwrap(), inputs: vec![] };
        let colours = seg.label_colours(&reg);
        assert_eq!(colours.len(), 1, "{colours:?}");
        let c = colours[0];
        assert_eq!((c.lo, c.hi), (1, 3));
        assert_eq!(c.rgba, [0.0, 0.0, 1.0, 0.4], "blue (the table's most opaque point) at half of 0.8");
    }
}
