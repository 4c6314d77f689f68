//! `volgraph._volgraph`: the native half of the `volgraph` Python package.
//!
//! Every function goes through volgraph's public API exactly as the CLI
//! does: `graph::file::load`, `graph::apply_sets`, `compile::compile_with`,
//! and for images `Renderer::prepare` then `Renderer::render_image`. The
//! record and exception types live in `volgraph/_types.py`; the friendly
//! signatures (nibabel images, `Compiled`) in `volgraph/__init__.py`.

mod arrays;
mod convert;
mod errors;
mod shared;

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyInt, PyList, PyString};
use volgraph::graph::{SceneGraph, file as graph_file};
use volgraph::registry::{Registry, Stage};
use volgraph::value::Value;

use arrays::ArrayArgs;

/// A scene graph loaded from a graph file (`volgraph.load_graph`).
///
/// `set` edits it as `volgraph render --set` does; `to_toml` writes it as
/// graph-file text. Relative volume paths resolve against the file's folder.
#[pyclass(module = "volgraph", name = "Graph")]
struct Graph {
    g: SceneGraph,
    /// The template placeholder values it was filled with (for pickling).
    fill: BTreeMap<String, String>,
    /// The assignments applied since loading, in order (for pickling).
    sets: Vec<String>,
}

impl Graph {
    fn apply(&mut self, sets: Vec<String>) -> PyResult<()> {
        volgraph::graph::apply_sets(&mut self.g, &sets).map_err(|e| PyValueError::new_err(e.to_string()))?;
        self.sets.extend(sets);
        Ok(())
    }
}

#[pymethods]
impl Graph {
    /// The graph file's path, as given to `load_graph`.
    #[getter]
    fn path(&self) -> String {
        self.g.path.display().to_string()
    }

    /// The nodes in id order: dicts with `id`, `kind`, `label` (or None),
    /// `params` (name → value) and `inputs` (port → source node ids).
    #[getter]
    fn nodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let mut out = Vec::new();
        for n in self.g.nodes() {
            let d = PyDict::new(py);
            d.set_item("id", n.id)?;
            d.set_item("kind", &n.kind)?;
            d.set_item("label", n.label.as_deref())?;
            let params = PyDict::new(py);
            for (k, v) in &n.params {
                params.set_item(k, convert::value_to_py(py, v)?)?;
            }
            d.set_item("params", params)?;
            let inputs: BTreeMap<String, Vec<u32>> = self.g.input_map(n.id);
            d.set_item("inputs", inputs)?;
            out.push(d);
        }
        PyList::new(py, out)
    }

    /// The image size `(width, height)` the graph's `[scene]` asks for.
    #[getter]
    fn size(&self) -> (u32, u32) {
        (self.g.scene.size[0], self.g.scene.size[1])
    }

    /// Applies one `--set` assignment: `g.set("2.opacity=0.3")`, or
    /// `g.set("2.opacity", 0.3)` with a Python value (bool, int, float, str,
    /// list, dict, NumPy array). Names are `NODE_ID.PARAM`, `scene.KEY` or
    /// `camera.KEY`. A bad assignment raises ValueError.
    #[pyo3(signature = (assignment, value = None))]
    fn set(&mut self, assignment: &str, value: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let text = match value {
            Some(v) => convert::assignment(assignment, v)?,
            None => assignment.to_string(),
        };
        self.apply(vec![text])
    }

    /// The graph as graph-file (TOML) text, `set` edits included.
    fn to_toml(&self) -> String {
        graph_file::to_string(&self.g)
    }

    /// An independent copy (edits to one do not reach the other).
    fn copy(&self) -> Graph {
        Graph { g: self.g.clone(), fill: self.fill.clone(), sets: self.sets.clone() }
    }

    fn __copy__(&self) -> Graph {
        self.copy()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Graph {
        self.copy()
    }

    fn __repr__(&self) -> String {
        format!("Graph({:?}, {} nodes)", self.g.path.display().to_string(), self.g.nodes().count())
    }

    /// Pickles as the file's text and the assignments applied, so a worker
    /// process rebuilds the same graph (with the same diagnostics' lines).
    #[allow(clippy::type_complexity)]
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (String, Option<String>, BTreeMap<String, String>, Vec<String>))> {
        let restore = py.import("volgraph._volgraph")?.getattr("_restore_graph")?;
        Ok((restore, (self.g.path.display().to_string(), self.g.source.clone(), self.fill.clone(), self.sets.clone())))
    }
}

fn load(py: Python<'_>, path: &std::path::Path) -> PyResult<SceneGraph> {
    graph_file::load(path).map_err(|d| errors::graph_error(py, &d, &[]))
}

/// Rebuilds a pickled `Graph` (see `Graph.__reduce__`).
#[pyfunction]
fn _restore_graph(
    py: Python<'_>,
    path: PathBuf,
    source: Option<String>,
    fill: BTreeMap<String, String>,
    sets: Vec<String>,
) -> PyResult<Graph> {
    let g = match source {
        Some(text) => graph_file::parse(&path, &text).map_err(|d| errors::graph_error(py, &d, &[(path.clone(), text.clone())]))?,
        None => load(py, &path)?,
    };
    let mut graph = Graph { g, fill: BTreeMap::new(), sets: Vec::new() };
    graph.fill_template(py, fill)?;
    graph.apply(sets)?;
    Ok(graph)
}

