//! The three slice views: the layers they show (one per chain, label maps
//! over their anatomy), resampled by [`super::slices`] only when the
//! crosshair, a window, a table or a visibility changes; click/drag moves the
//! crosshair (Shift: the focus), the wheel steps through slices, right-drag
//! is window/level, and "clip here" sets the master clip plane.

use super::app::Viewer;
use super::scene;
use super::slices::{self, Axis};
use super::widgets::wheel;
use crate::value::Value;
use glam::DVec3;

impl Viewer {
    fn slice_layers(&self) -> Vec<slices::Layer> {
        let Some(g) = self.graph.as_ref() else { return Vec::new() };
        let mut out = Vec::new();
        for ch in scene::chains(g, &self.reg) {
            let Some(v) = self.loaded_volume(g, ch.volume) else { continue };
            let registration = scene::registration(g, &self.reg, &ch);
            // A label map: its objects' anatomy below, its objects' colours over it.
            if let Some(seg) = scene::segmented(g, &self.reg, &ch) {
                // In grey with the volume's own window (its modality's, else its
                // range): object windows are made for 3D tables, not for slices.
                if let Some(node) = seg.base()
                    && let Some(volume) = self.loaded_volume(g, node)
                {
                    let window = scene::volume_window(g, &self.reg, node, volume.value_range());
                    out.push(slices::Layer { volume, window, tf: None, visible: true, labels: None, registration });
                }
                let labels = Some(seg.label_colours(&self.reg));
                out.push(slices::Layer { volume: v, window: (0.0, 1.0), tf: None, visible: true, labels, registration });
                continue;
            }
            let visible = ch.lut1d.is_none_or(|l| !self.hidden_opacity.contains_key(&l));
            out.push(slices::Layer {
                window: scene::window(g, &self.reg, &ch, v.value_range()),
                tf: scene::tf_points(g, &self.reg, &ch),
                volume: v,
                visible,
                labels: None,
                registration,
            });
        }
        out
    }

    pub(super) fn slice_view(&mut self, ui: &mut egui::Ui, axis: Axis) {
        let ai = axis as usize;
        let has_plane = self.graph.as_ref().and_then(|g| scene::first_of_kind(g, "control.plane"));
        ui.horizontal(|ui| {
            ui.label(axis.name());
            if ui
                .add_enabled(has_plane.is_some(), egui::Button::new("clip here").small())
                .on_hover_text("set the master clip plane (control.plane) to this slice")
                .on_disabled_hover_text("the graph has no control.plane node")
                .clicked()
                && let (Some(id), Some(g)) = (has_plane, self.graph.as_mut())
            {
                let n = axis.basis().2;
                scene::set_param(g, id, "normal", scene::vec3_value(n.as_vec3().to_array()));
                scene::set_param(g, id, "point", scene::vec3_value(self.crosshair.as_vec3().to_array()));
                self.edited = true;
            }
        });
        let rect = ui.available_rect_before_wrap();
        self.slice_rects[ai] = rect;
        let resp = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        ui.painter().rect_filled(rect, 0.0, egui::Color32::BLACK);
        let layers = if ai == 0 { self.slice_layers() } else { Vec::new() };
        let key = if ai == 0 {
            let parts: Vec<String> = layers
                .iter()
                .map(|l| format!("{}{:?}{:?}{}{:?}{:?}", l.volume.source.display(), l.window, l.tf, l.visible, l.labels, l.registration))
                .collect();
            format!("{:?}{parts:?}", self.crosshair)
        } else {
            String::new()
        };
        if ai == 0 && key != self.slice_key {
            let b = slices::layer_bounds(&layers);
            for (k, a) in Axis::ALL.into_iter().enumerate() {
                if layers.is_empty() {
                    self.slices[k] = None;
                    continue;
                }
                let s = slices::resample(&layers, a, self.crosshair, b, 1.0);
                match &mut self.slices[k] {
                    Some((old, tex)) => {
                        tex.set(s.image.clone(), egui::TextureOptions::LINEAR);
                        *old = s;
                    }
                    None => {
                        let tex = ui.ctx().load_texture(format!("slice {}", a.name()), s.image.clone(), egui::TextureOptions::LINEAR);
                        self.slices[k] = Some((s, tex));
                    }
                }
            }
            self.slice_key = key;
        }
        let Some((slice, tex)) = &self.slices[ai] else { return };
        // Fit, keeping millimetres square.
        let [iw, ih] = slice.image.size;
        let s = (rect.width() / iw as f32).min(rect.height() / ih as f32);
        let img = egui::Rect::from_center_size(rect.center(), egui::vec2(iw as f32 * s, ih as f32 * s));
        ui.painter().image(tex.id(), img, egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)), egui::Color32::WHITE);
        let c = slice.pixel(self.crosshair);
        let cp = egui::pos2(img.left() + c[0] as f32 * s, img.top() + c[1] as f32 * s);
        let stroke = egui::Stroke::new(1.0, egui::Color32::from_rgba_unmultiplied(80, 255, 80, 160));
        ui.painter().line_segment([egui::pos2(img.left(), cp.y), egui::pos2(img.right(), cp.y)], stroke);
        ui.painter().line_segment([egui::pos2(cp.x, img.top()), egui::pos2(cp.x, img.bottom())], stroke);
        let to_world =
            |p: egui::Pos2, through: DVec3| slice.world([((p.x - img.left()) / s) as f64, ((p.y - img.top()) / s) as f64], through);
        let shift = ui.input(|i| i.modifiers.shift);
        if (resp.clicked() || resp.dragged_by(egui::PointerButton::Primary))
            && let Some(p) = resp.interact_pointer_pos()
        {
            let w = to_world(p, self.crosshair);
            if shift {
                self.set_focus(w);
            } else {
                self.crosshair = w;
            }
            // The slices are resampled at the start of the next frame.
            ui.ctx().request_repaint();
        }
        if resp.dragged_by(egui::PointerButton::Secondary) {
            let d = resp.drag_delta();
            self.window_level(d.x, d.y);
        }
        if resp.hovered() {
            let sc = wheel(ui);
            if sc != 0.0 {
                let n = axis.basis().2;
                let step = self.volumes.values().flat_map(|v| v.spacing).fold(f32::INFINITY, f32::min).clamp(0.1, 10.0) as f64;
                self.crosshair += n * sc.signum() as f64 * step;
                ui.ctx().request_repaint();
            }
        }
    }

    /// Right-drag in a slice: horizontal = width, vertical = level, of the
    /// chosen volume's lut1d window (both views and the 3D view follow).
    fn window_level(&mut self, dx: f32, dy: f32) {
        let Some(g) = self.graph.as_mut() else { return };
        let chains = scene::chains(g, &self.reg);
        let Some(ch) = chains.get(self.wl_volume).or(chains.first()) else { return };
        let Some(l) = ch.lut1d else { return };
        let (c, w) = (
            scene::param_f64(g, &self.reg, l, "window_center").unwrap_or(0.5),
            scene::param_f64(g, &self.reg, l, "window_width").unwrap_or(1.0),
        );
        let w2 = (w * (dx as f64 * 0.01).exp()).max(1e-6);
        let c2 = c - dy as f64 * w * 0.005;
        scene::set_param(g, l, "window_width", Value::Float(w2));
        scene::set_param(g, l, "window_center", Value::Float(c2));
        self.edited = true;
    }
}
