//! The scene graph: node instances (kind + parameter values) and the typed
//! edges between them, held in a petgraph `StableGraph` so node indices
//! survive edits. Node ids are the ones written in the graph file; new nodes
//! get the next free id. See [`file`] for the graph file format.

pub mod camera_path;
pub mod file;
mod set;
pub mod template;

pub use set::{SetError, apply_sets};

use crate::value::Value;
use petgraph::stable_graph::{NodeIndex, StableGraph};
use petgraph::visit::{EdgeRef, IntoEdgeReferences};
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A node instance.
#[derive(Debug, Clone)]
pub struct Node {
    pub id: u32,
    pub kind: String,
    pub label: Option<String>,
    /// Only the values the file gives; defaults come from the kind.
    pub params: BTreeMap<String, Value>,
    /// Where things are in the graph file, for diagnostics.
    pub spans: NodeSpans,
}

/// Equality ignores where the node was written.
impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id && self.kind == other.kind && self.label == other.label && self.params == other.params
    }
}

#[derive(Debug, Clone, Default)]
pub struct NodeSpans {
    pub node: Option<Range<usize>>,
    pub kind: Option<Range<usize>>,
    pub params: BTreeMap<String, Range<usize>>,
    /// For a parameter written as an inline list: the span of each entry
    /// (an object of an `objects` list), so a problem points at its line.
    pub items: BTreeMap<String, Vec<Range<usize>>>,
    pub inputs: BTreeMap<String, Range<usize>>,
}

/// An edge from a source node's output into `port` of the consumer; `slot`
/// orders the sources of a port that takes several.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Edge {
    pub port: String,
    pub slot: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Projection {
    Perspective,
    Orthographic,
}

/// How `render` and the viewer show the two eyes of a stereo pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StereoMode {
    /// One image from the camera.
    #[default]
    Off,
    /// The left eye in the left half of the image, the right eye in the
    /// right half, each half the width (cross-free viewing, 3D displays).
    SideBySide,
    /// Red from the left eye, green and blue from the right (red–cyan glasses).
    Anaglyph,
}

impl StereoMode {
    pub const ALL: [StereoMode; 3] = [StereoMode::Off, StereoMode::SideBySide, StereoMode::Anaglyph];

    /// The name the case file uses.
    pub fn name(self) -> &'static str {
        match self {
            StereoMode::Off => "off",
            StereoMode::SideBySide => "side-by-side",
            StereoMode::Anaglyph => "anaglyph",
        }
    }
}

/// Stereo output: two eyes from parallel-axis asymmetric frusta, drawn by
/// one compiled pipeline (only the `Frame` uniform differs per eye).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stereo {
    pub mode: StereoMode,
    /// Distance between the eyes (mm).
    pub eye_separation: f32,
    /// Distance from the eyes to the plane of zero parallax (mm); `None`:
    /// the camera's eye–target distance, so the target sits on the screen.
    pub convergence: Option<f32>,
}

impl Default for Stereo {
    fn default() -> Self {
        Stereo { mode: StereoMode::Off, eye_separation: 64.0, convergence: None }
    }
}

/// How the viewer's mouse and keys move the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Navigation {
    /// Drag orbits the eye around the target; the wheel dollies.
    #[default]
    Orbit,
    /// The eye moves (W/A/S/D, arrow keys, Q/E down/up) and drag turns the
    /// view about the eye (mouse-look): a fly-through, or an endoscope.
    Fly,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepUnit {
    Mm,
    /// A fraction of the smallest voxel spacing of the graph's volumes.
    Voxel,
}

/// Output and sampling settings. These are parameters too: editing them
/// writes a uniform, never rebuilds a pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub size: [u32; 2],
    /// Straight RGBA.
    pub background: [f32; 4],
    pub step: f32,
    pub step_unit: StepUnit,
    /// Length (mm) over which a transfer function's opacity is reached;
    /// opacity is corrected for the actual sample distance.
    pub opacity_unit: f32,
    /// Direction towards a fixed light (world), used by shading nodes in fixed mode.
    pub light: [f32; 3],
    /// Offset each pixel's samples along its ray by a per-pixel hash (a
    /// fraction of a step), which turns the wood-grain rings of binary shapes
    /// into fine noise. Off, samples sit at a + (k + ½)·step.
    pub jitter: bool,
    /// Jump over runs of samples that no chain can make visible (empty-space
    /// skipping, where every stage of the graph allows it). The image is the
    /// same either way; off is for tests that compare the two.
    pub skip: bool,
    pub stereo: Stereo,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            size: [256, 256],
            background: [0.0, 0.0, 0.0, 1.0],
            step: 0.5,
            step_unit: StepUnit::Voxel,
            opacity_unit: 1.0,
            light: [0.3, -1.0, 0.6],
            jitter: true,
            skip: true,
            stereo: Stereo::default(),
        }
    }
}

