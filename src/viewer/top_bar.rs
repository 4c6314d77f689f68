//! The top bar (open, save case, screenshot, the nodes toggle, status and
//! frame time), the keyboard shortcuts, and the camera moves they and the 3D
//! view's buttons share: the standard views and the reset. A requested
//! screenshot arrives as an egui event and is written here; for
//! `--screenshot` the views' layout is printed and the window closed.

use super::app::{Shot, Source, Viewer};
use super::camera::{self, StdView};
use super::slices::{self, Axis};
use crate::volume::Volume;
use std::path::PathBuf;
use std::sync::Arc;

impl Viewer {
    pub(super) fn handle_screenshot_events(&mut self, ctx: &egui::Context) {
        let Shot::Waiting(path, exit) = &self.shot else { return };
        let (path, exit) = (path.clone(), *exit);
        let img = ctx.input(|i| {
            i.raw.events.iter().find_map(|e| match e {
                egui::Event::Screenshot { image, .. } => Some(image.clone()),
                _ => None,
            })
        });
        let Some(img) = img else { return };
        let [w, h] = img.size;
        let bytes: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_srgba_unmultiplied()).collect();
        let res = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
            .ok_or_else(|| "bad screenshot size".to_string())
            .and_then(|i| crate::render::save_png(&i, &path).map_err(|e| e.to_string()));
        match &res {
            Ok(()) => self.status = format!("wrote {}", path.display()),
            Err(e) => self.status = e.clone(),
        }
        self.shot = Shot::None;
        if exit {
            if let Err(e) = res {
                eprintln!("{e}");
            } else {
                eprintln!("{}: {w}×{h}", path.display());
            }
            if let Some(e) = &self.error {
                eprintln!("{e}");
            }
            // Where the views are, in image pixels (for tests and scripts).
            let ppp = ctx.pixels_per_point();
            let px = |r: egui::Rect| {
                format!("{} {} {} {}", (r.left() * ppp) as i32, (r.top() * ppp) as i32, (r.width() * ppp) as i32, (r.height() * ppp) as i32)
            };
            eprintln!("layout 3d {}", px(self.view3d_rect));
            for a in Axis::ALL {
                eprintln!("layout {} {}", a.name(), px(self.slice_rects[a as usize]));
            }
            self.shot_done = true;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    pub(super) fn keys(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let pressed: Vec<egui::Key> = ctx.input(|i| {
            i.events
                .iter()
                .filter_map(|e| match e {
                    egui::Event::Key { key, pressed: true, .. } => Some(*key),
                    _ => None,
                })
                .collect()
        });
        // Flying, W/A/S/D move the eye (view3d_ui): the letters are not views then.
        let flying = self.graph.as_ref().is_some_and(|g| g.camera.navigation == crate::graph::Navigation::Fly);
        for k in pressed {
            let v = match k {
                _ if flying => None,
                egui::Key::A => Some(StdView::Anterior),
                egui::Key::P => Some(StdView::Posterior),
                egui::Key::L => Some(StdView::Left),
                egui::Key::R => Some(StdView::Right),
                egui::Key::S => Some(StdView::Superior),
                egui::Key::I => Some(StdView::Inferior),
                _ => None,
            };
            if let Some(v) = v {
                self.standard_view(v);
            }
            if k == egui::Key::Home {
                self.reset_view();
            }
        }
    }

    /// The diagonal (mm) of the box every loaded volume fits in: the scale of fly speeds.
    pub(super) fn scene_diagonal(&self) -> f32 {
        let vols: Vec<Arc<Volume>> = self.volumes.values().cloned().collect();
        let (lo, hi) = slices::bounds(&vols);
        (hi - lo).length() as f32
    }

    pub(super) fn standard_view(&mut self, v: StdView) {
        let vols: Vec<Arc<Volume>> = self.volumes.values().cloned().collect();
        let (lo, hi) = slices::bounds(&vols);
        if let Some(g) = self.graph.as_mut() {
            camera::standard(&mut g.camera, v, ((lo + hi) * 0.5).as_vec3());
            self.edited = true;
        }
    }

    pub(super) fn reset_view(&mut self) {
        if let Some(g) = self.graph.as_mut() {
            g.camera = self.initial_camera.clone();
            self.edited = true;
        }
    }

    pub(super) fn top_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.open_path).hint_text("graph.toml or volume files").desired_width(170.0));
            if ui.button("Open").clicked() && !self.open_path.trim().is_empty() {
                let paths: Vec<PathBuf> = self.open_path.split_whitespace().map(PathBuf::from).collect();
                self.open(Source::from_paths(&paths));
            }
            ui.separator();
            ui.add(egui::TextEdit::singleline(&mut self.save_path).desired_width(150.0));
            if ui.button("Save case").clicked() {
                let p = PathBuf::from(self.save_path.trim());
                self.status = match self.save_case(&p) {
                    Ok(()) => format!("saved {}", p.display()),
                    Err(e) => e,
                };
            }
            ui.separator();
            ui.add(egui::TextEdit::singleline(&mut self.shot_path).desired_width(110.0));
            if ui.button("Screenshot").clicked() {
                self.shot = Shot::Waiting(PathBuf::from(self.shot_path.trim()), false);
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Screenshot(egui::UserData::default()));
            }
            ui.separator();
            ui.checkbox(&mut self.show_nodes, "Nodes");
            ui.add(egui::DragValue::new(&mut self.opts.max_res).range(16..=2048).prefix("max res "));
        });
        ui.horizontal(|ui| {
            if let Some((what, _)) = &self.loading {
                ui.spinner();
                ui.label(format!("loading {what}…"));
            }
            if self.compile.is_some() {
                ui.spinner();
                ui.label("compiling…");
            }
            let size = self.core.lock().ok().and_then(|c| c.target.as_ref().map(|t| t.size)).unwrap_or([0, 0]);
            ui.label(format!("frame {:.0} ms · 3D {}×{} · pipelines built {}", self.frame_ms, size[0], size[1], self.pipeline_builds()));
            if !self.status.is_empty() {
                ui.label(&self.status);
            }
        });
        if let Some(e) = &self.error {
            ui.colored_label(egui::Color32::from_rgb(255, 120, 120), e.lines().take(6).collect::<Vec<_>>().join("\n"));
        }
    }
}
