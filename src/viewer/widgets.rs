//! Widgets generated from the registry: one per parameter, by its
//! `ParamSpec` type (f32/i32/u32 sliders where a range is given, drag values
//! otherwise, bool checkbox, enum combo, vector drag values, text for paths
//! and strings, a draw tool and Clear for polygons, an object list for
//! segmented classification). Values go into the graph's params, never into
//! WGSL.

use super::scene;
use crate::graph::SceneGraph;
use crate::registry::{ParamSpec, ParamType, Registry};
use crate::value::Value;
use crate::value::objects::{DEFAULT_ISO, DEFAULT_WINDOW_CENTER, DEFAULT_WINDOW_WIDTH, Mode};
use std::collections::BTreeMap;

/// Mouse-wheel movement this frame (lines count as 50 points): read from
/// the raw events so slice stepping is not smoothed away.
pub(crate) fn wheel(ui: &egui::Ui) -> f32 {
    ui.input(|i| {
        i.raw
            .events
            .iter()
            .map(|e| match e {
                egui::Event::MouseWheel { unit: egui::MouseWheelUnit::Point, delta, .. } => delta.y,
                egui::Event::MouseWheel { delta, .. } => delta.y * 50.0,
                _ => 0.0,
            })
            .sum()
    })
}

/// The polygon being drawn on the 3D view: (node, parameter).
pub(crate) type PolygonTool = Option<(u32, String)>;

/// Widgets for every parameter of node `id`, generated from its kind's
/// `ParamSpec`s; returns whether one changed. A kind with polygon
/// parameters gets a tool selector (none, or one polygon to draw with
/// clicks on the 3D view) and a Clear button per polygon.
pub(crate) fn node_params(ui: &mut egui::Ui, g: &mut SceneGraph, reg: &Registry, id: u32, tool: &mut PolygonTool) -> bool {
    let Some(kind) = g.node(id).and_then(|n| reg.kind(&n.kind)).cloned() else { return false };
    let specs: Vec<&ParamSpec> =
        kind.params.iter().filter(|p| !matches!(p.ty, ParamType::Tf | ParamType::Tf2d | ParamType::Polygon | ParamType::Objects)).collect();
    let mut changed = false;
    ui.label(egui::RichText::new(format!("{id} {}", kind.name)).strong());
    let polygons: Vec<&ParamSpec> = kind.params.iter().filter(|p| p.ty == ParamType::Polygon).collect();
    if !polygons.is_empty() {
        ui.horizontal(|ui| {
            ui.label("draw:");
            let none = tool.as_ref().is_none_or(|(n, _)| *n != id);
            if ui.selectable_label(none, "none").on_hover_text("clicks on the 3D view orbit and pick").clicked() && !none {
                *tool = None;
            }
            for p in &polygons {
                let on = tool.as_ref().is_some_and(|(n, name)| *n == id && *name == p.name);
                let hint = format!("{}\nleft click on the 3D view adds a vertex, right click clears", p.doc);
                if ui.selectable_label(on, p.name.replace('_', " ")).on_hover_text(hint).clicked() {
                    *tool = if on { None } else { Some((id, p.name.clone())) };
                }
            }
        });
        for p in &polygons {
            ui.horizontal(|ui| {
                let n = scene::polygon(g, reg, id, &p.name).len();
                ui.label(format!("{}: {n} vertices", p.name));
                if ui.add_enabled(n > 0, egui::Button::new("Clear")).on_hover_text(format!("clear {}", p.name)).clicked() {
                    changed |= scene::set_param(g, id, &p.name, scene::polygon_value(&[]));
                }
            });
        }
    }
    for p in kind.params.iter().filter(|p| p.ty == ParamType::Objects) {
        if let Some(v) = objects_editor(ui, id, p, scene::param(g, reg, id, &p.name)) {
            changed |= scene::set_param(g, id, &p.name, v);
        }
    }
    for p in specs {
        if let Some(v) = param_widget(ui, p, scene::param(g, reg, id, &p.name)) {
            changed |= scene::set_param(g, id, &p.name, v);
        }
    }
    changed
}

