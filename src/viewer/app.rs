//! The viewer's state ([`Viewer`] and its helper types), its construction,
//! loading and installing a case, the background load and compile jobs,
//! pushing edits to the renderer, and the frame loop ([`Viewer::show`]) that
//! lays the panels out: the top bar on top (`top_bar`), volumes and global
//! nodes on the left (`side_panel`), the 3D view (`view3d_ui`) and the three
//! slice views (`slices_ui`) in the middle, the node editor at the bottom.

use super::node_editor::NodeEditor;
use super::scene::{self, StructureKey};
use super::slices::{self, Axis, Slice};
use super::tf_editor::{Histogram, TfEditor};
use super::view3d::Core;
use crate::diag::Diagnostics;
use crate::graph::{Camera, SceneGraph, file as graph_file};
use crate::quicklook::QuickLook;
use crate::registry::{ParamType, Registry};
use crate::render::{BuiltPipeline, Gpu, Renderer};
use crate::value::Value;
use crate::volume::Volume;
use glam::DVec3;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};

/// What to open.
#[derive(Debug, Clone)]
pub enum Source {
    /// A graph (case) file.
    Graph(PathBuf),
    /// Volume files with a quick-look graph, as `volgraph render FILE...`.
    Files(Vec<PathBuf>, QuickLook),
}

impl Source {
    /// A graph for one `.toml` path, quick look with default settings otherwise.
    pub fn from_paths(paths: &[PathBuf]) -> Source {
        if paths.len() == 1 && paths[0].extension().and_then(|e| e.to_str()) == Some("toml") {
            Source::Graph(paths[0].clone())
        } else {
            Source::Files(paths.to_vec(), default_quicklook())
        }
    }
}

pub fn default_quicklook() -> QuickLook {
    QuickLook {
        mode: crate::quicklook::Mode::Dvr,
        view: crate::quicklook::View::ThreeD,
        ortho: false,
        window: None,
        modality: None,
        size: None,
    }
}

#[derive(Debug, Clone)]
pub struct ViewerOptions {
    /// Longest side, in pixels, of a still 3D frame (software Vulkan is slow:
    /// keep it modest there).
    pub max_res: u32,
    /// Resolution factor while the view is being dragged or edited.
    pub interactive_scale: f32,
    /// Write the window's image here after `frames` frames and exit.
    pub screenshot: Option<PathBuf>,
    pub frames: u32,
    /// Draw the 3D view on a GPU device of its own, shown through a CPU copy
    /// of each frame, instead of on egui's device. The viewer switches to
    /// this by itself after a device loss (the lost device cannot come
    /// back); tests start with it so that a forced loss spares the device
    /// the test harness paints with.
    pub own_device: bool,
    /// Once loaded and settled, play this interaction for this many frames
    /// and print its UI-thread time per frame ([`super::script`]).
    pub script: Option<(super::script::Interaction, u32)>,
    /// Pixels one UI frame may draw, fixed (tests); `None`: learned from
    /// the frames' times (about 33 ms a frame).
    pub frame_budget_px: Option<u32>,
    /// GPU memory the case may take (`--gpu-memory`): over it, volumes are
    /// drawn at coarser levels, which the 3D view says.
    pub gpu_memory: Option<u64>,
}

impl Default for ViewerOptions {
    fn default() -> Self {
        ViewerOptions {
            max_res: 256,
            interactive_scale: 0.4,
            screenshot: None,
            frames: 3,
            own_device: false,
            script: None,
            frame_budget_px: None,
            gpu_memory: None,
        }
    }
}

/// A graph with its volumes, loaded off the UI thread, and its pipeline
/// built there (`None` where it does not compile: installing says why).
pub(super) struct Loaded {
    graph: SceneGraph,
    volumes: Vec<(PathBuf, Arc<Volume>)>,
    pipeline: Option<BuiltPipeline>,
}

/// What a worker gives the UI thread for a structural edit: the volume files
/// the new structure reads that were not loaded yet, and its pipeline unless
/// one was cached. Installing them is a few map inserts; the prepare that
/// follows on the UI thread only creates buffers and bind groups.
pub(super) struct Ready {
    volumes: Vec<(PathBuf, Arc<Volume>)>,
    pipeline: Option<BuiltPipeline>,
}

/// Why a worker's job failed: the graph's problems, or a file or GPU error.
pub(super) enum JobError {
    Graph(Diagnostics),
    Other(String),
}

/// The pipeline of a loaded case, built on `device` off the UI thread;
/// `None` where `g` does not compile or the build fails (the UI thread's
/// prepare then reports why).
fn build_off_thread(g: &SceneGraph, reg: &Registry, device: &wgpu::Device) -> Option<BuiltPipeline> {
    let compiled = crate::compile::compile(g, reg).ok()?;
    BuiltPipeline::build(device, &compiled).ok()
}

