//! Segmented multi-volume rendering (Beyer et al. 2007, §5.1, §5.4, §5.5):
//! the object list a `classify.objects` / `classify.smooth_boundaries` node
//! holds in its `objects` parameter (`type = "objects"`), checked entry by
//! entry, and its lowering to data the shader reads — never to WGSL text:
//!
//! - a fixed-capacity [`ObjectTable`] uniform (`struct ObjectTable` in the
//!   prelude): one record per object (mode, clip box, iso, opacity, smooth
//!   boundary settings, its components) and one per component (volume index,
//!   transfer-function row, window, blend weight);
//! - [`ROWS`] rows of the transfer-function atlas (resource `type = "objects"`):
//!   first the label → object table (65536 labels, 256 per row, the object
//!   index in the red channel: Beyer's `tex_objectID` → object mapping),
//!   then one 1D row per component, then up to [`TF2D_BLOCKS`] 2D tables.
//!
//! An object entry, as written in a graph file:
//!
//! ```toml
//! objects = [
//!   { name = "brain", labels = [1, [2, 3]], volume = 0, tf = "mr_head", window_center = 60.0, window_width = 80.0, mode = "shaded" },
//!   { name = "vessels", labels = [40000], volume = 1, tf = "hot", mode = "mip", clip_min = [-50.0, -80.0, -40.0], clip_max = [50.0, 60.0, 70.0] },
//!   { name = "lesion", labels = [7], blend = [ { volume = 0, tf = "gray", weight = 0.5 }, { volume = 1, tf = "red", weight = 1.0 } ] },
//!   { background = true, visible = false },
//! ]
//! ```
//!
//! Entries are objects 1, 2, …; object 0 is the background, which every
//! label not listed belongs to (invisible unless an entry with
//! `background = true` configures it). `volume` k names the node's input
//! `volume{k}`.

use super::tf::{LUT_WIDTH, LUT2D_ROWS};
use super::{TfBox, TfSource, Value, tf_points, tf2d_boxes};
use std::collections::BTreeMap;

/// Objects per table, the background (object 0) included.
pub const MAX_OBJECTS: usize = crate::limits::MAX_OBJECTS;
/// Components (volume + transfer function) over all objects: one per plain
/// object, one per `blend` entry of a blending object.
pub const MAX_COMPONENTS: usize = crate::limits::MAX_COMPONENTS;
/// Components one blending object may blend.
pub const MAX_BLEND: usize = crate::limits::MAX_BLEND;
/// Data volumes an object may name (`volume0` … `volume3`).
pub const MAX_VOLUMES: u32 = crate::limits::MAX_OBJECT_VOLUMES;
/// Labels the lookup table maps (u16 label maps: AAL-style atlases).
pub const LABELS: usize = crate::limits::LABELS;
/// Atlas rows of the label table (`LABELS / LUT_WIDTH`).
pub const LABEL_ROWS: usize = LABELS / LUT_WIDTH;
/// Atlas rows for 1D transfer functions: one per component.
pub const TF_ROWS: usize = MAX_COMPONENTS;
/// 2D transfer functions (value × gradient magnitude) per table.
pub const TF2D_BLOCKS: usize = 4;
/// Atlas rows an `objects` resource takes.
pub const ROWS: usize = LABEL_ROWS + TF_ROWS + TF2D_BLOCKS * LUT2D_ROWS;
/// Bytes of `struct ObjectTable`: a count vector, the object records (64 bytes each), the component records (32 bytes each).
pub const TABLE_BYTES: u64 = 16 + 64 * MAX_OBJECTS as u64 + 32 * MAX_COMPONENTS as u64;

/// An object's rendering mode (Beyer §5.4; Hadwiger et al. 2003's two-level rendering).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Unshaded = 0,
    Shaded = 1,
    /// Maximum intensity projection within each segment of the object along the ray.
    Mip = 2,
    /// Opaque, shaded where the object's value reaches `iso`.
    Iso = 3,
}