/// The object list of a segmented classify node (`type = "objects"`), laid
/// out like 3D Slicer's segment list: per object a visibility checkbox named
/// after the object and its opacity, and under a fold its mode, window, iso
/// value and (for a blending object) each component's weight. Only the
/// edited keys of an entry are rewritten; everything else (labels, tables,
/// clip box) is kept as written. All of these are uniform writes.
fn objects_editor(ui: &mut egui::Ui, node: u32, p: &ParamSpec, v: Option<Value>) -> Option<Value> {
    let Some(Value::List(mut entries)) = v else {
        ui.label(format!("{}: not a list of objects", p.name));
        return None;
    };
    let mut changed = false;
    ui.label(egui::RichText::new(format!("{} ({})", p.name, entries.len())).italics()).on_hover_text(&p.doc);
    for (k, entry) in entries.iter_mut().enumerate() {
        let Value::Table(map) = entry else { continue };
        let name = object_name(map, k);
        let get = |map: &BTreeMap<String, Value>, key: &str, default: f64| map.get(key).and_then(|v| v.as_f64()).unwrap_or(default);
        ui.horizontal(|ui| {
            let mut visible = !matches!(map.get("visible"), Some(Value::Bool(false)));
            let labels = map.get("labels").map(|l| format!("labels {l}")).unwrap_or_else(|| "every label not listed".into());
            if ui.checkbox(&mut visible, &name).on_hover_text(format!("visible ({labels})")).changed() {
                map.insert("visible".into(), Value::Bool(visible));
                changed = true;
            }
            let mut opacity = get(map, "opacity", 1.0);
            if ui.add(egui::Slider::new(&mut opacity, 0.0..=1.0).text("opacity")).on_hover_text(format!("{name}: opacity")).changed() {
                map.insert("opacity".into(), Value::Float(opacity));
                changed = true;
            }
        });
        egui::CollapsingHeader::new(format!("{name}: mode and window")).id_salt(("object", node, k)).show(ui, |ui| {
            let mode = match map.get("mode") {
                Some(Value::Str(m)) => m.clone(),
                _ => Mode::NAMES[0].to_string(),
            };
            egui::ComboBox::new(("object mode", node, k), "mode").selected_text(&mode).show_ui(ui, |ui| {
                for m in Mode::NAMES {
                    if ui.selectable_label(m == mode, m).clicked() && m != mode {
                        map.insert("mode".into(), Value::Str(m.into()));
                        changed = true;
                    }
                }
            });
            if mode == "iso" {
                let mut iso = get(map, "iso", DEFAULT_ISO as f64);
                if ui.add(egui::DragValue::new(&mut iso).speed(0.01).prefix("iso ")).changed() {
                    map.insert("iso".into(), Value::Float(iso));
                    changed = true;
                }
            }
            let (blended, components) = components_mut(map);
            for (c, comp) in components.into_iter().enumerate() {
                if blended {
                    ui.label(format!("component {c} (volume{})", comp.get("volume").map(|v| v.to_string()).unwrap_or_default()));
                }
                changed |= window_editor(ui, comp);
                if blended {
                    let mut w = comp.get("weight").and_then(|v| v.as_f64()).unwrap_or(1.0);
                    if ui.add(egui::DragValue::new(&mut w).speed(0.01).range(0.0..=f64::MAX).prefix("weight ")).changed() {
                        comp.insert("weight".into(), Value::Float(w));
                        changed = true;
                    }
                }
            }
        });
    }
    changed.then_some(Value::List(entries))
}

/// An entry's name as the viewer shows it: its `name`, "background", or
/// its object number (entries are objects 1, 2, …).
pub(crate) fn object_name(map: &BTreeMap<String, Value>, k: usize) -> String {
    match (map.get("name"), map.get("background")) {
        (Some(Value::Str(n)), _) => n.clone(),
        (_, Some(Value::Bool(true))) => "background".into(),
        _ => format!("object {}", k + 1),
    }
}

/// An object entry's components (volume, table, window): its `blend`
/// entries for a blending object (`true`), else the entry itself.
pub(crate) fn components_mut(map: &mut BTreeMap<String, Value>) -> (bool, Vec<&mut BTreeMap<String, Value>>) {
    if !matches!(map.get("blend"), Some(Value::List(_))) {
        return (false, vec![map]);
    }
    match map.get_mut("blend") {
        Some(Value::List(items)) => (true, items.iter_mut().filter_map(|c| if let Value::Table(c) = c { Some(c) } else { None }).collect()),
        _ => (true, Vec::new()),
    }
}

/// A component's window (centre, width), with `crate::value::objects`' defaults
/// where the file gives none.
pub(crate) fn component_window(map: &BTreeMap<String, Value>) -> (f64, f64) {
    let get = |key: &str, default: f32| map.get(key).and_then(|v| v.as_f64()).unwrap_or(default as f64);
    (get("window_center", DEFAULT_WINDOW_CENTER), get("window_width", DEFAULT_WINDOW_WIDTH))
}

