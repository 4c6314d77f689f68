//! The node editor: the scene graph as egui-snarl nodes and wires. The
//! [`SceneGraph`] stays the model; the snarl is a view rebuilt from it when
//! the structure changes (positions are kept per node id). Adding a kind,
//! wiring and deleting edit the graph through [`add_node`], [`connect`] and
//! [`delete`] (also what tests call); the app then recompiles in the
//! background. A node with a diagnostic is drawn red with the message.

use crate::graph::{Node, NodeSpans, SceneGraph};
use crate::registry::{Registry, Stage};
use egui_snarl::ui::{PinInfo, SnarlStyle, SnarlViewer, SnarlWidget};
use egui_snarl::{InPin, NodeId, OutPin, Snarl};
use std::collections::BTreeMap;

/// Adds a node of `kind` with default parameters; returns its id.
pub fn add_node(g: &mut SceneGraph, kind: &str) -> u32 {
    let id = g.next_id();
    let _ = g.add_node(Node { id, kind: kind.to_string(), label: None, params: BTreeMap::new(), spans: NodeSpans::default() });
    id
}

/// Wires `from`'s output into `port` of `to` (replacing what a single port had).
pub fn connect(g: &mut SceneGraph, reg: &Registry, from: u32, to: u32, port: &str) {
    let multi = g.node(to).and_then(|n| reg.kind(&n.kind)).and_then(|k| k.input(port)).is_some_and(|p| p.multi);
    if !multi {
        g.disconnect(to, port);
    }
    g.connect(from, to, port);
}

/// Removes one wire `from` → `to.port`.
pub fn disconnect(g: &mut SceneGraph, from: u32, to: u32, port: &str) {
    let keep: Vec<u32> = g.inputs(to, port).into_iter().filter(|s| *s != from).collect();
    g.disconnect(to, port);
    for s in keep {
        g.connect(s, to, port);
    }
}

pub fn delete(g: &mut SceneGraph, id: u32) {
    g.remove_node(id);
}

/// Inserts `new` between `from` and each of its consumers' ports (e.g. a clip
/// node into a volume chain): from → new.in → old consumers.
pub fn insert_after(g: &mut SceneGraph, reg: &Registry, from: u32, new: u32) {
    for (c, port) in g.consumers(from) {
        if c == new {
            continue;
        }
        disconnect(g, from, c, &port);
        connect(g, reg, new, c, &port);
    }
    connect(g, reg, from, new, "in");
}

#[derive(Default)]
pub struct NodeEditor {
    snarl: Snarl<u32>,
    positions: BTreeMap<u32, egui::Pos2>,
    shown: Option<super::scene::StructureKey>,
}

struct Viewer<'a> {
    g: &'a mut SceneGraph,
    reg: &'a Registry,
    errors: &'a BTreeMap<u32, String>,
    changed: bool,
}

impl Viewer<'_> {
    fn kind(&self, id: u32) -> Option<&crate::registry::NodeKind> {
        self.g.node(id).and_then(|n| self.reg.kind(&n.kind))
    }
    fn port(&self, id: u32, i: usize) -> Option<String> {
        self.kind(id).and_then(|k| k.inputs.get(i)).map(|p| p.name.clone())
    }
}