/// What an entry without `window_center` / `window_width` / `iso` gets.
pub const DEFAULT_WINDOW_CENTER: f32 = 0.5;
pub const DEFAULT_WINDOW_WIDTH: f32 = 1.0;
pub const DEFAULT_ISO: f32 = 0.5;

impl Mode {
    /// The names graph files use, in mode-number order.
    pub const NAMES: [&'static str; 4] = ["unshaded", "shaded", "mip", "iso"];
    fn parse(s: &str) -> Option<Mode> {
        Some(match s {
            "unshaded" => Mode::Unshaded,
            "shaded" => Mode::Shaded,
            "mip" => Mode::Mip,
            "iso" => Mode::Iso,
            _ => return None,
        })
    }
}

/// A component's transfer function: a 1D table or 2D boxes.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectTf {
    D1(TfSource),
    D2(Vec<TfBox>),
}

/// One volume seen through one transfer function.
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    pub volume: u32,
    pub tf: ObjectTf,
    pub window_center: f32,
    pub window_width: f32,
    /// |gradient| at the bottom of a 2D table (value units per mm).
    pub gradient_max: f32,
    /// Blend weight (1 for a plain object).
    pub weight: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// The 0-based entry of the `objects` list it comes from (none for the default background).
    pub entry: Option<usize>,
    pub name: Option<String>,
    /// Inclusive label ranges.
    pub labels: Vec<(u32, u32)>,
    /// One for a plain object; the `blend` entries of a blending object.
    pub components: Vec<Component>,
    pub blend: bool,
    pub mode: Mode,
    pub iso: f32,
    pub clip_min: [f32; 3],
    pub clip_max: [f32; 3],
    pub visible: bool,
    pub opacity: f32,
    /// Smooth boundaries (§5.5): the iso-value of the object's boundary, and
    /// the search along ± the gradient: `steps` samples `step` mm apart.
    pub boundary_iso: f32,
    pub steps: u32,
    pub step: f32,
}

/// Objects in index order: `objects[0]` is the background.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectTable {
    pub objects: Vec<Object>,
}

/// A clip box that keeps everything.
const UNBOUNDED: f32 = 1e30;

fn background() -> Object {
    Object {
        entry: None,
        name: Some("background".into()),
        labels: Vec::new(),
        components: vec![Component {
            volume: 0,
            tf: ObjectTf::D1(TfSource::Named("gray".into())),
            window_center: 0.5,
            window_width: 1.0,
            gradient_max: 1.0,
            weight: 1.0,
        }],
        blend: false,
        mode: Mode::Unshaded,
        iso: 0.5,
        clip_min: [-UNBOUNDED; 3],
        clip_max: [UNBOUNDED; 3],
        visible: false,
        opacity: 1.0,
        boundary_iso: 0.0,
        steps: 2,
        step: 1.0,
    }
}

const OBJECT_KEYS: &[&str] = &[
    "name",
    "labels",
    "background",
    "volume",
    "tf",
    "tf2d",
    "window_center",
    "window_width",
    "gradient_max",
    "blend",
    "mode",
    "iso",
    "clip_min",
    "clip_max",
    "visible",
    "opacity",
    "boundary_iso",
    "steps",
    "step",
];
const COMPONENT_KEYS: &[&str] = &["volume", "tf", "tf2d", "window_center", "window_width", "gradient_max", "weight"];

/// Reads an entry's keys, each at most once, with the entry's name in errors.
struct Entry<'a> {
    map: &'a BTreeMap<String, Value>,
}