/// The camera, in world millimetres (RAS).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub projection: Projection,
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    /// Vertical field of view (degrees), perspective only.
    pub fov_y: f32,
    /// Visible height (mm) at any depth, orthographic only.
    pub ortho_height: f32,
    /// Visible width (mm), orthographic only; `None` follows the image's
    /// aspect ratio (set it for voxels that are not square in the view plane).
    pub ortho_width: Option<f32>,
    /// Distance (mm) from the eye to the near plane, where rays start: an
    /// eye inside a volume sees what lies beyond it.
    pub near: f32,
    /// Lens shift (off-axis projection): the image window moved by this
    /// fraction of its half width and half height. Stereo eyes use it; 0 is
    /// a centred view.
    pub shift: [f32; 2],
    pub navigation: Navigation,
    /// Fly-through speed (mm/s); `None`: a tenth of the scene's size per second.
    pub fly_speed: Option<f32>,
}

impl Camera {
    /// The endoscopic preset: a wide view (100°) from an eye that moves
    /// (fly navigation), rays from 1 mm in front of it.
    pub fn endoscopic(&self) -> Camera {
        Camera {
            projection: Projection::Perspective,
            fov_y: ENDOSCOPIC_FOV_Y,
            near: 1.0,
            shift: [0.0; 2],
            navigation: Navigation::Fly,
            ..self.clone()
        }
    }
}

/// The endoscopic preset's vertical field of view (degrees).
pub const ENDOSCOPIC_FOV_Y: f32 = 100.0;

impl Default for Camera {
    fn default() -> Self {
        Camera {
            projection: Projection::Perspective,
            eye: [0.0, -600.0, 0.0],
            target: [0.0; 3],
            up: [0.0, 0.0, 1.0],
            fov_y: 30.0,
            ortho_height: 250.0,
            ortho_width: None,
            near: 1.0,
            shift: [0.0; 2],
            navigation: Navigation::Orbit,
            fly_speed: None,
        }
    }
}

/// Spans of the scene and camera tables' values, for diagnostics.
#[derive(Debug, Clone, Default)]
pub struct SettingSpans(pub BTreeMap<String, Range<usize>>);

/// A whole case: settings, camera, nodes and edges.
#[derive(Debug, Clone)]
pub struct SceneGraph {
    /// The graph file (volume paths are relative to its folder).
    pub path: PathBuf,
    /// The file's text, when it was read from one (for diagnostics).
    pub source: Option<String>,
    pub scene: Scene,
    pub camera: Camera,
    pub graph: StableGraph<Node, Edge>,
    pub setting_spans: SettingSpans,
    ids: BTreeMap<u32, NodeIndex>,
    /// Problems found while building (duplicate ids, unknown sources), reported by `check`.
    pub(crate) build_problems: Vec<crate::diag::Diagnostic>,
}

impl PartialEq for SceneGraph {
    fn eq(&self, other: &Self) -> bool {
        self.scene == other.scene
            && self.camera == other.camera
            && self.nodes().collect::<Vec<_>>() == other.nodes().collect::<Vec<_>>()
            && self.edge_list() == other.edge_list()
    }
}

impl SceneGraph {
    pub fn new(path: impl Into<PathBuf>) -> SceneGraph {
        SceneGraph {
            path: path.into(),
            source: None,
            scene: Scene::default(),
            camera: Camera::default(),
            graph: StableGraph::new(),
            setting_spans: SettingSpans::default(),
            ids: BTreeMap::new(),
            build_problems: Vec::new(),
        }
    }

    /// The graph file's text under its path, for [`crate::diag::Diagnostics::render`]
    /// to show the lines diagnostics point at (empty for a graph built in memory).
    pub fn sources(&self) -> Vec<(PathBuf, String)> {
        self.source.iter().map(|s| (self.path.clone(), s.clone())).collect()
    }

