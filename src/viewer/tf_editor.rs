//! The transfer-function editor of a `classify.lut1d` node or of one
//! segmented object's table: control points (x across the window, opacity
//! up) over the volume's histogram, a colour per point, presets from the
//! modality files and colour maps, and the Gaussian-mixture auto TF
//! ([`crate::autotf`]). Edits write a table and its window (the node's `tf`,
//! `window_center` and `window_width` parameters, or the object entry's
//! keys of the same names): LUT rows and uniforms, never a new pipeline.

use super::scene;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::registry::presets::TfPoint;
use crate::value::Value;
use crate::volume::Volume;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Value histogram of a volume's first frame over its value range.
pub struct Histogram {
    pub lo: f64,
    pub hi: f64,
    pub counts: Vec<u32>,
}

impl Histogram {
    pub fn of(v: &Volume) -> Histogram {
        let (lo, hi) = v.value_range();
        let (lo, hi) = (lo as f64, (hi as f64).max(lo as f64 + 1e-9));
        let mut counts = vec![0u32; 256];
        for x in v.frame_f32(0) {
            if x.is_finite() {
                let b = (((x as f64 - lo) / (hi - lo)) * 255.0).clamp(0.0, 255.0) as usize;
                counts[b] += 1;
            }
        }
        Histogram { lo, hi, counts }
    }

    /// The histogram of `v` from `cache` (by source), counted again when the
    /// volume held there is not `v` itself: a recomputed mask or a reloaded
    /// file keeps its source but not its values.
    pub fn cached<'a>(cache: &'a mut BTreeMap<PathBuf, (Arc<Volume>, Histogram)>, v: &Arc<Volume>) -> &'a Histogram {
        let fresh = cache.get(&v.source).is_some_and(|(held, _)| Arc::ptr_eq(held, v));
        if !fresh {
            cache.insert(v.source.clone(), (v.clone(), Histogram::of(v)));
        }
        &cache[&v.source].1
    }
    fn at(&self, value: f64) -> u32 {
        if value < self.lo || value > self.hi {
            return 0;
        }
        self.counts[(((value - self.lo) / (self.hi - self.lo)) * 255.0).clamp(0.0, 255.0) as usize]
    }
}

/// Per-editor UI state.
#[derive(Default)]
pub struct TfEditor {
    pub log_scale: bool,
    pub selected: Option<usize>,
    pub classes: usize,
    pub message: Option<String>,
}

pub fn points_value(points: &[TfPoint]) -> Value {
    Value::List(
        points
            .iter()
            .map(|p| {
                let mut v = vec![Value::Float(p.x.clamp(0.0, 1.0) as f64)];
                v.extend(p.rgba.iter().map(|c| Value::Float(c.clamp(0.0, 1.0) as f64)));
                Value::List(v)
            })
            .collect(),
    )
}

/// What the editor edits: a table (a colour map or preset name, or points)
/// and the window of data values it spans.
#[derive(Debug, Clone, PartialEq)]
pub struct TfParams {
    pub tf: Value,
    pub window_center: f64,
    pub window_width: f64,
}

impl TfEditor {
    /// Shows the editor for node `id` (a classify.lut1d); returns whether a parameter changed.
    pub fn show(&mut self, ui: &mut egui::Ui, g: &mut SceneGraph, reg: &Registry, id: u32, vol: &Volume, hist: &Histogram) -> bool {
        let mut p = TfParams {
            tf: scene::param(g, reg, id, "tf").unwrap_or_else(|| Value::Str("gray".into())),
            window_center: scene::param_f64(g, reg, id, "window_center").unwrap_or(0.5),
            window_width: scene::param_f64(g, reg, id, "window_width").unwrap_or(1.0),
        };
        if !self.edit(ui, reg, egui::Id::new(("lut1d", id)), &mut p, vol, hist) {
            return false;
        }
        scene::set_param(g, id, "tf", p.tf);
        scene::set_param(g, id, "window_center", Value::Float(p.window_center));
        scene::set_param(g, id, "window_width", Value::Float(p.window_width));
        true
    }