fn load(source: &Source, reg: &Registry, device: &wgpu::Device) -> Result<Loaded, String> {
    let (graph, mut volumes) = match source {
        Source::Graph(p) => {
            let g = graph_file::load(p).map_err(|d| d.render(&[]))?;
            (g, Vec::new())
        }
        Source::Files(files, q) => {
            let mut vols = Vec::new();
            for f in files {
                let abs = std::path::absolute(f).map_err(|e| format!("{}: {e}", f.display()))?;
                let v = crate::volume::load(&abs).map_err(|e| e.to_string())?;
                vols.push((abs, Arc::new(v)));
            }
            let refs: Vec<(PathBuf, &Volume)> = vols.iter().map(|(p, v)| (p.clone(), v.as_ref())).collect();
            let path = std::env::current_dir().map_err(|e| e.to_string())?.join("quicklook.toml");
            (crate::quicklook::build(&refs, q, reg, &path).map_err(|e| e.to_string())?, vols)
        }
    };
    for n in graph.nodes() {
        if let Some(Value::Str(f)) = n.params.get("file") {
            let p = graph.resolve_path(f);
            if !volumes.iter().any(|(q, _)| *q == p) {
                let v = crate::volume::load(&p).map_err(|e| format!("node {}: {e}", n.id))?;
                volumes.push((p, Arc::new(v)));
            }
        }
    }
    // A new viewer caches nothing yet; one that opens a second case may
    // have this structure, then adopting the build is a no-op.
    let pipeline = build_off_thread(&graph, reg, device);
    Ok(Loaded { graph, volumes, pipeline })
}

/// A pick being cast off the UI thread: its number (only the latest one
/// asked for is applied), where it was asked, and its result to come.
pub(super) struct PickJob {
    pub(super) seq: u64,
    pub(super) pos: egui::Pos2,
    pub(super) rect: egui::Rect,
    pub(super) rx: Receiver<Result<Option<glam::Vec3>, String>>,
}

/// A structural edit being checked, compiled, given its new volume files
/// and its pipeline off the UI thread.
type CompileJob = (SceneGraph, Receiver<Result<Ready, JobError>>);

/// A structural edit's work off the UI thread: check, compile, load the
/// volume files the renderer does not hold (`loaded`), build the pipeline
/// unless `hashes` has it.
fn prepare_off_thread(
    g: &SceneGraph,
    reg: &Registry,
    device: &wgpu::Device,
    loaded: &std::collections::BTreeSet<PathBuf>,
    hashes: &[String],
) -> Result<Ready, JobError> {
    crate::check::check(g, reg).map_err(JobError::Graph)?;
    let compiled = crate::compile::compile(g, reg).map_err(JobError::Graph)?;
    let mut volumes = Vec::new();
    for slot in &compiled.plan.volumes {
        let path = g.resolve_path(&slot.file);
        if !loaded.contains(&path) && !volumes.iter().any(|(p, _)| *p == path) {
            let v = crate::volume::load(&path).map_err(|e| JobError::Other(format!("node {}: {e}", slot.node)))?;
            volumes.push((path, Arc::new(v)));
        }
    }
    let pipeline = if hashes.contains(&compiled.plan.structure_hash) {
        None
    } else {
        Some(BuiltPipeline::build(device, &compiled).map_err(|e| JobError::Other(e.to_string()))?)
    };
    Ok(Ready { volumes, pipeline })
}

pub(super) enum Shot {
    None,
    /// Requested; the image arrives as an `egui::Event::Screenshot`.
    Waiting(PathBuf, bool),
}

/// A polygon being drawn, (node, parameter), and its vertices so far.
type PolygonDraft = ((u32, String), Vec<[f64; 2]>);

