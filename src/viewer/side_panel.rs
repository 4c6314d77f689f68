//! The left panel: per volume its visibility, the slice views' window/level
//! choice, its transfer-function editor over the histogram and its chain's
//! parameters (window, clip, shading, the segmented objects' list with each
//! object's tables, see [`Viewer::object_tables`]); then the global nodes and
//! the scene's step and field of view.

use super::app::Viewer;
use super::scene;
use super::tf_editor::{Histogram, TfParams};
use super::widgets::node_params;
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::value::Value;

impl Viewer {
    pub(super) fn side_panel(&mut self, ui: &mut egui::Ui) {
        let Some(mut g) = self.graph.take() else {
            ui.label("no case loaded");
            return;
        };
        let reg = self.reg.clone();
        let chains = scene::chains(&g, &reg);
        let in_chain: Vec<u32> = chains.iter().flat_map(|c| c.nodes.iter().copied().chain([c.volume])).collect();
        ui.heading("Volumes");
        for (i, ch) in chains.iter().enumerate() {
            let name = g.node(ch.volume).map(|n| n.label.clone().unwrap_or_else(|| format!("volume {}", n.id))).unwrap_or_default();
            egui::CollapsingHeader::new(&name).id_salt(("vol", ch.volume)).default_open(i == 0).show(ui, |ui| {
                ui.horizontal(|ui| {
                    if let Some(l) = ch.lut1d {
                        let mut visible = !self.hidden_opacity.contains_key(&l);
                        if ui.checkbox(&mut visible, "visible").changed() {
                            // Hiding is opacity 0 (a uniform), not a structural edit.
                            if visible {
                                let v = self.hidden_opacity.remove(&l).unwrap_or(Value::Float(1.0));
                                scene::set_param(&mut g, l, "opacity", v);
                            } else {
                                let v = scene::param(&g, &reg, l, "opacity").unwrap_or(Value::Float(1.0));
                                self.hidden_opacity.insert(l, v);
                                scene::set_param(&mut g, l, "opacity", Value::Float(0.0));
                            }
                            self.edited = true;
                        }
                    }
                    ui.radio_value(&mut self.wl_volume, i, "W/L in slices");
                });
                if let Some(l) = ch.lut1d
                    && let Some(vol) = self.loaded_volume(&g, ch.volume)
                {
                    let hist = Histogram::cached(&mut self.hists, &vol);
                    if self.tf_editors.entry(l).or_default().show(ui, &mut g, &reg, l, &vol, hist) {
                        self.edited = true;
                    }
                }
                let seg = scene::segmented(&g, &reg, ch);
                for id in ch.nodes.iter().copied().chain([ch.volume]) {
                    if node_params(ui, &mut g, &reg, id, &mut self.polygon_tool) {
                        self.edited = true;
                    }
                    // The objects' tables right below their list.
                    if let Some(seg) = seg.as_ref().filter(|s| s.node == id)
                        && self.object_tables(ui, &mut g, &reg, seg)
                    {
                        self.edited = true;
                    }
                }
            });
        }
        ui.separator();
        ui.heading("Global nodes");
        let globals: Vec<u32> = g.nodes().map(|n| n.id).filter(|id| !in_chain.contains(id)).collect();
        for id in globals {
            // A pass's capture view is parameters: copying the camera there is
            // an edit (the mask recomputes, no pipeline), saved with the case.
            if crate::mask::is_pass(&g, &reg, id)
                && ui.button("Capture mask from this view").on_hover_text("Copy the current camera into this node's capture view").clicked()
                && crate::mask::capture_view(&mut g, id)
            {
                self.edited = true;
            }
            if node_params(ui, &mut g, &reg, id, &mut self.polygon_tool) {
                self.edited = true;
            }
        }
        ui.separator();
        ui.heading("Scene");
        let mut step = g.scene.step;
        if ui.add(egui::Slider::new(&mut step, 0.05..=4.0).logarithmic(true).text("step")).changed() {
            g.scene.step = step;
            self.edited = true;
        }
        if g.camera.projection == crate::graph::Projection::Perspective {
            let mut fov = g.camera.fov_y;
            if ui.add(egui::Slider::new(&mut fov, 5.0..=120.0).text("fov_y")).changed() {
                g.camera.fov_y = fov;
                self.edited = true;
            }
        }
        if camera_and_stereo(ui, &mut g) {
            self.edited = true;
        }
        self.graph = Some(g);
    }