    /// Shows the editor for the table `p` of volume `vol`; `salt` keeps its
    /// widgets apart from other editors'. Returns whether `p` changed.
    pub fn edit(&mut self, ui: &mut egui::Ui, reg: &Registry, salt: egui::Id, p: &mut TfParams, vol: &Volume, hist: &Histogram) -> bool {
        let mut changed = false;
        let Some(mut points) = scene::tf_source(&p.tf).and_then(|src| reg.resolve_tf(&src)) else {
            ui.colored_label(egui::Color32::LIGHT_RED, "the transfer function does not resolve");
            return false;
        };
        let c = p.window_center;
        let w = p.window_width.max(1e-9);

        let (rect, resp) = ui.allocate_exact_size(egui::vec2(ui.available_width().max(120.0), 90.0), egui::Sense::click_and_drag());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, egui::Color32::from_gray(25));
        // Histogram over the window, one bar per screen column group.
        let cols = 64;
        let max = (0..cols).map(|i| hist.at(c - w / 2.0 + w * (i as f64 + 0.5) / cols as f64)).max().unwrap_or(1).max(1);
        for i in 0..cols {
            let n = hist.at(c - w / 2.0 + w * (i as f64 + 0.5) / cols as f64);
            let f = if self.log_scale { ((n as f64).ln_1p() / (max as f64).ln_1p()) as f32 } else { n as f32 / max as f32 };
            let x0 = rect.left() + rect.width() * i as f32 / cols as f32;
            let x1 = rect.left() + rect.width() * (i + 1) as f32 / cols as f32;
            painter.rect_filled(
                egui::Rect::from_min_max(egui::pos2(x0, rect.bottom() - f * rect.height()), egui::pos2(x1, rect.bottom())),
                0.0,
                egui::Color32::from_gray(70),
            );
        }
        let to_screen =
            |p: &TfPoint| egui::pos2(rect.left() + p.x * rect.width(), rect.bottom() - p.rgba[3].clamp(0.0, 1.0) * rect.height());
        let line: Vec<egui::Pos2> = points.iter().map(to_screen).collect();
        painter.add(egui::Shape::line(line, egui::Stroke::new(1.5, egui::Color32::WHITE)));
        let mut hit = None;
        if let Some(pos) = resp.interact_pointer_pos().or(resp.hover_pos()) {
            hit = points.iter().position(|p| to_screen(p).distance(pos) < 7.0);
        }
        for (i, p) in points.iter().enumerate() {
            let col = egui::Color32::from_rgb((p.rgba[0] * 255.0) as u8, (p.rgba[1] * 255.0) as u8, (p.rgba[2] * 255.0) as u8);
            let stroke = if Some(i) == self.selected { egui::Color32::YELLOW } else { egui::Color32::WHITE };
            painter.circle(to_screen(p), 5.0, col, egui::Stroke::new(1.5, stroke));
        }
        let from_screen = |pos: egui::Pos2| {
            (((pos.x - rect.left()) / rect.width()).clamp(0.0, 1.0), ((rect.bottom() - pos.y) / rect.height()).clamp(0.0, 1.0))
        };
        if resp.drag_started() {
            self.selected = hit;
        }
        // The table may have changed under us (preset, auto TF, another edit).
        self.selected = self.selected.filter(|i| *i < points.len());
        if resp.dragged()
            && let (Some(i), Some(pos)) = (self.selected, resp.interact_pointer_pos())
        {
            let (x, a) = from_screen(pos);
            let lo = if i == 0 { 0.0 } else { points[i - 1].x };
            let hi = if i + 1 == points.len() { 1.0 } else { points[i + 1].x };
            points[i].x = x.clamp(lo, hi);
            points[i].rgba[3] = a;
            changed = true;
        }
        if resp.clicked()
            && let Some(pos) = resp.interact_pointer_pos()
        {
            match hit {
                Some(i) => self.selected = Some(i),
                None => {
                    // A new point on the curve's colour at that x.
                    let (x, a) = from_screen(pos);
                    let mut rgba = crate::registry::presets::eval_tf(&points, x);
                    rgba[3] = a;
                    let at = points.iter().position(|p| p.x > x).unwrap_or(points.len());
                    points.insert(at, TfPoint { x, rgba });
                    self.selected = Some(at);
                    changed = true;
                }
            }
        }
        if resp.secondary_clicked()
            && let Some(i) = hit
            && points.len() > 2
        {
            points.remove(i);
            self.selected = None;
            changed = true;
        }
        resp.on_hover_text("drag a point (x: value across the window, up: opacity); click to add, right-click to delete");

