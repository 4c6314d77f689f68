//! What a process shares between calls: the node registry, and one
//! [`Renderer`] (opening a device is slow) behind a mutex.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use volgraph::diag::Diagnostics;
use volgraph::graph::SceneGraph;
use volgraph::registry::Registry;
use volgraph::render::{Gpu, RenderError, Renderer};
use volgraph::volume::Volume;

static REGISTRY: OnceLock<Arc<Registry>> = OnceLock::new();

/// The built-in node kinds plus `VOLGRAPH_NODES`, as the CLI loads them
/// without `--nodes`; loaded once (a failure is reported and tried again
/// on the next call).
pub fn registry() -> Result<Arc<Registry>, Diagnostics> {
    if let Some(r) = REGISTRY.get() {
        return Ok(r.clone());
    }
    let r = Arc::new(Registry::with_dirs(&[])?);
    Ok(REGISTRY.get_or_init(|| r).clone())
}

/// Past this many volumes held (files read, arrays handed over), the next
/// render starts from empty caches, so a long cohort run does not keep
/// every case's voxels and textures.
const MAX_HELD: usize = 16;

#[derive(Default)]
struct State {
    renderer: Option<Renderer>,
    /// The renderer's volume cache holds arrays handed over by a render:
    /// the next render must not see them under their nodes' paths.
    holds_arrays: bool,
}

static STATE: Mutex<State> = Mutex::new(State { renderer: None, holds_arrays: false });

fn lock() -> MutexGuard<'static, State> {
    match STATE.lock() {
        Ok(s) => s,
        Err(poisoned) => {
            // A panic while rendering: the renderer's state is unknown, so start over.
            let mut s = poisoned.into_inner();
            *s = State::default();
            STATE.clear_poison();
            s
        }
    }
}

/// A renderer on the same device with empty caches (volumes, textures,
/// pipelines, brick ranges).
fn fresh(old: &Renderer) -> Renderer {
    let gpu = &old.gpu;
    Renderer::with_gpu(Gpu::from_device(gpu.device.clone(), gpu.queue.clone(), gpu.adapter_info.clone()))
}

fn renderer(state: &mut State) -> Result<&mut Renderer, RenderError> {
    // A lost device draws nothing more: the next call opens a new one.
    if state.renderer.as_ref().is_some_and(|r| r.gpu.lost().is_some()) {
        state.renderer = None;
    }
    if state.renderer.is_none() {
        state.renderer = Some(Renderer::new()?);
    }
    Ok(state.renderer.as_mut().expect("created above"))
}

/// What [`render`] gives: the image's width and height, its RGBA bytes row
/// by row from the top, and a sentence per volume drawn at a coarser level.
pub type Rendered = ([u32; 2], Vec<u8>, Vec<String>);

/// Renders `g` as `volgraph render` does (`prepare`, then `render_image` at
/// `g.scene.size`), with `arrays` held as the volumes at their paths, on a
/// GPU memory `budget` (`--gpu-memory`) when one is given.
pub fn render(g: &SceneGraph, arrays: Vec<(PathBuf, Volume)>, budget: Option<u64>) -> Result<Rendered, RenderError> {
    let reg = registry().map_err(RenderError::Graph)?;
    let mut state = lock();
    if let Some(r) = &state.renderer
        && (state.holds_arrays || r.volumes.paths().len() > MAX_HELD)
    {
        state.renderer = Some(fresh(r));
    }
    state.holds_arrays = !arrays.is_empty();
    let renderer = renderer(&mut state)?;
    for (path, v) in arrays {
        renderer.volumes.insert(path, Arc::new(v));
    }
    renderer.budget = budget;
    let prepared = renderer.prepare(g, &reg)?;
    let img = renderer.render_image(&prepared, g, g.scene.size)?;
    Ok(([img.width(), img.height()], img.into_raw(), prepared.level_notices().to_vec()))
}

/// Empties the renderer's caches (volumes read from files, textures,
/// pipelines) and keeps its device.
pub fn clear_cache() {
    let mut state = lock();
    if let Some(r) = &state.renderer {
        state.renderer = Some(fresh(r));
    }
    state.holds_arrays = false;
}

/// The adapter the renderer draws with, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) / Vulkan".
pub fn describe() -> Result<String, RenderError> {
    let mut state = lock();
    Ok(renderer(&mut state)?.gpu.describe())
}
