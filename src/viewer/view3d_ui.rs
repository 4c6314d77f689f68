//! The 3D view's panel: the view buttons, orbit/pan/zoom on the graph's
//! camera, the image the paint callback ([`super::view3d`]) draws at a size
//! reduced while interacting, polygons drawn by clicks and their outlines,
//! and picking: the point under the pointer moves the crosshair and the
//! focus ([`Viewer::set_focus`], shared with the slice views).

use super::app::Viewer;
use super::camera::{self, StdView};
use super::scene;
use super::slices;
use super::view3d::RayCast;
use super::widgets::wheel;
use crate::volume::Volume;
use glam::DVec3;
use std::sync::Arc;

impl Viewer {
    pub(super) fn view3d(&mut self, ui: &mut egui::Ui, now: f64) {
        ui.horizontal(|ui| {
            if ui.button("Reset").on_hover_text("Home").clicked() {
                self.reset_view();
            }
            for (v, name) in StdView::ALL {
                if ui.button(name).on_hover_text(format!("view from {v:?} (key {name})")).clicked() {
                    self.standard_view(v);
                }
            }
        });
        let rect = ui.available_rect_before_wrap();
        self.view3d_rect = rect;
        let resp = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        if self.graph.is_none() {
            ui.painter().rect_filled(rect, 0.0, egui::Color32::BLACK);
            return;
        }
        // Interaction on the graph's camera.
        let diagonal = self.scene_diagonal();
        if let Some(g) = self.graph.as_mut() {
            let d = resp.drag_delta();
            let shift = ui.input(|i| i.modifiers.shift);
            let fly = g.camera.navigation == crate::graph::Navigation::Fly;
            let speed = camera::fly_speed(&g.camera, diagonal);
            if fly && (resp.hovered() || resp.dragged()) && !ui.ctx().egui_wants_keyboard_input() {
                let motion = ui.input(|i| camera::fly_keys(&i.keys_down) * i.stable_dt.min(0.1));
                if motion != glam::Vec3::ZERO {
                    camera::fly(&mut g.camera, motion * speed);
                    self.edited = true;
                    // Keep moving while the key is held.
                    ui.ctx().request_repaint();
                }
            }
            if d != egui::Vec2::ZERO {
                if fly && resp.dragged_by(egui::PointerButton::Primary) && !shift {
                    camera::look(&mut g.camera, d.x, d.y);
                } else if resp.dragged_by(egui::PointerButton::Primary) && !shift {
                    camera::orbit(&mut g.camera, d.x, d.y);
                } else {
                    camera::pan(&mut g.camera, d.x, d.y, rect.height());
                }
                self.edited = true;
            }
            if resp.hovered() {
                let s = wheel(ui);
                if s != 0.0 && fly {
                    // The wheel moves along the view in fly mode (a dolly would move the target too).
                    camera::fly(&mut g.camera, glam::Vec3::Z * s * 0.002 * speed);
                    self.edited = true;
                } else if s != 0.0 {
                    camera::zoom(&mut g.camera, (-s * 0.002).exp());
                    self.edited = true;
                }
            }
        }
        if self.polygon_tool.is_some() {
            self.draw_polygon(&resp, rect);
        } else if resp.double_clicked()
            && let Some(pos) = resp.interact_pointer_pos().or(resp.hover_pos())
        {
            self.pick(pos, rect);
        }
        // Shift + move: the probe, the lens and the focus follow the pointer
        // over the visible surface (Query tools §III-C: 2D → 3D mapping).
        if resp.hovered()
            && ui.input(|i| i.modifiers.shift && i.pointer.delta() != egui::Vec2::ZERO)
            && let Some(pos) = resp.hover_pos()
        {
            self.pick(pos, rect);
        }
        let interacting = now - self.last_interaction < 0.3 || resp.dragged();
        self.set_fast(interacting);
        // Target size: the view's pixels, capped, reduced while interacting.
        let ppp = ui.ctx().pixels_per_point();
        let (w, h) = (rect.width() * ppp, rect.height() * ppp);
        let cap = self.opts.max_res as f32 / w.max(h).max(1.0);
        let mut scale = cap.min(1.0);
        self.learn_frame_budget(ui);
        let budget = self.core.lock().map(|c| c.budget_px).unwrap_or(super::view3d::INITIAL_BUDGET_PX);
        if interacting {
            // Whole frames while dragging or editing, at the resolution the
            // budget of one UI frame allows (at most `interactive_scale`).
            let fits = (budget as f32 / (w * scale * h * scale).max(1.0)).sqrt();
            scale *= self.opts.interactive_scale.min(fits).max(0.05);
        }
        let size = [((w * scale).round() as u32).max(8), ((h * scale).round() as u32).max(8)];
        let mut need_callback = false;
        let own = self.core.lock().is_ok_and(|c| c.reads_back());
        if own {
            let frame = self.core.lock().ok().and_then(|mut c| c.draw_own(size));
            match frame {
                Some(Ok(img)) => {
                    let color = egui::ColorImage::from_rgba_unmultiplied([img.width() as usize, img.height() as usize], img.as_raw());
                    match &mut self.own_tex {
                        Some(t) => t.set(color, egui::TextureOptions::LINEAR),
                        None => self.own_tex = Some(ui.ctx().load_texture("volgraph view", color, egui::TextureOptions::LINEAR)),
                    }
                }
                Some(Err(e)) => self.error = Some(e.to_string()),
                None => {}
            }
        } else if let Ok(mut c) = self.core.lock() {
            // A still frame over the budget is refined band by band into the
            // second texture while the shown one keeps the last whole image.
            c.refine = !interacting && size[0] as u64 * size[1] as u64 > c.budget_px as u64;
            let mut new_view = if c.refine {
                c.ensure_back(size);
                c.target.is_none() && c.ensure_target(size)
            } else {
                c.refined_rows = None;
                c.ensure_target(size)
            };
            new_view |= std::mem::take(&mut c.swapped);
            if new_view && let Some(t) = &c.target {
                let mut r = self.rs.renderer.write();
                match self.tex_id {
                    Some(id) => r.update_egui_texture_from_wgpu_texture(&self.rs.device, &t.view, wgpu::FilterMode::Linear, id),
                    None => self.tex_id = Some(r.register_native_texture(&self.rs.device, &t.view, wgpu::FilterMode::Linear)),
                }
            }
            need_callback = c.dirty && c.prepared.is_some();
            if need_callback && c.refine {
                // The next band next frame.
                ui.ctx().request_repaint();
            }
        }
        self.drew_last_frame = need_callback;
        if need_callback {
            ui.painter().add(egui_wgpu::Callback::new_paint_callback(rect, RayCast(self.core.clone())));
        }
        if !self.core.lock().is_ok_and(|c| c.prepared.is_some()) {
            ui.painter().rect_filled(rect, 0.0, egui::Color32::BLACK);
            let msg = if self.loading.is_some() {
                "loading…"
            } else if self.compile.is_some() {
                "compiling…"
            } else {
                "no image: the graph does not compile (see the error above)"
            };
            ui.painter().text(rect.center(), egui::Align2::CENTER_CENTER, msg, egui::FontId::proportional(14.0), egui::Color32::LIGHT_GRAY);
            return;
        }
        let shown = if own { self.own_tex.as_ref().map(|t| t.id()) } else { self.tex_id };
        if let Some(id) = shown {
            ui.painter().image(id, rect, egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)), egui::Color32::WHITE);
        }
        self.polygon_outlines(ui, rect);
        // A volume drawn coarser than its file (the GPU memory budget, the
        // texture limit) must not pass for the full data.
        let notices = self.level_notices();
        if !notices.is_empty() {
            let text =
                egui::RichText::new(notices.join("\n")).color(egui::Color32::YELLOW).background_color(egui::Color32::from_black_alpha(180));
            let area = egui::Rect::from_min_max(rect.left_top() + egui::vec2(6.0, 6.0), rect.right_bottom() - egui::vec2(6.0, 6.0));
            ui.scope_builder(egui::UiBuilder::new().max_rect(area).layout(egui::Layout::top_down(egui::Align::LEFT)), |ui| {
                // Not selectable: a drag over the notice still turns the view.
                ui.add(egui::Label::new(text).wrap().selectable(false));
            });
        }
        if interacting {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(320));
        }
    }

    /// Learns the pixels one UI frame may draw from the frame that just
    /// ended, when it drew 3D work: a frame slower than ~40 ms shrinks the
    /// budget, one faster than ~25 ms grows it, so that UI frames take about
    /// 33 ms (`ViewerOptions::frame_budget_px` fixes it instead).
    fn learn_frame_budget(&mut self, ui: &egui::Ui) {
        let Ok(mut c) = self.core.lock() else { return };
        if let Some(fixed) = self.opts.frame_budget_px {
            c.budget_px = fixed.max(1);
            return;
        }
        if self.drew_last_frame {
            let ms = ui.input(|i| i.unstable_dt) * 1000.0;
            c.budget_px = super::view3d::next_budget(c.budget_px, ms);
        }
        // After learning from the last frame, which the previous structure drew.
        c.follow_structure();
    }

    /// With a polygon tool selected, a left click on the 3D view adds a
    /// vertex where it lands (normalized image coordinates: the image fills
    /// `rect`), a right click clears the polygon; drags still orbit. A
    /// polygon reaches the graph — a uniform write — once it has three
    /// vertices; it holds at most `POLYGON_MAX`.
    fn draw_polygon(&mut self, resp: &egui::Response, rect: egui::Rect) {
        let Some(tool) = self.polygon_tool.clone() else { return };
        let Some(g) = self.graph.as_mut() else { return };
        let current = scene::polygon(g, &self.reg, tool.0, &tool.1);
        // The draft leads only while it is too short for the graph (1–2
        // vertices); otherwise the graph's value (edited elsewhere, e.g. by
        // Clear) is the start.
        let draft = match &mut self.polygon_draft {
            Some((key, pts)) if *key == tool && (1..3).contains(&pts.len()) => pts,
            slot => &mut slot.insert((tool.clone(), current)).1,
        };
        let pos = resp.interact_pointer_pos().or(resp.hover_pos());
        if resp.secondary_clicked() {
            draft.clear();
            self.status = format!("cleared {}", tool.1);
        } else if resp.clicked()
            && let Some(p) = pos
        {
            if draft.len() >= crate::registry::POLYGON_MAX {
                self.status = format!("{} holds at most {} vertices", tool.1, crate::registry::POLYGON_MAX);
                return;
            }
            let u = ((p.x - rect.left()) / rect.width().max(1.0)).clamp(0.0, 1.0) as f64;
            let v = ((p.y - rect.top()) / rect.height().max(1.0)).clamp(0.0, 1.0) as f64;
            // Rounded so a saved case reads cleanly.
            draft.push([(u * 1e4).round() / 1e4, (v * 1e4).round() / 1e4]);
            self.status = format!("{}: {} vertices", tool.1, draft.len());
        } else {
            return;
        }
        if draft.is_empty() || draft.len() >= 3 {
            let v = scene::polygon_value(draft);
            self.edited |= scene::set_param(g, tool.0, &tool.1, v);
        }
    }

    /// Every polygon parameter's outline over the 3D view (the one being
    /// drawn in yellow, with its vertices so far).
    fn polygon_outlines(&self, ui: &egui::Ui, rect: egui::Rect) {
        let Some(g) = self.graph.as_ref() else { return };
        let to_screen = |p: &[f64; 2]| rect.min + egui::vec2(p[0] as f32 * rect.width(), p[1] as f32 * rect.height());
        for n in g.nodes() {
            let Some(kind) = self.reg.kind(&n.kind) else { continue };
            for p in kind.params.iter().filter(|p| p.ty == crate::registry::ParamType::Polygon) {
                let key = (n.id, p.name.clone());
                let active = self.polygon_tool.as_ref() == Some(&key);
                let pts = match &self.polygon_draft {
                    Some((k, d)) if active && *k == key => d.clone(),
                    _ => scene::polygon(g, &self.reg, n.id, &p.name),
                };
                let colour = if active { egui::Color32::YELLOW } else { egui::Color32::from_gray(160) };
                let screen: Vec<egui::Pos2> = pts.iter().map(to_screen).collect();
                let stroke = egui::Stroke::new(if active { 1.5 } else { 1.0 }, colour);
                if screen.len() >= 3 {
                    ui.painter().add(egui::Shape::closed_line(screen.clone(), stroke));
                } else if screen.len() == 2 {
                    ui.painter().line_segment([screen[0], screen[1]], stroke);
                }
                if active {
                    for s in &screen {
                        ui.painter().circle_filled(*s, 2.5, colour);
                    }
                }
            }
        }
    }

    /// Double-click (or Shift + move) on the 3D view: the point the pixel's
    /// ray makes its colour at, cast by the CPU reference exactly as the
    /// shader casts it (`reference::pick`: clips, cuts, registration,
    /// peeling, segmented objects, lenses), at the view's full size in
    /// points. The crosshair, the focus point (`control.point`) and the
    /// probe's and lens's centres move there.
    pub(super) fn pick(&mut self, pos: egui::Pos2, rect: egui::Rect) {
        self.pick_seq += 1;
        if self.pick_job.is_some() {
            // One pick at a time: this one starts when the running one ends
            // (whose result is then dropped: the pointer moved on). A newer
            // request replaces this one; none queue up.
            self.pick_wanted = Some((pos, rect, self.pick_seq));
            return;
        }
        self.start_pick(pos, rect, self.pick_seq);
    }

    /// Casts the pick's ray on a worker (the CPU reference, 50–90 ms on the
    /// shipped cases): the UI thread keeps drawing meanwhile.
    fn start_pick(&mut self, pos: egui::Pos2, rect: egui::Rect, seq: u64) {
        let Some(g) = self.graph.as_ref() else { return };
        let size = [rect.width().max(1.0) as u32, rect.height().max(1.0) as u32];
        let pixel = [(pos.x - rect.left()).max(0.0) as u32, (pos.y - rect.top()).max(0.0) as u32];
        // Side by side, the ray is the eye's whose half was clicked.
        let Ok((g, size, pixel)) = crate::encoding::stereo::frame_at(g, size, pixel) else { return };
        let (plan, vols) = {
            let Ok(core) = self.core.lock() else { return };
            let Some(p) = core.prepared.as_ref() else { return };
            (p.plan().clone(), p.volumes.clone())
        };
        let reg = self.reg.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        super::worker::spawn(move || {
            let refs: Vec<&Volume> = vols.iter().map(|v| v.as_ref()).collect();
            let r = crate::reference::pick(&g, &reg, &plan, &refs, size, pixel).map_err(|e| e.to_string());
            let _ = tx.send(r);
        });
        self.pick_job = Some(super::app::PickJob { seq, pos, rect, rx });
    }

    /// Applies a finished pick if it is still the latest one asked for, and
    /// starts the one waiting, if any.
    pub(super) fn poll_pick(&mut self) {
        let Some(job) = self.pick_job.as_ref() else { return };
        let r = match job.rx.try_recv() {
            Ok(r) => r,
            Err(std::sync::mpsc::TryRecvError::Empty) => return,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => Err("the pick's worker stopped".into()),
        };
        let Some(job) = self.pick_job.take() else { return };
        if job.seq == self.pick_seq {
            self.apply_pick(r, job.pos, job.rect);
        } else {
            self.picks_dropped += 1;
        }
        if let Some((pos, rect, seq)) = self.pick_wanted.take() {
            self.start_pick(pos, rect, seq);
        }
    }

    fn apply_pick(&mut self, r: Result<Option<glam::Vec3>, String>, pos: egui::Pos2, rect: egui::Rect) {
        match r {
            Ok(Some(p)) => {
                let p = p.as_dvec3();
                self.set_focus(p);
                self.status = format!("picked [{:.1}, {:.1}, {:.1}] mm", p.x, p.y, p.z);
            }
            Ok(None) => self.status = "nothing visible under the pointer".into(),
            // A kind the reference does not model (one from `--nodes`): an
            // approximate pick through the lut1d tables, said as such.
            Err(e) => match self.pick_by_tables(pos, rect) {
                Some(p) => {
                    self.set_focus(p);
                    self.status = format!("picked [{:.1}, {:.1}, {:.1}] mm (approximate: {e})", p.x, p.y, p.z);
                }
                None => self.status = format!("nothing visible under the pointer (approximate: {e})"),
            },
        }
    }

    /// The approximate pick for graphs the reference cannot cast: along the
    /// pixel's ray through the volumes' file affines (no clips, cuts or
    /// registration), the first sample whose lut1d opacity exceeds 0.1, or
    /// where the opacity accumulated front to back reaches ½.
    fn pick_by_tables(&self, pos: egui::Pos2, rect: egui::Rect) -> Option<DVec3> {
        let g = self.graph.as_ref()?;
        let mut layers = Vec::new();
        for ch in &scene::chains(g, &self.reg) {
            let Some(v) = self.loaded_volume(g, ch.volume) else { continue };
            let (Some(l), Some(tf)) = (ch.lut1d, scene::tf_points(g, &self.reg, ch)) else { continue };
            let op = scene::param_f64(g, &self.reg, l, "opacity").unwrap_or(1.0) as f32;
            let registration = scene::registration(g, &self.reg, ch);
            let w2v = v.world_to_voxel() * registration.inverse();
            layers.push((v.clone(), w2v, scene::window(g, &self.reg, ch, v.value_range()), tf, op, registration));
        }
        let vols: Vec<Arc<Volume>> = layers.iter().map(|l| l.0.clone()).collect();
        if vols.is_empty() {
            return None;
        }
        let (lo, hi) = slices::registered_bounds(layers.iter().map(|l| (l.0.as_ref(), l.5)));
        let refs: Vec<&Volume> = vols.iter().map(|v| v.as_ref()).collect();
        let size = [rect.width().max(1.0) as u32, rect.height().max(1.0) as u32];
        let at = [(pos.x - rect.left()).max(0.0), (pos.y - rect.top()).max(0.0)];
        let (eye, eye_size, pixel) = crate::encoding::stereo::frame_at(g, size, [at[0] as u32, at[1] as u32]).ok()?;
        let f = {
            let core = self.core.lock().ok()?;
            crate::encoding::frame_data(&eye, core.prepared.as_ref()?.plan(), &refs, eye_size)
        };
        // The pointer within the eye's frame, keeping its fraction of a pixel.
        let within = [pixel[0] as f32 + at[0].fract(), pixel[1] as f32 + at[1].fract()];
        let (o, d) = camera::pixel_ray(f.world_from_clip, within, [eye_size[0] as f32, eye_size[1] as f32]);
        let (o, d) = (o.as_dvec3(), d.as_dvec3());
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                if o[a] < lo[a] || o[a] > hi[a] {
                    return None;
                }
                continue;
            }
            let (u, w) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
            t0 = t0.max(u.min(w));
            t1 = t1.min(u.max(w));
        }
        let step = vols.iter().flat_map(|v| v.spacing).fold(f32::INFINITY, f32::min).max(0.1) as f64 * 0.5;
        let mut accumulated = 0.0f32;
        let mut t = t0;
        while t < t1 {
            let pt = o + d * t;
            for (v, w2v, (c, w), tf, op, _) in &layers {
                let Some(val) = slices::sample(v, w2v, pt) else { continue };
                let x = ((val as f64 - c) / w + 0.5).clamp(0.0, 1.0) as f32;
                let alpha = crate::registry::presets::eval_tf(tf, x)[3] * op;
                accumulated += (1.0 - accumulated) * alpha.clamp(0.0, 1.0);
                if alpha > 0.1 || accumulated >= 0.5 {
                    return Some(pt);
                }
            }
            t += step;
        }
        None
    }

    /// Moves the crosshair, the focus point and the probe's and lens's
    /// centres (each if the graph has one) to a picked point.
    pub(super) fn set_focus(&mut self, p: DVec3) {
        self.crosshair = p;
        let Some(g) = self.graph.as_mut() else { return };
        for (kind, param) in [("control.point", "pos"), ("modulate.probe", "center"), ("ray.lens", "center")] {
            if let Some(id) = scene::first_of_kind(g, kind) {
                scene::set_param(g, id, param, scene::vec3_value(p.as_vec3().to_array()));
                self.edited = true;
            }
        }
    }
}