impl Entry<'_> {
    fn num(&self, key: &str, default: f32, ok: impl Fn(f64) -> bool, what: &str) -> Result<f32, String> {
        match self.map.get(key) {
            None => Ok(default),
            Some(v) => match v.as_f64() {
                Some(x) if x.is_finite() && ok(x) => Ok(x as f32),
                Some(x) => Err(format!("`{key}` = {x} must be {what}")),
                None => Err(format!("`{key}` must be a number, found {}", v.type_name())),
            },
        }
    }
    fn bool(&self, key: &str, default: bool) -> Result<bool, String> {
        match self.map.get(key) {
            None => Ok(default),
            Some(Value::Bool(b)) => Ok(*b),
            Some(v) => Err(format!("`{key}` must be true or false, found {}", v.type_name())),
        }
    }
    fn vec3(&self, key: &str, default: [f32; 3]) -> Result<[f32; 3], String> {
        match self.map.get(key) {
            None => Ok(default),
            Some(v) => match v.as_f64_list() {
                Some(l) if l.len() == 3 && l.iter().all(|x| x.is_finite()) => Ok([l[0] as f32, l[1] as f32, l[2] as f32]),
                _ => Err(format!("`{key}` must be a list of 3 numbers (world mm), found {v}")),
            },
        }
    }
    fn uint(&self, key: &str, default: u32, max: u32) -> Result<u32, String> {
        match self.map.get(key) {
            None => Ok(default),
            Some(Value::Int(i)) if (0..=max as i64).contains(i) => Ok(*i as u32),
            Some(v) => Err(format!("`{key}` must be an integer in 0 ..= {max}, found {v}")),
        }
    }
}

fn unknown_keys(map: &BTreeMap<String, Value>, known: &[&str]) -> Result<(), String> {
    match map.keys().find(|k| !known.contains(&k.as_str())) {
        Some(k) => Err(format!("unknown key `{k}` (expected one of {})", known.join(", "))),
        None => Ok(()),
    }
}

fn component(map: &BTreeMap<String, Value>, keys: &[&str]) -> Result<Component, String> {
    unknown_keys(map, keys)?;
    let e = Entry { map };
    let tf = match (map.get("tf"), map.get("tf2d")) {
        (Some(_), Some(_)) => return Err("give `tf` (1D) or `tf2d` (2D boxes), not both".into()),
        (Some(Value::Str(s)), None) => ObjectTf::D1(TfSource::Named(s.clone())),
        (Some(v), None) => ObjectTf::D1(TfSource::Points(tf_points(v).map_err(|e| format!("`tf`: {e}"))?)),
        (None, Some(v)) => ObjectTf::D2(tf2d_boxes(v).map_err(|e| format!("`tf2d`: {e}"))?),
        (None, None) => ObjectTf::D1(TfSource::Named("gray".into())),
    };
    Ok(Component {
        volume: e.uint("volume", 0, u32::MAX)?,
        tf,
        window_center: e.num("window_center", DEFAULT_WINDOW_CENTER, |_| true, "finite")?,
        window_width: e.num("window_width", DEFAULT_WINDOW_WIDTH, |x| x > 0.0, "positive")?,
        gradient_max: e.num("gradient_max", 1.0, |x| x > 0.0, "positive")?,
        weight: e.num("weight", 1.0, |x| x >= 0.0, "at least 0")?,
    })
}

fn labels(v: &Value) -> Result<Vec<(u32, u32)>, String> {
    let one = |v: &Value| -> Result<u32, String> {
        match v {
            Value::Int(i) if (0..LABELS as i64).contains(i) => Ok(*i as u32),
            other => Err(format!("label {other} must be an integer in 0 ..= {}", LABELS - 1)),
        }
    };
    let items = match v {
        Value::List(items) => items.clone(),
        Value::Int(_) => vec![v.clone()],
        other => return Err(format!("`labels` must be a list of labels and [lo, hi] ranges, found {}", other.type_name())),
    };
    if items.is_empty() {
        return Err("`labels` is empty".into());
    }
    items
        .iter()
        .map(|it| match it {
            Value::List(r) if r.len() == 2 => {
                let (lo, hi) = (one(&r[0])?, one(&r[1])?);
                if lo > hi { Err(format!("label range [{lo}, {hi}] is empty (lo > hi)")) } else { Ok((lo, hi)) }
            }
            Value::List(_) => Err(format!("label range {it} must be [lo, hi]")),
            _ => one(it).map(|l| (l, l)),
        })
        .collect()
}