    /// Adds a node; an id already in use is an error returned to the caller.
    pub fn add_node(&mut self, node: Node) -> Result<NodeIndex, Node> {
        if self.ids.contains_key(&node.id) {
            return Err(node);
        }
        let id = node.id;
        let ix = self.graph.add_node(node);
        self.ids.insert(id, ix);
        Ok(ix)
    }

    /// The next unused id.
    pub fn next_id(&self) -> u32 {
        self.ids.keys().next_back().map_or(1, |m| m + 1)
    }

    pub fn remove_node(&mut self, id: u32) -> Option<Node> {
        let ix = self.ids.remove(&id)?;
        self.graph.remove_node(ix)
    }

    /// Connects `from`'s output into `port` of `to`, after the port's existing sources.
    pub fn connect(&mut self, from: u32, to: u32, port: &str) -> bool {
        let (Some(&a), Some(&b)) = (self.ids.get(&from), self.ids.get(&to)) else { return false };
        let slot = self.graph.edges_directed(b, petgraph::Direction::Incoming).filter(|e| e.weight().port == port).count() as u32;
        self.graph.add_edge(a, b, Edge { port: port.to_string(), slot });
        true
    }

    /// Removes every edge into `port` of `to`.
    pub fn disconnect(&mut self, to: u32, port: &str) {
        let Some(&b) = self.ids.get(&to) else { return };
        let edges: Vec<_> =
            self.graph.edges_directed(b, petgraph::Direction::Incoming).filter(|e| e.weight().port == port).map(|e| e.id()).collect();
        for e in edges {
            self.graph.remove_edge(e);
        }
    }

    pub fn index(&self, id: u32) -> Option<NodeIndex> {
        self.ids.get(&id).copied()
    }
    pub fn node(&self, id: u32) -> Option<&Node> {
        self.index(id).and_then(|ix| self.graph.node_weight(ix))
    }
    pub fn node_mut(&mut self, id: u32) -> Option<&mut Node> {
        let ix = self.index(id)?;
        self.graph.node_weight_mut(ix)
    }

    /// Nodes in id order.
    pub fn nodes(&self) -> impl Iterator<Item = &Node> {
        self.ids.values().filter_map(|ix| self.graph.node_weight(*ix))
    }

    /// Sources of `port` of node `id`, in slot order.
    pub fn inputs(&self, id: u32, port: &str) -> Vec<u32> {
        let Some(ix) = self.index(id) else { return vec![] };
        let mut v: Vec<(u32, u32)> = self
            .graph
            .edges_directed(ix, petgraph::Direction::Incoming)
            .filter(|e| e.weight().port == port)
            .map(|e| (e.weight().slot, self.graph[e.source()].id))
            .collect();
        v.sort();
        v.into_iter().map(|(_, id)| id).collect()
    }

    /// Every input port of node `id` that has sources: port → sources in slot order.
    pub fn input_map(&self, id: u32) -> BTreeMap<String, Vec<u32>> {
        let mut ports: BTreeMap<String, Vec<u32>> = BTreeMap::new();
        if let Some(ix) = self.index(id) {
            for e in self.graph.edges_directed(ix, petgraph::Direction::Incoming) {
                ports.entry(e.weight().port.clone()).or_default();
            }
        }
        ports
            .into_keys()
            .map(|p| {
                let sources = self.inputs(id, &p);
                (p, sources)
            })
            .collect()
    }

    /// Consumers of node `id`'s output: (consumer id, port).
    pub fn consumers(&self, id: u32) -> Vec<(u32, String)> {
        let Some(ix) = self.index(id) else { return vec![] };
        let mut v: Vec<(u32, String)> = self
            .graph
            .edges_directed(ix, petgraph::Direction::Outgoing)
            .map(|e| (self.graph[e.target()].id, e.weight().port.clone()))
            .collect();
        v.sort();
        v
    }

    /// All edges as (from id, to id, port, slot), sorted.
    pub fn edge_list(&self) -> Vec<(u32, u32, String, u32)> {
        let mut v: Vec<_> = self
            .graph
            .edge_references()
            .map(|e| (self.graph[e.source()].id, self.graph[e.target()].id, e.weight().port.clone(), e.weight().slot))
            .collect();
        v.sort();
        v
    }

    /// Folder that relative paths in the graph are resolved against.
    pub fn base_dir(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new("."))
    }

    /// A path parameter resolved against the graph file's folder.
    pub fn resolve_path(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() { p.to_path_buf() } else { self.base_dir().join(p) }
    }
}