        ui.horizontal(|ui| {
            ui.checkbox(&mut self.log_scale, "log");
            if let Some(i) = self.selected.filter(|i| *i < points.len()) {
                let mut rgb = [points[i].rgba[0], points[i].rgba[1], points[i].rgba[2]];
                if ui.color_edit_button_rgb(&mut rgb).changed() {
                    points[i].rgba[..3].copy_from_slice(&rgb);
                    changed = true;
                }
                ui.label(format!("point {i}"));
            }
        });
        if changed {
            p.tf = points_value(&points);
        }
        ui.horizontal(|ui| {
            egui::ComboBox::from_id_salt(salt.with("tf preset")).selected_text("preset…").show_ui(ui, |ui| {
                for preset in reg.presets() {
                    if ui.selectable_label(false, format!("{} (modality)", preset.name)).clicked() {
                        p.tf = Value::Str(preset.name.clone());
                        (p.window_center, p.window_width) = match preset.auto_window {
                            Some((a, b)) => {
                                let q = crate::quicklook::percentiles(vol, &[a, b]);
                                ((q[0] + q[1]) / 2.0, (q[1] - q[0]).max(1e-6))
                            }
                            None => preset.window,
                        };
                        self.selected = None;
                        changed = true;
                    }
                }
                for m in reg.colormaps() {
                    if ui.selectable_label(false, &m.name).clicked() {
                        p.tf = Value::Str(m.name.clone());
                        self.selected = None;
                        changed = true;
                    }
                }
            });
            if self.classes < 2 {
                self.classes = 3;
            }
            ui.add(egui::DragValue::new(&mut self.classes).range(2..=4).suffix(" classes"));
            if ui.button("Auto TF").on_hover_text("fit a Gaussian mixture to the histogram (autotf)").clicked() {
                match crate::autotf::mask_values(vol, None)
                    .and_then(|v| crate::autotf::fit(&v, self.classes, &crate::autotf::FitOptions::default()))
                {
                    Ok(gmm) => {
                        let tf = crate::autotf::derive_tf(&gmm);
                        p.tf = points_value(&tf.points);
                        (p.window_center, p.window_width) = (tf.window_center, tf.window_width);
                        self.message = Some(format!("{} classes, thresholds {:?}", gmm.components.len(), tf.thresholds));
                        self.selected = None;
                        changed = true;
                    }
                    Err(e) => self.message = Some(format!("auto TF: {e}")),
                }
            }
        });
        if let Some(m) = &self.message {
            ui.small(m);
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn volume(values: Vec<f32>) -> Arc<Volume> {
        Arc::new(Volume {
            source: PathBuf::from("mask of 3"),
            dims: [values.len(), 1, 1],
            frames: 1,
            spacing: [1.0; 3],
            affine: glam::DMat4::IDENTITY,
            voxels: crate::volume::Voxels::F32(values),
            slope: 1.0,
            intercept: 0.0,
            kind_hint: crate::volume::ModalityHint::Unknown,
            notices: Vec::new(),
            range_cache: Default::default(),
        })
    }

    /// A recomputed mask keeps its source: its histogram is counted again.
    #[test]
    fn a_histogram_follows_the_volume_not_its_source() {
        let mut cache = BTreeMap::new();
        let before = volume(vec![0.0, 0.0, 0.0, 1.0]);
        let counts = Histogram::cached(&mut cache, &before).counts.clone();
        assert_eq!((counts[0], counts[255]), (3, 1));
        let after = volume(vec![0.0, 1.0, 1.0, 1.0]);
        let counts = Histogram::cached(&mut cache, &after).counts.clone();
        assert_eq!((counts[0], counts[255]), (1, 3), "the old mask's histogram was kept");
    }
}