impl Graph {
    /// Fills the graph's `${name}` placeholders (a case template, as
    /// `volgraph batch` fills it from a row); problems raise GraphError.
    fn fill_template(&mut self, py: Python<'_>, values: BTreeMap<String, String>) -> PyResult<()> {
        if values.is_empty() {
            return Ok(());
        }
        let reg = registry(py)?;
        volgraph::graph::template::fill(&mut self.g, &reg, &values).map_err(|d| errors::graph_error(py, &d, &[]))?;
        self.fill = values;
        Ok(())
    }
}

/// A placeholder value as the cases table would hold it: text as is,
/// booleans as TOML writes them, numbers and lists by their `str`.
fn fill_text(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(if b.is_true() { "true" } else { "false" }.to_string());
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(s.to_str()?.to_string());
    }
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(p.display().to_string());
    }
    Ok(v.str()?.to_str()?.to_string())
}

/// Loads a graph file. A file that cannot be read or parsed raises
/// GraphError (G001/G002); everything else is found by `check`. `fill`
/// gives a case template's `${name}` placeholders their values (one row of
/// a `volgraph batch` cases table: {"anatomy": "/data/p7/t1.nii.gz",
/// "window_center": 150}); a placeholder left without one raises GraphError (E020).
#[pyfunction]
#[pyo3(signature = (path, fill = None))]
fn load_graph(py: Python<'_>, path: PathBuf, fill: Option<&Bound<'_, PyDict>>) -> PyResult<Graph> {
    let mut values = BTreeMap::new();
    if let Some(fill) = fill {
        for (k, v) in fill.iter() {
            let name: String = k.extract().map_err(|_| PyTypeError::new_err("fill's keys must be placeholder names (str)"))?;
            values.insert(name, fill_text(&v)?);
        }
    }
    let mut g = Graph { g: load(py, &path)?, fill: BTreeMap::new(), sets: Vec::new() };
    g.fill_template(py, values)?;
    Ok(g)
}

/// A `Graph`, or a path to load one from.
fn graph_arg(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<SceneGraph> {
    if let Ok(g) = obj.cast::<Graph>() {
        return Ok(g.borrow().g.clone());
    }
    let path: PathBuf = obj.extract().map_err(|_| PyTypeError::new_err("expected a volgraph.Graph or the path of a graph file"))?;
    load(py, &path)
}

fn registry(py: Python<'_>) -> PyResult<std::sync::Arc<Registry>> {
    shared::registry().map_err(|d| errors::graph_error(py, &d, &[]))
}

/// Every problem `volgraph check` reports for the graph, as a list of
/// Diagnostic (empty when the graph is fine). With `no_data` the volume and
/// table files need not exist.
#[pyfunction]
#[pyo3(signature = (graph, no_data = false))]
fn check<'py>(py: Python<'py>, graph: &Bound<'py, PyAny>, no_data: bool) -> PyResult<Bound<'py, PyList>> {
    let g = graph_arg(py, graph)?;
    let reg = registry(py)?;
    let opts = volgraph::check::Options { no_data, ..Default::default() };
    match py.detach(|| volgraph::compile::compile_with(&g, &reg, &opts).map(|_| ())) {
        Ok(()) => Ok(PyList::empty(py)),
        Err(d) => errors::diagnostic_list(py, &d, &g.sources()),
    }
}

/// Compiles the graph as `volgraph compile` does: `(wgsl, plan_json)`.
/// Diagnostics raise GraphError.
#[pyfunction]
#[pyo3(signature = (graph, no_data = false))]
fn compile(py: Python<'_>, graph: &Bound<'_, PyAny>, no_data: bool) -> PyResult<(String, String)> {
    let g = graph_arg(py, graph)?;
    let reg = registry(py)?;
    let opts = volgraph::check::Options { no_data, ..Default::default() };
    let c = py.detach(|| volgraph::compile::compile_with(&g, &reg, &opts)).map_err(|d| errors::graph_error(py, &d, &g.sources()))?;
    let plan = serde_json::to_string(&c.plan).map_err(|e| PyValueError::new_err(format!("cannot write the plan as JSON: {e}")))?;
    Ok((c.wgsl, plan))
}

/// The volume node a `volumes=` key names: its id (int) or its label (str).
fn volume_node(g: &SceneGraph, reg: &Registry, key: &Bound<'_, PyAny>, what: &str) -> PyResult<u32> {
    let is_volume = |kind: &str| reg.kind(kind).is_some_and(|k| k.stage == Stage::Volume);
    if key.is_instance_of::<PyInt>() && !key.is_instance_of::<PyBool>() {
        let id: i64 = key.extract()?;
        let node = u32::try_from(id).ok().and_then(|id| g.node(id));
        return match node {
            Some(n) if is_volume(&n.kind) => Ok(n.id),
            Some(n) => Err(PyValueError::new_err(format!("volumes[{what}]: node {id} is a `{}` node, not a volume node", n.kind))),
            None => Err(PyValueError::new_err(format!("volumes[{what}]: the graph has no node {id}"))),
        };
    }
    if let Ok(label) = key.cast::<PyString>() {
        let label = label.to_str()?;
        let hits: Vec<u32> = g.nodes().filter(|n| is_volume(&n.kind) && n.label.as_deref() == Some(label)).map(|n| n.id).collect();
        return match hits[..] {
            [id] => Ok(id),
            [] => Err(PyValueError::new_err(format!("volumes[{what}]: no volume node has the label {label:?}"))),
            _ => Err(PyValueError::new_err(format!(
                "volumes[{what}]: several volume nodes have the label {label:?} (nodes {hits:?}); use an id"
            ))),
        };
    }
    Err(PyTypeError::new_err(format!("volumes[{what}]: a key is a volume node's id (int) or label (str)")))
}

type VolumeArg<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, f64, f64, bool);