/// Window centre and width of one component (a plain object or one `blend`
/// entry).
fn window_editor(ui: &mut egui::Ui, map: &mut BTreeMap<String, Value>) -> bool {
    let (mut center, mut width) = component_window(map);
    let speed = (width.abs() * 0.01).max(1e-3);
    let mut changed = false;
    ui.horizontal(|ui| {
        if ui.add(egui::DragValue::new(&mut center).speed(speed).prefix("window centre ")).changed() {
            map.insert("window_center".into(), Value::Float(center));
            changed = true;
        }
        // The width must stay positive (`crate::value::objects` rejects 0).
        if ui.add(egui::DragValue::new(&mut width).speed(speed).range(1e-6..=f64::MAX).prefix("width ")).changed() {
            map.insert("window_width".into(), Value::Float(width));
            changed = true;
        }
    });
    changed
}

fn param_widget(ui: &mut egui::Ui, p: &ParamSpec, v: Option<Value>) -> Option<Value> {
    let range = p.range.filter(|(a, b)| a.is_finite() && b.is_finite() && b - a <= 1e5);
    let mut out = None;
    ui.horizontal(|ui| match &p.ty {
        ParamType::F32 => {
            let mut x = v.as_ref().and_then(|v| v.as_f64()).unwrap_or(0.0);
            let r = match range {
                Some((a, b)) => ui.add(egui::Slider::new(&mut x, a..=b).text(&p.name)),
                None => {
                    let speed = (x.abs() * 0.01).max(0.01);
                    let r = ui.add(egui::DragValue::new(&mut x).speed(speed));
                    ui.label(&p.name);
                    r
                }
            };
            if r.on_hover_text(&p.doc).changed() {
                out = Some(Value::Float(x));
            }
        }
        ParamType::I32 | ParamType::U32 => {
            let mut x = v.as_ref().and_then(|v| v.as_f64()).unwrap_or(0.0) as i64;
            let lo = if p.ty == ParamType::U32 { 0 } else { i32::MIN as i64 };
            let r = match range {
                Some((a, b)) => ui.add(egui::Slider::new(&mut x, a as i64..=b as i64).text(&p.name)),
                None => {
                    let r = ui.add(egui::DragValue::new(&mut x).range(lo..=u32::MAX as i64));
                    ui.label(&p.name);
                    r
                }
            };
            if r.on_hover_text(&p.doc).changed() {
                out = Some(Value::Int(x));
            }
        }
        ParamType::Bool => {
            let mut b = matches!(v, Some(Value::Bool(true)));
            if ui.checkbox(&mut b, &p.name).on_hover_text(&p.doc).changed() {
                out = Some(Value::Bool(b));
            }
        }
        ParamType::Enum(choices) => {
            let cur = match &v {
                Some(Value::Str(s)) => s.clone(),
                _ => choices[0].clone(),
            };
            egui::ComboBox::from_label(&p.name).selected_text(&cur).show_ui(ui, |ui| {
                for c in choices {
                    if ui.selectable_label(*c == cur, c).clicked() && *c != cur {
                        out = Some(Value::Str(c.clone()));
                    }
                }
            });
        }
        ParamType::Vec2 | ParamType::Vec3 | ParamType::Vec4 => {
            let n = match p.ty {
                ParamType::Vec2 => 2,
                ParamType::Vec3 => 3,
                _ => 4,
            };
            let mut xs = v.as_ref().and_then(|v| v.as_f64_list()).unwrap_or_default();
            xs.resize(n, 0.0);
            let mut any = false;
            for x in xs.iter_mut() {
                any |= ui.add(egui::DragValue::new(x).speed(0.5).max_decimals(2)).changed();
            }
            ui.label(&p.name).on_hover_text(&p.doc);
            if any {
                out = Some(Value::List(xs.into_iter().map(Value::Float).collect()));
            }
        }
        ParamType::Path | ParamType::Str => {
            // Committed on Enter or when the field loses focus (a new file loads then).
            let id = ui.id().with(("param text", &p.name));
            let cur = match &v {
                Some(Value::Str(s)) => s.clone(),
                _ => String::new(),
            };
            let mut text = ui.data_mut(|d| d.get_temp::<String>(id)).unwrap_or_else(|| cur.clone());
            let r = ui.add(egui::TextEdit::singleline(&mut text).desired_width(150.0)).on_hover_text(&p.doc);
            ui.label(&p.name);
            if r.lost_focus() {
                ui.data_mut(|d| d.remove::<String>(id));
                if text != cur {
                    out = Some(Value::Str(text));
                }
            } else if r.has_focus() {
                ui.data_mut(|d| d.insert_temp(id, text));
            }
        }
        _ => {
            ui.label(format!("{}: {}", p.name, v.map(|v| v.to_string()).unwrap_or_default()));
        }
    });
    out
}