impl SnarlViewer<u32> for Viewer<'_> {
    fn title(&mut self, id: &u32) -> String {
        match self.g.node(*id) {
            Some(n) => match &n.label {
                Some(l) => format!("{} {} ({l})", n.id, n.kind),
                None => format!("{} {}", n.id, n.kind),
            },
            None => format!("{id} (deleted)"),
        }
    }
    fn inputs(&mut self, id: &u32) -> usize {
        self.kind(*id).map_or(0, |k| k.inputs.len())
    }
    fn outputs(&mut self, id: &u32) -> usize {
        self.kind(*id).map_or(0, |k| k.output.is_some() as usize)
    }
    fn show_input(&mut self, pin: &InPin, ui: &mut egui::Ui, snarl: &mut Snarl<u32>) -> impl egui_snarl::ui::SnarlPin + 'static {
        let id = snarl[pin.id.node];
        if let Some(p) = self.kind(id).and_then(|k| k.inputs.get(pin.id.input)) {
            ui.label(format!("{}: {}{}", p.name, p.ty.name(), if p.multi { "…" } else { "" }));
        }
        PinInfo::circle().with_fill(egui::Color32::from_rgb(120, 170, 255))
    }
    fn show_output(&mut self, pin: &OutPin, ui: &mut egui::Ui, snarl: &mut Snarl<u32>) -> impl egui_snarl::ui::SnarlPin + 'static {
        let id = snarl[pin.id.node];
        if let Some(o) = self.kind(id).and_then(|k| k.output) {
            ui.label(o.name());
        }
        PinInfo::circle().with_fill(egui::Color32::from_rgb(255, 190, 90))
    }
    fn has_body(&mut self, id: &u32) -> bool {
        self.errors.contains_key(id)
    }
    fn show_body(&mut self, node: NodeId, _i: &[InPin], _o: &[OutPin], ui: &mut egui::Ui, snarl: &mut Snarl<u32>) {
        if let Some(e) = self.errors.get(&snarl[node]) {
            ui.set_max_width(260.0);
            ui.colored_label(egui::Color32::from_rgb(255, 110, 110), e);
        }
    }
    fn header_frame(&mut self, default: egui::Frame, node: NodeId, _i: &[InPin], _o: &[OutPin], snarl: &Snarl<u32>) -> egui::Frame {
        if self.errors.contains_key(&snarl[node]) { default.fill(egui::Color32::from_rgb(120, 30, 30)) } else { default }
    }
    fn connect(&mut self, from: &OutPin, to: &InPin, snarl: &mut Snarl<u32>) {
        let (a, b) = (snarl[from.id.node], snarl[to.id.node]);
        if let Some(port) = self.port(b, to.id.input) {
            connect(self.g, self.reg, a, b, &port);
            self.changed = true;
        }
    }
    fn disconnect(&mut self, from: &OutPin, to: &InPin, snarl: &mut Snarl<u32>) {
        let (a, b) = (snarl[from.id.node], snarl[to.id.node]);
        if let Some(port) = self.port(b, to.id.input) {
            disconnect(self.g, a, b, &port);
            self.changed = true;
        }
    }
    fn drop_inputs(&mut self, pin: &InPin, snarl: &mut Snarl<u32>) {
        let b = snarl[pin.id.node];
        if let Some(port) = self.port(b, pin.id.input) {
            self.g.disconnect(b, &port);
            self.changed = true;
        }
    }
    fn drop_outputs(&mut self, pin: &OutPin, snarl: &mut Snarl<u32>) {
        let a = snarl[pin.id.node];
        for (c, port) in self.g.consumers(a) {
            disconnect(self.g, a, c, &port);
        }
        self.changed = true;
    }
    fn has_graph_menu(&mut self, _pos: egui::Pos2, _snarl: &mut Snarl<u32>) -> bool {
        true
    }
    fn show_graph_menu(&mut self, pos: egui::Pos2, ui: &mut egui::Ui, snarl: &mut Snarl<u32>) {
        ui.label("Add node");
        for stage in Stage::ALL {
            let kinds: Vec<String> = self.reg.kinds().filter(|k| k.stage == stage).map(|k| k.name.clone()).collect();
            if kinds.is_empty() {
                continue;
            }
            ui.menu_button(stage.name(), |ui| {
                for k in kinds {
                    if ui.button(&k).clicked() {
                        let id = add_node(self.g, &k);
                        snarl.insert_node(pos, id);
                        self.changed = true;
                        ui.close();
                    }
                }
            });
        }
    }
    fn has_node_menu(&mut self, _id: &u32) -> bool {
        true
    }
    fn show_node_menu(&mut self, node: NodeId, _i: &[InPin], _o: &[OutPin], ui: &mut egui::Ui, snarl: &mut Snarl<u32>) {
        if ui.button("Delete").clicked() {
            delete(self.g, snarl[node]);
            snarl.remove_node(node);
            self.changed = true;
            ui.close();
        }
    }
}

impl NodeEditor {
    /// Rebuilds the snarl from the graph when the structure differs from what it shows.
    fn sync(&mut self, g: &SceneGraph, reg: &Registry) {
        let key = super::scene::structure_key(g);
        if self.shown.as_ref() == Some(&key) {
            return;
        }
        for (nid, pos, id) in self.snarl.nodes_pos_ids() {
            let _ = nid;
            self.positions.insert(*id, pos);
        }
        // Default layout: a column per depth from the sources.
        let mut depth: BTreeMap<u32, usize> = BTreeMap::new();
        for _ in 0..g.nodes().count() {
            for n in g.nodes() {
                let d = g.input_map(n.id).values().flatten().filter_map(|s| depth.get(s)).max().map_or(0, |d| d + 1);
                depth.insert(n.id, d);
            }
        }
        let mut rows: BTreeMap<usize, usize> = BTreeMap::new();
        let mut snarl = Snarl::new();
        let mut ids = BTreeMap::new();
        for n in g.nodes() {
            let d = depth.get(&n.id).copied().unwrap_or(0);
            let r = rows.entry(d).or_default();
            let pos = *self.positions.entry(n.id).or_insert(egui::pos2(d as f32 * 250.0, *r as f32 * 80.0));
            *r += 1;
            ids.insert(n.id, snarl.insert_node(pos, n.id));
        }
        for (from, to, port, _) in g.edge_list() {
            let Some(input) = g.node(to).and_then(|n| reg.kind(&n.kind)).and_then(|k| k.inputs.iter().position(|p| p.name == port)) else {
                continue;
            };
            if let (Some(a), Some(b)) = (ids.get(&from), ids.get(&to)) {
                snarl.connect(egui_snarl::OutPinId { node: *a, output: 0 }, egui_snarl::InPinId { node: *b, input });
            }
        }
        self.snarl = snarl;
        self.shown = Some(key);
    }

    /// Shows the editor; returns whether the graph's structure was edited.
    pub fn show(&mut self, ui: &mut egui::Ui, g: &mut SceneGraph, reg: &Registry, errors: &BTreeMap<u32, String>) -> bool {
        self.sync(g, reg);
        let mut v = Viewer { g, reg, errors, changed: false };
        let style = SnarlStyle::new();
        SnarlWidget::new().id_salt("volgraph nodes").style(style).show(&mut self.snarl, &mut v, ui);
        v.changed
    }
}