fn object(map: &BTreeMap<String, Value>) -> Result<(Object, bool), String> {
    unknown_keys(map, OBJECT_KEYS)?;
    let e = Entry { map };
    let is_background = e.bool("background", false)?;
    let mut o = background();
    o.name = match map.get("name") {
        None => None,
        Some(Value::Str(s)) => Some(s.clone()),
        Some(v) => return Err(format!("`name` must be a string, found {}", v.type_name())),
    };
    match (is_background, map.get("labels")) {
        (true, Some(_)) => {
            return Err("the background object (`background = true`) takes every label not listed: it has no `labels`".into());
        }
        (false, None) => return Err("needs `labels` (a list of labels and [lo, hi] ranges), or `background = true`".into()),
        (false, Some(v)) => o.labels = labels(v)?,
        (true, None) => {}
    }
    if let Some(b) = map.get("blend") {
        if let Some(k) = COMPONENT_KEYS.iter().find(|k| **k != "weight" && map.contains_key(**k)) {
            return Err(format!("a blending object takes `{k}` per `blend` entry, not on the object"));
        }
        let Value::List(items) = b else { return Err(format!("`blend` must be a list of tables, found {}", b.type_name())) };
        if items.is_empty() || items.len() > MAX_BLEND {
            return Err(format!("`blend` needs 1 to {MAX_BLEND} entries, found {}", items.len()));
        }
        o.components = items
            .iter()
            .enumerate()
            .map(|(i, it)| match it {
                Value::Table(t) => component(t, COMPONENT_KEYS).map_err(|e| format!("blend entry {i}: {e}")),
                other => Err(format!("blend entry {i} must be a table {{ volume, tf, weight, … }}, found {}", other.type_name())),
            })
            .collect::<Result<_, _>>()?;
        o.blend = true;
    } else {
        let keys: Vec<&str> = COMPONENT_KEYS.iter().copied().filter(|k| *k != "weight").collect();
        let own: BTreeMap<String, Value> =
            map.iter().filter(|(k, _)| keys.contains(&k.as_str())).map(|(k, v)| (k.clone(), v.clone())).collect();
        o.components = vec![component(&own, &keys)?];
    }
    o.mode = match map.get("mode") {
        None => Mode::Unshaded,
        Some(Value::Str(s)) => Mode::parse(s)
            .ok_or_else(|| format!("`mode` = \"{s}\" is not one of {}", Mode::NAMES.map(|n| format!("\"{n}\"")).join(", ")))?,
        Some(v) => return Err(format!("`mode` must be a string, found {}", v.type_name())),
    };
    o.iso = e.num("iso", DEFAULT_ISO, |_| true, "finite")?;
    o.clip_min = e.vec3("clip_min", [-UNBOUNDED; 3])?;
    o.clip_max = e.vec3("clip_max", [UNBOUNDED; 3])?;
    if (0..3).any(|a| o.clip_min[a] > o.clip_max[a]) {
        return Err("`clip_min` must not exceed `clip_max` on any axis".into());
    }
    // A configured background shows unless told otherwise.
    o.visible = e.bool("visible", true)?;
    o.opacity = e.num("opacity", 1.0, |x| (0.0..=1.0).contains(&x), "in [0, 1]")?;
    o.boundary_iso = e.num("boundary_iso", 0.0, |_| true, "finite")?;
    o.steps = e.uint("steps", 2, 16)?;
    o.step = e.num("step", 1.0, |x| x > 0.0 && x <= 100.0, "in (0, 100] mm")?;
    Ok((o, is_background))
}