    /// A transfer-function editor per 1D table of a segmented chain's
    /// objects (a plain object's, each `blend` entry's), over the histogram
    /// of the data volume it reads; an edit rewrites that entry's `tf` and
    /// window keys. Returns whether one changed.
    fn object_tables(&mut self, ui: &mut egui::Ui, g: &mut SceneGraph, reg: &Registry, seg: &scene::Segmented) -> bool {
        let Some(Value::List(mut entries)) = scene::param(g, reg, seg.node, &seg.param) else { return false };
        let mut changed = false;
        for (k, entry) in entries.iter_mut().enumerate() {
            let Value::Table(map) = entry else { continue };
            let name = super::widgets::object_name(map, k);
            let (blended, components) = super::widgets::components_mut(map);
            for (c, comp) in components.into_iter().enumerate() {
                // 2D tables (`tf2d`) have no editor here.
                if comp.contains_key("tf2d") {
                    continue;
                }
                let input = comp.get("volume").and_then(|v| v.as_f64()).unwrap_or(0.0) as usize;
                let Some(node) = seg.inputs.get(input).copied().flatten() else { continue };
                let Some(vol) = self.loaded_volume(g, node) else { continue };
                let title = if blended { format!("{name}: table {c} (volume{input})") } else { format!("{name}: table") };
                egui::CollapsingHeader::new(title).id_salt(("object table", seg.node, k, c)).show(ui, |ui| {
                    let (window_center, window_width) = super::widgets::component_window(comp);
                    let tf = comp.get("tf").cloned().unwrap_or_else(|| Value::Str("gray".into()));
                    let mut p = TfParams { tf, window_center, window_width };
                    let hist = Histogram::cached(&mut self.hists, &vol);
                    let editor = self.object_tf_editors.entry((seg.node, k, c)).or_default();
                    if editor.edit(ui, reg, egui::Id::new(("object tf", seg.node, k, c)), &mut p, &vol, hist) {
                        comp.insert("tf".into(), p.tf);
                        comp.insert("window_center".into(), Value::Float(p.window_center));
                        comp.insert("window_width".into(), Value::Float(p.window_width));
                        changed = true;
                    }
                });
            }
        }
        changed && scene::set_param(g, seg.node, &seg.param, Value::List(entries))
    }
}

/// Navigation (orbit / fly, the endoscopic preset) and stereo output; all of
/// it camera and scene settings, so an edit writes a uniform and is saved
/// with the case. Returns whether one changed.
fn camera_and_stereo(ui: &mut egui::Ui, g: &mut SceneGraph) -> bool {
    use crate::graph::{Navigation, Projection, StereoMode};
    let mut changed = false;
    ui.horizontal(|ui| {
        ui.label("navigation");
        for (nav, name, tip) in [
            (Navigation::Orbit, "orbit", "drag orbits the target, the wheel dollies"),
            (Navigation::Fly, "fly", "W/A/S/D or arrows move the eye, Q/E down/up, drag looks around"),
        ] {
            if ui.selectable_label(g.camera.navigation == nav, name).on_hover_text(tip).clicked() && g.camera.navigation != nav {
                g.camera.navigation = nav;
                changed = true;
            }
        }
        if ui
            .button("endoscopic")
            .on_hover_text(format!("fly navigation, a {}° view, rays from 1 mm in front of the eye", crate::graph::ENDOSCOPIC_FOV_Y))
            .clicked()
        {
            g.camera = g.camera.endoscopic();
            changed = true;
        }
    });
    if g.camera.navigation == Navigation::Fly {
        let mut speed = g.camera.fly_speed.unwrap_or(0.0);
        if ui.add(egui::Slider::new(&mut speed, 0.0..=500.0).text("fly speed (mm/s, 0: auto)")).changed() {
            g.camera.fly_speed = (speed > 0.0).then_some(speed);
            changed = true;
        }
    }
    if g.camera.projection == Projection::Perspective {
        let mut near = g.camera.near;
        if ui.add(egui::Slider::new(&mut near, 0.1..=200.0).logarithmic(true).text("near (mm)")).changed() {
            g.camera.near = near;
            changed = true;
        }
        ui.horizontal(|ui| {
            ui.label("stereo");
            for mode in StereoMode::ALL {
                if ui.selectable_label(g.scene.stereo.mode == mode, mode.name()).clicked() && g.scene.stereo.mode != mode {
                    g.scene.stereo.mode = mode;
                    changed = true;
                }
            }
        });
        if g.scene.stereo.mode != StereoMode::Off {
            let st = &mut g.scene.stereo;
            changed |= ui.add(egui::Slider::new(&mut st.eye_separation, 1.0..=200.0).text("eye separation (mm)")).changed();
            let mut c = crate::encoding::stereo::convergence(&g.camera, st.convergence);
            if ui.add(egui::Slider::new(&mut c, 10.0..=2000.0).logarithmic(true).text("convergence (mm)")).changed() {
                st.convergence = Some(c);
                changed = true;
            }
        }
    }
    changed
}