/// Renders the graph as `volgraph render` does and returns the image as a
/// (height, width, 4) uint8 array of RGBA, the PNG's bytes.
///
/// `size` is (width, height) (default: the graph's); `set` a dict of
/// `NAME: value` or a list of `"NAME=VALUE"` applied first; `volumes` a list
/// of `(key, array, affine, slope, intercept, label_intent)` held as the
/// volumes of the nodes the keys name (see `volgraph.render`); `gpu_memory`
/// the budget as `--gpu-memory` takes it (`"512M"`, or bytes). Returns the pixels and a sentence per volume drawn
/// at a coarser level to fit it.
#[pyfunction]
#[pyo3(signature = (graph, size = None, set = None, volumes = None, gpu_memory = None))]
fn render<'py>(
    py: Python<'py>,
    graph: &Bound<'py, PyAny>,
    size: Option<(u32, u32)>,
    set: Option<&Bound<'py, PyAny>>,
    volumes: Option<Vec<VolumeArg<'py>>>,
    gpu_memory: Option<String>,
) -> PyResult<(Bound<'py, PyArray3<u8>>, Vec<String>)> {
    let gpu_memory = gpu_memory
        .map(|s| volgraph::render::budget::parse_size(&s).map_err(|e| PyValueError::new_err(format!("gpu_memory {e}"))))
        .transpose()?;
    let mut g = graph_arg(py, graph)?;
    let sets = convert::assignments(set)?;
    volgraph::graph::apply_sets(&mut g, &sets).map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some((w, h)) = size {
        if !(1..=16384).contains(&w) || !(1..=16384).contains(&h) {
            return Err(PyValueError::new_err(format!("size ({w}, {h}): width and height must be between 1 and 16384")));
        }
        g.scene.size = [w, h];
    }
    let reg = registry(py)?;
    let mut arrays = Vec::new();
    let mut nodes = Vec::new();
    for (key, array, affine, slope, intercept, label_intent) in volumes.unwrap_or_default() {
        let what = key.repr()?.to_string();
        let id = volume_node(&g, &reg, &key, &what)?;
        if nodes.contains(&id) {
            return Err(PyValueError::new_err(format!("volumes[{what}]: node {id} is given more than once")));
        }
        nodes.push(id);
        let file = match g.node(id).and_then(|n| n.params.get("file")) {
            Some(Value::Str(f)) => g.resolve_path(f),
            _ => {
                return Err(PyValueError::new_err(format!(
                    "volumes[{what}]: node {id} has no `file` parameter (a string) to hold the array under"
                )));
            }
        };
        let v = arrays::volume(py, &what, &ArrayArgs { array, affine, slope, intercept, label_intent })?;
        arrays.push((file, v));
    }
    let sources = g.sources();
    let ([w, h], rgba, notices) =
        py.detach(move || shared::render(&g, arrays, gpu_memory)).map_err(|e| errors::render_error(py, e, &sources))?;
    Ok((PyArray1::from_vec(py, rgba).reshape([h as usize, w as usize, 4])?, notices))
}

/// Empties the renderer's caches (volumes read from files, GPU textures,
/// pipelines), keeping its device: a volume file changed on disk is read
/// again by the next render.
#[pyfunction]
fn clear_cache(py: Python<'_>) {
    py.detach(shared::clear_cache)
}

/// The adapter the renderer draws with (opening it on first use), e.g.
/// "llvmpipe (LLVM 15.0.6, 256 bits) / Vulkan". Raises GpuError without one.
#[pyfunction]
fn gpu(py: Python<'_>) -> PyResult<String> {
    py.detach(shared::describe).map_err(|e| errors::render_error(py, e, &[]))
}

#[pymodule]
fn _volgraph(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Graph>()?;
    m.add_function(wrap_pyfunction!(load_graph, m)?)?;
    m.add_function(wrap_pyfunction!(_restore_graph, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(compile, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(clear_cache, m)?)?;
    m.add_function(wrap_pyfunction!(gpu, m)?)?;
    Ok(())
}