impl ObjectTable {
    /// Checks an `objects` value: a list of object tables. Errors name the
    /// object (1-based entry number, and its `name`).
    pub fn parse(v: &Value) -> Result<ObjectTable, String> {
        ObjectTable::parse_entries(v).map_err(|(_, e)| e)
    }

    /// [`ObjectTable::parse`], with the 0-based list entry an error is about
    /// (for pointing at its line).
    pub fn parse_entries(v: &Value) -> Result<ObjectTable, (Option<usize>, String)> {
        let at = |i: usize| move |e: String| (Some(i), e);
        let Value::List(items) = v else {
            return Err((
                None,
                format!("expected a list of object tables ({{ labels = [...], volume = 0, tf = \"gray\", … }}), found {}", v.type_name()),
            ));
        };
        let mut objects = vec![background()];
        let mut seen_background = false;
        let mut owner: BTreeMap<u32, (u32, usize)> = BTreeMap::new(); // range start -> (end, object)
        for (i, it) in items.iter().enumerate() {
            // Objects are numbered as the shader sees them: the background is 0.
            let n = objects.len();
            let Value::Table(map) = it else { return Err((Some(i), format!("object {n} must be a table, found {}", it.type_name()))) };
            let label = |msg: String| match (map.get("background"), map.get("name")) {
                (Some(Value::Bool(true)), _) => format!("the background object: {msg}"),
                (_, Some(Value::Str(s))) => format!("object {n} (\"{s}\"): {msg}"),
                _ => format!("object {n}: {msg}"),
            };
            let (mut o, is_background) = object(map).map_err(label).map_err(at(i))?;
            o.entry = Some(i);
            if is_background {
                if seen_background {
                    return Err((Some(i), label("a second background object (`background = true`)".into())));
                }
                seen_background = true;
                objects[0] = Object { name: o.name.clone().or(Some("background".into())), ..o };
                continue;
            }
            let index = objects.len();
            for &(lo, hi) in &o.labels {
                let clash = owner.range(..=hi).next_back().filter(|(_, (end, _))| *end >= lo).map(|(s, (e, obj))| (*s, *e, *obj));
                if let Some((s, e, other)) = clash {
                    let shared = lo.max(s).min(e);
                    return Err((Some(i), label(format!("label {shared} is also listed by {}", entry_number(&objects, other)))));
                }
                owner.insert(lo, (hi, index));
            }
            if objects.len() >= MAX_OBJECTS {
                return Err((Some(i), label(format!("too many objects: at most {} besides the background", MAX_OBJECTS - 1))));
            }
            objects.push(o);
        }
        let table = ObjectTable { objects };
        let comps: usize = table.objects.iter().map(|o| o.components.len()).sum();
        if comps > MAX_COMPONENTS {
            return Err((None, format!("the objects use {comps} transfer functions; at most {MAX_COMPONENTS} fit")));
        }
        let d2 = table.components().filter(|c| matches!(c.tf, ObjectTf::D2(_))).count();
        if d2 > TF2D_BLOCKS {
            return Err((None, format!("the objects use {d2} 2D transfer functions; at most {TF2D_BLOCKS} fit")));
        }
        Ok(table)
    }

    /// Every component, object by object.
    pub fn components(&self) -> impl Iterator<Item = &Component> {
        self.objects.iter().flat_map(|o| o.components.iter())
    }

    /// Object index of each label (0: the background).
    pub fn label_objects(&self) -> Vec<u32> {
        let mut out = vec![0u32; LABELS];
        for (i, o) in self.objects.iter().enumerate().skip(1) {
            for &(lo, hi) in &o.labels {
                out[lo as usize..=hi as usize].iter_mut().for_each(|x| *x = i as u32);
            }
        }
        out
    }