/// The viewer. [`Viewer::show`] draws it into any `Ui` (eframe's or a test
/// harness's); it renders with the `egui_wgpu::RenderState` it was made with.
/// Each panel is an `impl Viewer` block in a sibling module, hence the
/// `pub(super)` fields.
pub struct Viewer {
    pub(super) rs: egui_wgpu::RenderState,
    pub(super) reg: Arc<Registry>,
    pub(super) core: Arc<Mutex<Core>>,
    pub(super) opts: ViewerOptions,
    pub(super) loading: Option<(String, Receiver<Result<Loaded, String>>)>,
    pub(super) graph: Option<SceneGraph>,
    pub(super) initial_camera: Camera,
    pub(super) volumes: BTreeMap<PathBuf, Arc<Volume>>,
    /// Per volume source, the histogram and the volume it was counted from
    /// (a recomputed mask, a coarser level, a reload keep the source).
    pub(super) hists: BTreeMap<PathBuf, (Arc<Volume>, Histogram)>,
    pub(super) tex_id: Option<egui::TextureId>,
    pub(super) last_interaction: f64,
    /// The core draws the interactive version of the graph (see
    /// [`scene::while_interacting`]): smooth boundaries off while dragging.
    pub(super) fast: bool,
    /// Background check + compile of a structural edit.
    pub(super) compile: Option<CompileJob>,
    /// Structure of the graph the core draws / of the one being compiled.
    pub(super) drawn_key: Option<StructureKey>,
    pub(super) pending_key: Option<StructureKey>,
    pub(super) node_errors: BTreeMap<u32, String>,
    pub(super) error: Option<String>,
    pub(super) crosshair: DVec3,
    pub(super) slices: Vec<Option<(Slice, egui::TextureHandle)>>,
    /// What the slices were last resampled for (crosshair, windows, tables,
    /// visibility): camera moves leave it alone and cost nothing.
    pub(super) slice_key: String,
    pub(super) tf_editors: BTreeMap<u32, TfEditor>,
    /// Editors of segmented objects' tables: (node, entry, component).
    pub(super) object_tf_editors: BTreeMap<(u32, usize, usize), TfEditor>,
    pub(super) node_editor: NodeEditor,
    pub(super) show_nodes: bool,
    pub(super) wl_volume: usize,
    pub(super) open_path: String,
    pub(super) save_path: String,
    pub(super) shot_path: String,
    pub(super) frames: u64,
    pub(super) frame_ms: f32,
    pub(super) shot: Shot,
    pub(super) shot_done: bool,
    pub(super) view3d_rect: egui::Rect,
    pub(super) slice_rects: [egui::Rect; 3],
    pub(super) hidden_opacity: BTreeMap<u32, Value>,
    pub(super) status: String,
    /// Edits this frame: parameters/camera (uniform writes) or slices only.
    pub(super) edited: bool,
    /// The polygon parameter clicks on the 3D view draw (see [`Viewer::draw_polygon`]).
    pub(super) polygon_tool: super::widgets::PolygonTool,
    /// Its vertices so far: they reach the graph once there are three.
    pub(super) polygon_draft: Option<PolygonDraft>,
    /// The 3D view's image when the core draws on a device of its own.
    pub(super) own_tex: Option<egui::TextureHandle>,
    /// Device losses recovered from.
    pub(super) recoveries: u32,
    /// The pick being cast, the one waiting for it (the latest asked for
    /// meanwhile), the number of the latest asked for, and how many results
    /// came too late to show.
    pub(super) pick_job: Option<PickJob>,
    pub(super) pick_wanted: Option<(egui::Pos2, egui::Rect, u64)>,
    pub(super) pick_seq: u64,
    pub(super) picks_dropped: u64,
    /// The script being played (`ViewerOptions::script`), once started, and
    /// the input events it has for the next frame.
    pub(super) script: Option<super::script::Script>,
    pub(super) script_events: Vec<egui::Event>,
    /// The last UI frame drew 3D work (its time then teaches the budget).
    pub(super) drew_last_frame: bool,
}

/// The viewer's renderer on `gpu`: a mask recompute (a parameter edit)
/// draws at once, and its CPU copy for slices and picks arrives in a later
/// frame (`poll_masks`).
fn viewer_renderer(gpu: Gpu) -> Renderer {
    let mut renderer = Renderer::with_gpu(gpu);
    renderer.defer_mask_readback = true;
    renderer
}

impl Viewer {
    /// A viewer on eframe's (or a harness's) device; loading starts at once
    /// in the background.
    pub fn new(rs: egui_wgpu::RenderState, reg: Registry, source: Source, opts: ViewerOptions) -> Viewer {
        let own = if opts.own_device { Gpu::new().ok() } else { None };
        let own_device = own.is_some();
        let gpu = own.unwrap_or_else(|| Gpu::from_device(rs.device.clone(), rs.queue.clone(), rs.adapter.get_info()));
        let reg = Arc::new(reg);
        let mut renderer = viewer_renderer(gpu);
        renderer.budget = opts.gpu_memory;
        let mut core = Core::new(renderer, reg.clone());
        core.own_device = own_device;
        let core = Arc::new(Mutex::new(core));
        let mut v = Viewer {
            rs,
            reg,
            core,
            opts,
            loading: None,
            graph: None,
            initial_camera: Camera::default(),
            volumes: BTreeMap::new(),
            hists: BTreeMap::new(),
            tex_id: None,
            last_interaction: -10.0,
            fast: false,
            compile: None,
            drawn_key: None,
            pending_key: None,
            node_errors: BTreeMap::new(),
            error: None,
            crosshair: DVec3::ZERO,
            slices: vec![None, None, None],
            slice_key: String::new(),
            tf_editors: BTreeMap::new(),
            object_tf_editors: BTreeMap::new(),
            node_editor: NodeEditor::default(),
            show_nodes: true,
            wl_volume: 0,
            open_path: String::new(),
            save_path: String::new(),
            shot_path: "screenshot.png".into(),
            frames: 0,
            frame_ms: 0.0,
            shot: Shot::None,
            shot_done: false,
            view3d_rect: egui::Rect::NOTHING,
            slice_rects: [egui::Rect::NOTHING; 3],
            hidden_opacity: BTreeMap::new(),
            status: String::new(),
            edited: false,
            polygon_tool: None,
            polygon_draft: None,
            own_tex: None,
            recoveries: 0,
            pick_job: None,
            pick_wanted: None,
            pick_seq: 0,
            picks_dropped: 0,
            script: None,
            script_events: Vec::new(),
            drew_last_frame: false,
        };
        v.open(source);
        v
    }