    /// Atlas row (relative to the resource's first row) of each component's
    /// table, in [`ObjectTable::components`] order, and whether it is 2D.
    pub fn component_rows(&self) -> Vec<(u32, bool)> {
        let mut d2 = 0;
        self.components()
            .enumerate()
            .map(|(i, c)| match c.tf {
                ObjectTf::D1(_) => ((LABEL_ROWS + i) as u32, false),
                ObjectTf::D2(_) => {
                    d2 += 1;
                    ((LABEL_ROWS + TF_ROWS + (d2 - 1) * LUT2D_ROWS) as u32, true)
                }
            })
            .collect()
    }

    /// Problems only the node's wiring can reveal: an object naming a volume
    /// input `connected(k)` says is missing.
    /// Each with the object's index (0: the background).
    pub fn unconnected_volumes(&self, connected: impl Fn(u32) -> bool) -> Vec<(usize, String)> {
        let mut out = Vec::new();
        // The background no entry configures (invisible) names no volume:
        // an unconnected `volume0` is a null FieldRef there, sampling nothing.
        for (i, o) in self.objects.iter().enumerate().filter(|(_, o)| o.entry.is_some()) {
            for c in &o.components {
                if c.volume >= MAX_VOLUMES {
                    out.push((
                        i,
                        format!(
                            "{} names volume{}, but objects can name volume0 … volume{} only",
                            describe(o, i),
                            c.volume,
                            MAX_VOLUMES - 1
                        ),
                    ));
                } else if !connected(c.volume) {
                    out.push((i, format!("{} names volume{}, which is not connected", describe(o, i), c.volume)));
                }
            }
        }
        out.dedup();
        out
    }
}

fn entry_number(objects: &[Object], index: usize) -> String {
    describe(&objects[index], index)
}

/// "object 2 (\"lesion\")" or "the background object".
pub fn describe(o: &Object, index: usize) -> String {
    match (&o.name, index) {
        (_, 0) => "the background object".into(),
        (Some(n), i) => format!("object {i} (\"{n}\")"),
        (None, i) => format!("object {i}"),
    }
}

/// A table's name for messages: `"hot"`, or `(points)`.
pub fn tf_name(src: &TfSource) -> String {
    match src {
        TfSource::Named(n) => format!("\"{n}\""),
        TfSource::Points(_) => "(points)".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ObjectTable, String> {
        let t: toml::Table = format!("v = {text}").parse().unwrap();
        ObjectTable::parse(&Value::from_toml(&t["v"]).unwrap())
    }

    #[test]
    fn labels_ranges_and_background() {
        let t = parse(r#"[{ labels = [1, [10, 12], 40000], tf = "hot" }, { background = true, visible = true }]"#).unwrap();
        let map = t.label_objects();
        assert_eq!((map[1], map[11], map[40000], map[2], map[13]), (1, 1, 1, 0, 0));
        assert!(t.objects[0].visible);
    }

    #[test]
    fn typed_errors_name_the_object() {
        let e = parse(r#"[{ name = "a", labels = [[1, 5]] }, { name = "b", labels = [4] }]"#).unwrap_err();
        assert!(e.contains("object 2 (\"b\")") && e.contains("label 4") && e.contains("object 1 (\"a\")"), "{e}");
        let e = parse(r#"[{ labels = [1], mode = "glow" }]"#).unwrap_err();
        assert!(e.contains("object 1") && e.contains("glow"), "{e}");
        let e = parse(r#"[{ labels = [70000] }]"#).unwrap_err();
        assert!(e.contains("65535"), "{e}");
        let e = parse(r#"[{ labels = [1], blend = [{ volume = 0 }], tf = "hot" }]"#).unwrap_err();
        assert!(e.contains("per `blend` entry"), "{e}");
        let t = parse(r#"[{ labels = [1], volume = 3 }]"#).unwrap();
        assert_eq!(t.unconnected_volumes(|k| k < 2), vec![(1, "object 1 names volume3, which is not connected".to_string())]);
    }
}