    /// Starts loading `source` in a background thread (the current case keeps showing).
    pub fn open(&mut self, source: Source) {
        let (tx, rx) = channel();
        let reg = self.reg.clone();
        let Ok(device) = self.core.lock().map(|c| c.renderer.gpu.device.clone()) else { return };
        let what = match &source {
            Source::Graph(p) => p.display().to_string(),
            Source::Files(f, _) => f.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
        };
        super::worker::spawn(move || {
            let _ = tx.send(load(&source, &reg, &device));
        });
        self.loading = Some((what, rx));
    }

    // --- a small API for tests and the CLI ---

    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }
    /// Loading, compiling, or a 3D frame still to draw.
    pub fn is_busy(&self) -> bool {
        self.loading.is_some()
            || self.compile.is_some()
            || self.is_picking()
            || self
                .core
                .lock()
                .is_ok_and(|c| (c.dirty && c.prepared.is_some()) || c.prepared.as_ref().is_some_and(|p| p.masks_pending() > 0))
    }
    /// A pick is being cast (or waits for the one being cast).
    pub fn is_picking(&self) -> bool {
        self.pick_job.is_some() || self.pick_wanted.is_some()
    }
    /// The input events a script has for the next frame (the window's input
    /// hook, or a test harness, feeds them to egui).
    pub fn take_script_events(&mut self) -> Vec<egui::Event> {
        std::mem::take(&mut self.script_events)
    }
    /// The 3D view's shown frame, read back from its texture (tests).
    pub fn shown_frame(&self) -> Option<image::RgbaImage> {
        self.core.lock().ok()?.read_target()
    }
    /// A still frame is being refined band by band (the shown one is older).
    pub fn is_refining(&self) -> bool {
        self.core.lock().is_ok_and(|c| c.refine && c.dirty)
    }
    /// The most pixels one UI frame's 3D work drew so far.
    pub fn max_pixels_per_frame(&self) -> u64 {
        self.core.lock().map(|c| c.max_pixels_per_frame).unwrap_or(0)
    }
    /// Plays `interaction` for `frames` frames from the next frame on (as
    /// `ViewerOptions::script` does once loaded).
    pub fn play_script_now(&mut self, interaction: super::script::Interaction, frames: u32) {
        self.opts.script = Some((interaction, frames));
        self.script = None;
    }
    /// The script played or being played, with what it measured.
    pub fn script(&self) -> Option<&super::script::Script> {
        self.script.as_ref()
    }
    /// Pick results dropped because a newer pick was asked for meanwhile.
    pub fn picks_dropped(&self) -> u64 {
        self.picks_dropped
    }
    /// Of [`Viewer::pipeline_builds`], those built on a worker thread and
    /// adopted (all of them, unless a build failed there and was retried here).
    pub fn adopted_builds(&self) -> u64 {
        self.core.lock().map(|c| c.renderer.adopted_builds()).unwrap_or(0)
    }
    pub fn graph(&self) -> Option<&SceneGraph> {
        self.graph.as_ref()
    }
    /// Edits the model as a widget would (parameters, camera, or structure:
    /// which one is told apart by the structure key).
    pub fn edit(&mut self, f: impl FnOnce(&mut SceneGraph, &Registry)) {
        if let Some(g) = self.graph.as_mut() {
            f(g, &self.reg);
            self.edited = true;
            self.apply_edits(0.0);
        }
    }
    pub fn registry(&self) -> &Registry {
        &self.reg
    }
    /// The volumes the 3D view draws, per slot (masks as their CPU copies).
    pub fn drawn_volumes(&self) -> Vec<Arc<Volume>> {
        self.core.lock().ok().and_then(|c| c.prepared.as_ref().map(|p| p.volumes.clone())).unwrap_or_default()
    }
    /// What each volume slot of the 3D view holds on the GPU.
    pub fn gpu_memory(&self) -> Vec<crate::render::SlotMemory> {
        self.core.lock().ok().and_then(|c| c.prepared.as_ref().map(|p| p.gpu_memory())).unwrap_or_default()
    }
    /// The volumes the 3D view draws coarser than their files, and why (shown over the view).
    pub fn level_notices(&self) -> Vec<String> {
        self.core.lock().ok().and_then(|c| c.prepared.as_ref().map(|p| p.level_notices().to_vec())).unwrap_or_default()
    }
    /// Recomputed masks whose CPU copy has not arrived yet.
    pub fn masks_pending(&self) -> usize {
        self.core.lock().ok().and_then(|c| c.prepared.as_ref().map(|p| p.masks_pending())).unwrap_or(0)
    }
    pub fn pipeline_builds(&self) -> u64 {
        self.core.lock().map(|c| c.renderer.pipeline_builds()).unwrap_or(0)
    }
    /// Structure hash of the pipeline drawing now.
    pub fn structure_hash(&self) -> Option<String> {
        self.core.lock().ok()?.prepared.as_ref().map(|p| p.structure_hash().to_string())
    }
    /// Pixels of the 3D view's last target (reduced while interacting).
    pub fn render_size(&self) -> [u32; 2] {
        self.core
            .lock()
            .ok()
            .and_then(|c| if c.reads_back() { Some(c.own_size) } else { c.target.as_ref().map(|t| t.size) })
            .unwrap_or([0, 0])
    }
    /// Forces a GPU fault in the 3D view's renderer (tests: see
    /// [`crate::render::Fault`]) and asks for a new frame, where it happens.
    pub fn inject_fault(&self, fault: crate::render::Fault) {
        if let Ok(mut c) = self.core.lock() {
            c.renderer.gpu.inject(fault);
            c.invalidate();
        }
    }
    /// Device losses the viewer recovered from (each opened a new device).
    pub fn device_recoveries(&self) -> u32 {
        self.recoveries
    }
    pub fn frames_drawn(&self) -> u64 {
        self.core.lock().map(|c| c.drawn).unwrap_or(0)
    }
    /// Selects the polygon parameter clicks on the 3D view draw (the side
    /// panel's "draw:" selector), or none.
    pub fn set_polygon_tool(&mut self, tool: Option<(u32, String)>) {
        self.polygon_tool = tool;
    }
    pub fn polygon_tool(&self) -> Option<&(u32, String)> {
        self.polygon_tool.as_ref()
    }
    pub fn view3d_rect(&self) -> egui::Rect {
        self.view3d_rect
    }
    pub fn slice_rect(&self, axis: Axis) -> egui::Rect {
        self.slice_rects[axis as usize]
    }
    /// The last resampled slice of `axis` (its image and world mapping).
    pub fn slice(&self, axis: Axis) -> Option<&Slice> {
        self.slices[axis as usize].as_ref().map(|(s, _)| s)
    }
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }
    pub fn node_errors(&self) -> &BTreeMap<u32, String> {
        &self.node_errors
    }
    /// The status line (last pick, save, screenshot).
    pub fn status(&self) -> &str {
        &self.status
    }
    pub fn crosshair(&self) -> DVec3 {
        self.crosshair
    }
    /// Renders the drawn graph offscreen (same renderer, same pipeline).
    pub fn render_image(&self, size: [u32; 2]) -> Result<image::RgbaImage, String> {
        let c = self.core.lock().map_err(|e| e.to_string())?;
        match (&c.prepared, &c.graph) {
            (Some(p), Some(g)) => c.renderer.render_view(p, g, size).map_err(|e| e.to_string()),
            _ => Err("nothing loaded".into()),
        }
    }

    /// Saves the case (graph, every parameter, camera) atomically; volume
    /// paths are rewritten relative to the new file's folder.
    pub fn save_case(&mut self, path: &Path) -> Result<(), String> {
        let g = self.graph.as_ref().ok_or("nothing loaded")?;
        let mut out = g.clone();
        let abs_path = std::path::absolute(path).map_err(|e| e.to_string())?;
        let dir = abs_path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let ids: Vec<u32> = out.nodes().map(|n| n.id).collect();
        for id in ids {
            let Some(kind) = out.node(id).and_then(|n| self.reg.kind(&n.kind)).cloned() else { continue };
            for p in kind.params.iter().filter(|p| p.ty == ParamType::Path) {
                if let Some(Value::Str(f)) = out.node(id).and_then(|n| n.params.get(&p.name)).cloned() {
                    let abs = std::path::absolute(g.resolve_path(&f)).map_err(|e| e.to_string())?;
                    let rel = crate::quicklook::relative_to(&abs, &dir);
                    scene::set_param(&mut out, id, &p.name, Value::Str(rel.to_string_lossy().replace('\\', "/")));
                }
            }
        }
        out.path = abs_path.clone();
        graph_file::save(&out, &abs_path).map_err(|e| format!("{}: cannot write: {e}", path.display()))
    }

    // --- model → renderer ---

    fn install(&mut self, l: Loaded) {
        if let Ok(mut c) = self.core.lock() {
            for (p, v) in &l.volumes {
                c.renderer.volumes.insert(p.clone(), v.clone());
            }
            if let Some(built) = l.pipeline {
                c.renderer.adopt(built);
            }
        }
        self.volumes = l.volumes.into_iter().collect();
        let vols: Vec<Arc<Volume>> = self.volumes.values().cloned().collect();
        let (lo, hi) = slices::bounds(&vols);
        self.crosshair = (lo + hi) * 0.5;
        self.initial_camera = l.graph.camera.clone();
        self.save_path = l.graph.path.display().to_string();
        self.node_errors.clear();
        self.error = None;
        self.drawn_key = None;
        self.pending_key = None;
        self.compile = None;
        self.tf_editors.clear();
        self.object_tf_editors.clear();
        self.hidden_opacity.clear();
        self.node_editor = NodeEditor::default();
        self.sync_now(l.graph.clone());
        self.graph = Some(l.graph);
    }

    /// Brings the core to `g` now (compiling and building a pipeline if the
    /// structure is new); on failure the core keeps its last good graph.
    fn sync_now(&mut self, g: SceneGraph) {
        let key = scene::structure_key(&g);
        let core = self.core.clone();
        let Ok(mut guard) = core.lock() else { return };
        let c = &mut *guard;
        let reg = c.reg.clone();
        // `sync` replaces `prepared` only on success: on failure the last
        // good one stays and keeps drawing.
        match c.renderer.sync(&mut c.prepared, &g, &reg) {
            Ok(()) => {
                c.graph = Some(g);
                c.invalidate();
                drop(guard);
                self.drawn_key = Some(key);
                self.node_errors.clear();
                self.error = None;
                self.refresh_volumes();
            }
            Err(e) => {
                drop(guard);
                self.report(e);
            }
        }
    }

    /// Switches the drawn graph between its interactive version (smooth
    /// boundaries off, [`scene::while_interacting`]) and the full one: a
    /// uniform write through `sync`, never a pipeline build.
    pub(super) fn set_fast(&mut self, fast: bool) {
        if fast == self.fast {
            return;
        }
        self.fast = fast;
        // Only a graph whose structure the core already draws: anything else
        // is (being) compiled in the background.
        let Some(g) = self.graph.as_ref().filter(|g| Some(scene::structure_key(g)) == self.drawn_key) else { return };
        let g = if fast { scene::while_interacting(g) } else { Some(g.clone()) };
        let Some(g) = g else { return };
        let Ok(mut guard) = self.core.lock() else { return };
        let c = &mut *guard;
        let reg = c.reg.clone();
        if c.prepared.is_some() && c.renderer.sync(&mut c.prepared, &g, &reg).is_ok() {
            c.graph = Some(g);
            c.invalidate();
            drop(guard);
            // The model is drawn now: an error an earlier sync of it left
            // (say, memory that ran out and has since been freed) is stale.
            self.error = None;
            self.node_errors.clear();
            self.refresh_volumes();
        }
    }

    /// The loaded volume of volume node `node` of `g` (its `file`), if any.
    pub(super) fn loaded_volume(&self, g: &SceneGraph, node: u32) -> Option<Arc<Volume>> {
        let Some(Value::Str(f)) = scene::param(g, &self.reg, node, "file") else { return None };
        self.volumes.get(&g.resolve_path(&f)).cloned()
    }

    /// Volumes the renderer loaded for the current graph (a new `volume`
    /// node or `file`), for the slice views, histograms and picking.
    fn refresh_volumes(&mut self) {
        let vols: Vec<Arc<Volume>> = self.core.lock().ok().and_then(|c| c.prepared.as_ref().map(|p| p.volumes.clone())).unwrap_or_default();
        for v in vols {
            // Replaced, not only added: a recomputed mask keeps its source.
            self.volumes.insert(v.source.clone(), v);
        }
    }

    /// Takes the CPU copies of recomputed masks that arrived (the slices
    /// and picks read them); asks for another frame while any is coming.
    fn poll_masks(&mut self, ctx: &egui::Context) {
        let arrived = {
            let Ok(mut guard) = self.core.lock() else { return };
            let c = &mut *guard;
            let Some(p) = c.prepared.as_mut() else { return };
            if p.masks_pending() == 0 {
                return;
            }
            ctx.request_repaint();
            c.renderer.finish_masks(p, false)
        };
        match arrived {
            Ok(0) => {}
            Ok(_) => self.refresh_volumes(),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// After a device loss: opens a new device, moves the loaded volumes to
    /// a renderer on it, and brings it to the last good graph; the 3D view
    /// then shows CPU copies of its frames (the lost device, egui's or not,
    /// draws nothing more).
    fn recover_device(&mut self, why: &str) {
        let gpu = match Gpu::new() {
            Ok(g) => g,
            Err(e) => {
                self.error = Some(format!("the GPU device was lost ({why}) and no new one opens: {e}"));
                return;
            }
        };
        let described = gpu.describe();
        let last_good = {
            let Ok(mut c) = self.core.lock() else { return };
            let mut renderer = viewer_renderer(gpu);
            renderer.volumes = std::mem::take(&mut c.renderer.volumes);
            renderer.budget = c.renderer.budget;
            c.renderer = renderer;
            c.prepared = None;
            c.target = None;
            c.own_device = true;
            c.invalidate();
            c.graph.take()
        };
        self.tex_id = None;
        self.recoveries += 1;
        self.error = None;
        if let Some(g) = last_good.or_else(|| self.graph.clone()) {
            self.sync_now(g);
        }
        self.status = format!("the GPU device was lost ({why}); the 3D view draws on a new device ({described})");
    }

    fn report(&mut self, e: crate::render::RenderError) {
        match e {
            crate::render::RenderError::Graph(d) => self.report_diags(&d),
            other => self.error = Some(other.to_string()),
        }
    }

    fn report_diags(&mut self, d: &Diagnostics) {
        self.node_errors.clear();
        for x in d.iter() {
            if let Some(n) = x.node {
                let e = self.node_errors.entry(n).or_default();
                if !e.is_empty() {
                    e.push('\n');
                }
                e.push_str(&format!("{}: {}", x.code, x.message));
            }
        }
        // One line per problem (the terminal rendering's box drawing has no glyphs in egui's fonts).
        let lines: Vec<String> = d
            .iter()
            .map(|x| match x.node {
                Some(n) => format!("error[{}] (node {n}): {}", x.code, x.message),
                None => format!("error[{}]: {}", x.code, x.message),
            })
            .collect();
        self.error = Some(lines.join("\n"));
    }

    /// Pushes this frame's edits to the renderer: structure → background
    /// compile; parameters/camera → a uniform write (no pipeline).
    fn apply_edits(&mut self, now: f64) {
        if !self.edited {
            return;
        }
        self.edited = false;
        self.last_interaction = now;
        let Some(g) = self.graph.clone() else { return };
        let key = scene::structure_key(&g);
        if Some(&key) == self.drawn_key.as_ref() && self.compile.is_none() {
            let Ok(mut guard) = self.core.lock() else { return };
            let c = &mut *guard;
            let reg = c.reg.clone();
            // Same structure: `sync` checks, finds the plan unchanged and
            // calls `update` (uniforms and LUT rows, no pipeline); a new
            // volume file reloads its texture, still without a pipeline.
            // An edit is an interaction: costly refinements stay off.
            self.fast = true;
            let g = scene::while_interacting(&g).unwrap_or(g);
            let res = c.renderer.sync(&mut c.prepared, &g, &reg);
            match &res {
                Ok(()) => c.graph = Some(g),
                Err(_) => {
                    if let Some(old) = c.graph.as_mut() {
                        old.camera = g.camera.clone();
                        old.scene = g.scene.clone();
                    }
                }
            }
            c.invalidate();
            drop(guard);
            match res {
                Ok(()) => {
                    self.error = None;
                    self.node_errors.clear();
                    self.refresh_volumes();
                }
                Err(e) => self.report(e),
            }
            return;
        }
        // Structure differs: draw the last good graph with the new camera meanwhile.
        if let Ok(mut c) = self.core.lock() {
            if let Some(old) = c.graph.as_mut() {
                old.camera = g.camera.clone();
                old.scene = g.scene.clone();
            }
            c.invalidate();
        }
        if Some(&key) != self.pending_key.as_ref() {
            let (tx, rx) = channel();
            let reg = self.reg.clone();
            let gc = g.clone();
            // What the renderer has, so the worker loads and builds only what is new.
            let Ok((device, loaded, hashes)) = self.core.lock().map(|c| {
                let hashes: Vec<String> = c.renderer.pipeline_hashes();
                (c.renderer.gpu.device.clone(), c.renderer.volumes.paths(), hashes)
            }) else {
                return;
            };
            super::worker::spawn(move || {
                let _ = tx.send(prepare_off_thread(&gc, &reg, &device, &loaded, &hashes));
            });
            self.compile = Some((g, rx));
            self.pending_key = Some(key);
        }
    }

    fn poll_background(&mut self) {
        if let Some((_, rx)) = &self.loading
            && let Ok(r) = rx.try_recv()
        {
            self.loading = None;
            match r {
                Ok(l) => self.install(l),
                Err(e) => self.error = Some(e),
            }
        }
        if let Some((g, rx)) = &self.compile
            && let Ok(r) = rx.try_recv()
        {
            let g = g.clone();
            self.compile = None;
            self.pending_key = None;
            match r {
                Ok(ready) => {
                    // Compiled, its volumes loaded and its pipeline built:
                    // adopting them is all that is left on this thread, then
                    // a prepare of the latest model (which may have new
                    // parameter values) that builds nothing.
                    if let Ok(mut c) = self.core.lock() {
                        for (p, v) in ready.volumes {
                            c.renderer.volumes.insert(p, v);
                        }
                        if let Some(built) = ready.pipeline {
                            c.renderer.adopt(built);
                        }
                    }
                    let latest = self.graph.clone().unwrap_or(g);
                    self.sync_now(latest);
                    self.edited = true;
                }
                Err(JobError::Graph(d)) => self.report_diags(&d),
                Err(JobError::Other(e)) => self.error = Some(e),
            }
        }
    }

    /// Plays `ViewerOptions::script` once the case has loaded and settled:
    /// this frame's edits or next frame's events, and the frame's time.
    fn play_script(&mut self, ctx: &egui::Context) {
        use super::script::{Interaction, Script};
        let Some((interaction, frames)) = self.opts.script else { return };
        if self.script.is_none() {
            let settled = self.graph.is_some() && !self.is_busy() && self.frames >= self.opts.frames as u64;
            if !settled {
                return;
            }
            self.script = Some(Script::new(interaction, frames));
        }
        let Some(script) = self.script.as_mut() else { return };
        if script.done() {
            return;
        }
        let k = script.frame_started();
        let done = script.done();
        self.script_events = script.events(k, self.view3d_rect);
        if let Some(g) = self.graph.as_mut() {
            match interaction {
                Interaction::Slider => {
                    if let Some(l) = scene::first_of_kind(g, "classify.lut1d") {
                        let v = 0.2 + 0.6 * (k as f64 * 0.3).sin().abs();
                        scene::set_param(g, l, "opacity", Value::Float(v));
                        self.edited = true;
                    }
                }
                Interaction::Structural if k % 4 == 0 => {
                    let kinds = ["composite.mip", "composite.minip", "composite.average", "composite.front_to_back"];
                    let composite = g.nodes().find(|n| n.kind.starts_with("composite.")).map(|n| n.id);
                    if let Some(n) = composite.and_then(|id| g.node_mut(id)) {
                        n.kind = kinds[(k / 4) as usize % kinds.len()].to_string();
                        self.edited = true;
                    }
                }
                _ => {}
            }
        }
        if done {
            if let Some(s) = &self.script {
                eprintln!("{}", s.summary());
                if std::env::var_os("VOLGRAPH_SCRIPT_FRAMES").is_some() {
                    let each: Vec<String> = s.frame_ms.iter().map(|ms| format!("{ms:.0}")).collect();
                    eprintln!("each frame (ms): {}", each.join(" "));
                }
            }
        } else {
            ctx.request_repaint();
        }
    }

    // --- UI ---

    /// Draws the whole viewer into `ui`.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        self.frames += 1;
        let dt = ui.ctx().input(|i| i.unstable_dt) * 1000.0;
        self.frame_ms = if self.frame_ms == 0.0 { dt } else { self.frame_ms * 0.8 + dt * 0.2 };
        self.poll_background();
        self.poll_masks(ui.ctx());
        self.poll_pick();
        // GPU errors the renderer's sink caught while drawing (instead of a panic).
        if let Some(Err(e)) = self.core.lock().ok().map(|c| c.renderer.gpu.take_errors()) {
            self.error = Some(e.to_string());
        }
        if let Some(why) = self.core.lock().ok().and_then(|c| c.renderer.gpu.lost()) {
            self.recover_device(&why);
        }
        self.handle_screenshot_events(ui.ctx());
        let now = ui.ctx().input(|i| i.time);
        self.play_script(ui.ctx());

        egui::Panel::top("volgraph top").show(ui, |ui| self.top_bar(ui));
        if self.show_nodes {
            egui::Panel::bottom("volgraph nodes").resizable(true).default_size(200.0).min_size(120.0).show(ui, |ui| {
                ui.set_min_height(ui.available_height());
                if let Some(g) = self.graph.as_mut()
                    && self.node_editor.show(ui, g, &self.reg, &self.node_errors)
                {
                    self.edited = true;
                }
            });
        }
        egui::Panel::left("volgraph side").resizable(true).default_size(270.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui));
        });
        egui::CentralPanel::default_margins().show(ui, |ui| self.central(ui, now));
        self.keys(ui.ctx());
        self.apply_edits(now);

        let interacting = now - self.last_interaction < 0.3;
        if interacting || self.loading.is_some() || self.compile.is_some() || self.is_picking() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        }
        if self.opts.screenshot.is_some() && !self.shot_done {
            ui.ctx().request_repaint();
            let script_done = self.opts.script.is_none() || self.script.as_ref().is_some_and(|s| s.done());
            let ready = self.graph.is_some() && !self.is_busy() && !interacting && script_done;
            if (ready || self.error.is_some() && self.loading.is_none())
                && self.frames >= self.opts.frames as u64
                && matches!(self.shot, Shot::None)
                && let Some(p) = self.opts.screenshot.clone()
            {
                self.shot = Shot::Waiting(p, true);
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Screenshot(egui::UserData::default()));
            }
        }
    }

    fn central(&mut self, ui: &mut egui::Ui, now: f64) {
        let avail = ui.available_rect_before_wrap();
        let split = avail.left() + avail.width() * 0.62;
        let left = egui::Rect::from_min_max(avail.min, egui::pos2(split - 4.0, avail.bottom()));
        let right = egui::Rect::from_min_max(egui::pos2(split, avail.top()), avail.max);
        let mut lui = ui.new_child(egui::UiBuilder::new().max_rect(left));
        self.view3d(&mut lui, now);
        let h = right.height() / 3.0;
        for (i, axis) in Axis::ALL.into_iter().enumerate() {
            let r = egui::Rect::from_min_size(egui::pos2(right.left(), right.top() + h * i as f32), egui::vec2(right.width(), h - 2.0));
            let mut sui = ui.new_child(egui::UiBuilder::new().max_rect(r));
            self.slice_view(&mut sui, axis);
        }
        ui.allocate_rect(avail, egui::Sense::hover());
    }
}
