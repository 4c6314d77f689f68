//! Command-line front end (clap). Each subcommand loads what it needs,
//! calls the library, and turns every error into text for stderr.

use crate::diag::Diagnostics;
use crate::graph::{SceneGraph, file as graph_file};
use crate::registry::Registry;
use clap::{Parser, Subcommand, ValueEnum};

pub mod tf;
pub mod view;
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(name = "volgraph", version, about = "Compose multi-volume ray-casting shaders from a scene graph")]
pub struct Cli {
    /// Extra node directory (laid out like nodes/); repeatable. Also VOLGRAPH_NODES=dir1:dir2.
    #[arg(long = "nodes", global = true, value_name = "DIR")]
    pub nodes: Vec<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Check a graph file and report every problem.
    Check {
        graph: PathBuf,
        /// The volume and table files need not exist (the shader does not depend on the data).
        #[arg(long)]
        no_data: bool,
    },
    /// Compile a graph to WGSL (validated by naga) or show its plan.
    Compile {
        graph: PathBuf,
        /// The volume and table files need not exist (the shader does not depend on the data).
        #[arg(long)]
        no_data: bool,
        #[arg(long, value_enum, default_value = "wgsl")]
        emit: Emit,
        /// Write to this file instead of stdout.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// List every node kind with its stage, doc and params, and the modality presets.
    Nodes {
        #[arg(long)]
        json: bool,
    },
    /// Describe volume files: grid, spacing, affine, value range, percentiles, guessed modality.
    Info {
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Render a graph, or volume files with a default graph (quick look), to a PNG.
    Render(RenderArgs),
    /// Measure compile, pipeline and frame times of a graph.
    Bench(BenchArgs),
    /// Render a case template over every row of a cases table (a cohort).
    Batch(BatchArgs),
    /// Open the interactive viewer on a graph, or on volume files (quick look).
    View(view::ViewArgs),
    /// Transfer-function tools.
    Tf {
        #[command(subcommand)]
        command: tf::TfCommand,
    },
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// A graph file (.toml), or one or more volume files / DICOM folders.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output PNG; with --camera-path, a folder for the frames (frame_0000.png, …).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Render a fly-through: one PNG per frame of this camera path (key cameras, see docs/camera-paths.md).
    #[arg(long, value_name = "PATH.toml")]
    pub camera_path: Option<PathBuf>,
    /// Image size, e.g. 512x512 (default: the graph's, or 512x512 for quick look).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<[u32; 2]>,
    /// Set a parameter: NODE_ID.PARAM=VALUE, scene.KEY=VALUE or camera.KEY=VALUE (TOML values).
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE", allow_hyphen_values = true)]
    pub set: Vec<String>,
    /// GPU memory the case may take (e.g. 512M, 4G): volumes that do not fit are drawn at coarser levels (saying so); a case that cannot fit at all is refused before anything is allocated
    #[arg(long, value_name = "SIZE", value_parser = crate::render::budget::parse_size)]
    pub gpu_memory: Option<u64>,
    #[command(flatten)]
    pub quick: QuickArgs,
}

#[derive(clap::Args, Debug)]
pub struct QuickArgs {
    /// Quick look: compositing mode.
    #[arg(long, value_enum, default_value = "dvr")]
    pub mode: crate::quicklook::Mode,
    /// Quick look: view direction.
    #[arg(long, value_enum, default_value = "3d")]
    pub view: crate::quicklook::View,
    /// Quick look: orthographic camera (with an axis view and no --size: one pixel per voxel).
    #[arg(long)]
    pub ortho: bool,
    /// Quick look: window of the first volume as LO,HI (data units).
    #[arg(long, value_parser = parse_window, allow_hyphen_values = true)]
    pub window: Option<(f64, f64)>,
    /// Quick look: modality preset for every file instead of guessing.
    #[arg(long)]
    pub modality: Option<String>,
    /// Quick look: also write the graph that was built.
    #[arg(long, value_name = "GRAPH")]
    pub emit_graph: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// The case template: a graph file whose parameters may hold `${name}` placeholders
    pub template: PathBuf,
    /// CSV with a header: `case` (output name), optional `set` (`;`-separated NODE.PARAM=VALUE), one column per placeholder
    #[arg(long)]
    pub cases: PathBuf,
    /// Output folder: <case>.png per row and report.jsonl
    #[arg(long)]
    pub out: PathBuf,
    /// Rows rendered at once
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=crate::limits::MAX_BATCH_JOBS as i64))]
    pub jobs: u32,
    /// Render only shard I of N (1-based): rows I, I+N, I+2N… (a Slurm array task, a Kubernetes indexed Job)
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Image size for every row (default: the template's)
    #[arg(long, value_parser = parse_size)]
    pub size: Option<[u32; 2]>,
    /// Render rows whose image is newer than their inputs too
    #[arg(long)]
    pub force: bool,
    /// GPU memory a row may take (e.g. 512M, 4G); a row that needs more fails before allocating
    #[arg(long, value_name = "SIZE", value_parser = crate::render::budget::parse_size)]
    pub gpu_memory: Option<u64>,
}

/// `I/N` with 1 ≤ I ≤ N.
fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, e.g. 3/16")?;
    let i: usize = i.trim().parse().map_err(|_| format!("bad shard index `{i}`"))?;
    let n: usize = n.trim().parse().map_err(|_| format!("bad shard count `{n}`"))?;
    if n == 0 || i == 0 || i > n {
        return Err(format!("shard {i}/{n}: need 1 ≤ I ≤ N"));
    }
    Ok((i, n))
}

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    pub graph: PathBuf,
    /// Frames to time.
    #[arg(long, default_value_t = 20)]
    pub frames: usize,
    /// Image size (default: the graph's).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<[u32; 2]>,
    /// Only time the compiler (graph → validated WGSL); needs no GPU.
    #[arg(long)]
    pub compile_only: bool,
    /// Set a parameter before measuring (as for render).
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE", allow_hyphen_values = true)]
    pub set: Vec<String>,
    /// GPU memory the case may take (e.g. 512M, 4G)
    #[arg(long, value_name = "SIZE", value_parser = crate::render::budget::parse_size)]
    pub gpu_memory: Option<u64>,
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or("expected WIDTHxHEIGHT, e.g. 512x512")?;
    let w: u32 = w.trim().parse().map_err(|_| format!("bad width `{w}`"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("bad height `{h}`"))?;
    let max = crate::limits::MAX_IMAGE_SIDE;
    if w == 0 || h == 0 || w > max || h > max {
        return Err(format!("width and height must be between 1 and {max}"));
    }
    Ok([w, h])
}

fn parse_window(s: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = s.split_once(',').ok_or("expected LO,HI, e.g. -100,300")?;
    let lo: f64 = lo.trim().parse().map_err(|_| format!("bad low `{lo}`"))?;
    let hi: f64 = hi.trim().parse().map_err(|_| format!("bad high `{hi}`"))?;
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err("the window needs LO < HI".into());
    }
    Ok((lo, hi))
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Emit {
    Wgsl,
    Plan,
}

/// Text for stderr: rendered diagnostics with the graph's source lines.
fn render_diags(d: &Diagnostics, g: Option<&SceneGraph>) -> String {
    d.render(&g.map(SceneGraph::sources).unwrap_or_default())
}

fn apply_sets(g: &mut SceneGraph, sets: &[String]) -> Result<(), String> {
    crate::graph::apply_sets(g, sets).map_err(|e| e.to_string())
}

pub fn registry(dirs: &[PathBuf]) -> Result<Registry, String> {
    Registry::with_dirs(dirs).map_err(|d| render_diags(&d, None))
}

pub fn load_graph(path: &Path) -> Result<SceneGraph, String> {
    graph_file::load(path).map_err(|d| render_diags(&d, None))
}

pub fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Check { graph, no_data } => {
            let reg = registry(&cli.nodes)?;
            let g = load_graph(&graph)?;
            let opts = crate::check::Options { no_data, ..Default::default() };
            crate::compile::compile_with(&g, &reg, &opts).map_err(|d| render_diags(&d, Some(&g)))?;
            eprintln!("{}: ok", graph.display());
            Ok(())
        }
        Command::Compile { graph, emit, output, no_data } => {
            let reg = registry(&cli.nodes)?;
            let g = load_graph(&graph)?;
            let opts = crate::check::Options { no_data, ..Default::default() };
            let c = crate::compile::compile_with(&g, &reg, &opts).map_err(|d| render_diags(&d, Some(&g)))?;
            let text = match emit {
                Emit::Wgsl => c.wgsl,
                Emit::Plan => serde_json::to_string_pretty(&c.plan).map_err(|e| e.to_string())? + "\n",
            };
            write_output(output.as_deref(), text.as_bytes())
        }
        Command::Nodes { json } => {
            let reg = registry(&cli.nodes)?;
            print!("{}", if json { nodes_json(&reg) } else { nodes_text(&reg) });
            Ok(())
        }
        Command::Info { files } => {
            let reg = registry(&cli.nodes)?;
            for f in files {
                let v = crate::volume::load(&f).map_err(|e| e.to_string())?;
                print!("{}", volume_info(&v, &reg));
            }
            Ok(())
        }
        Command::Render(args) => render_cmd(&cli.nodes, args),
        Command::Bench(args) => bench_cmd(&cli.nodes, args),
        Command::Batch(args) => batch_cmd(&cli.nodes, args),
        Command::View(args) => view::run(&cli.nodes, args),
        Command::Tf { command } => tf::run(command),
    }
}

/// Whether the inputs are a graph file rather than volumes.
pub fn is_graph_input(inputs: &[PathBuf]) -> bool {
    inputs.len() == 1 && inputs[0].extension().and_then(|e| e.to_str()) == Some("toml")
}

/// The graph the inputs describe (a graph file, or a quick-look graph over
/// volume files), with the renderer's volume cache filled on the way.
pub fn input_graph(
    inputs: &[PathBuf],
    quick: &QuickArgs,
    size: Option<[u32; 2]>,
    reg: &Registry,
    cache: &mut crate::render::VolumeCache,
) -> Result<SceneGraph, String> {
    if is_graph_input(inputs) {
        return load_graph(&inputs[0]);
    }
    let graph_path = match &quick.emit_graph {
        Some(p) => p.clone(),
        None => std::env::current_dir().map_err(|e| e.to_string())?.join("quicklook.toml"),
    };
    let mut vols = Vec::new();
    for f in inputs {
        let abs = std::path::absolute(f).map_err(|e| format!("{}: {e}", f.display()))?;
        let v = cache.get(&abs).map_err(|e| e.to_string())?;
        vols.push((abs, v));
    }
    let files: Vec<(PathBuf, &crate::volume::Volume)> = vols.iter().map(|(p, v)| (p.clone(), v.as_ref())).collect();
    let q = crate::quicklook::QuickLook {
        mode: quick.mode,
        view: quick.view,
        ortho: quick.ortho,
        window: quick.window,
        modality: quick.modality.clone(),
        size,
    };
    let g = crate::quicklook::build(&files, &q, reg, &graph_path).map_err(|e| e.to_string())?;
    if let Some(p) = &quick.emit_graph {
        graph_file::save(&g, p).map_err(|e| format!("{}: cannot write graph: {e}", p.display()))?;
        // Reload so paths and spans are exactly what the file says.
        return load_graph(p);
    }
    Ok(g)
}

fn render_error(e: crate::render::RenderError, g: &SceneGraph) -> String {
    match e {
        crate::render::RenderError::Graph(d) => render_diags(&d, Some(g)),
        other => other.to_string(),
    }
}

fn render_cmd(dirs: &[PathBuf], args: RenderArgs) -> Result<(), String> {
    let reg = registry(dirs)?;
    let gpu = crate::render::Gpu::new().map_err(|e| e.to_string())?;
    let mut renderer = crate::render::Renderer::with_gpu(gpu);
    renderer.budget = args.gpu_memory;
    let mut g = input_graph(&args.inputs, &args.quick, args.size, &reg, &mut renderer.volumes)?;
    apply_sets(&mut g, &args.set)?;
    if let Some(s) = args.size {
        g.scene.size = s;
    }
    let prepared = renderer.prepare(&g, &reg).map_err(|e| render_error(e, &g))?;
    for notice in prepared.level_notices() {
        eprintln!("notice: {notice}");
    }
    if let Some(path_file) = &args.camera_path {
        return render_camera_path(&renderer, &prepared, &g, path_file, &args.output);
    }
    let img = renderer.render_view(&prepared, &g, g.scene.size).map_err(|e| render_error(e, &g))?;
    crate::render::save_png(&img, &args.output).map_err(|e| e.to_string())?;
    eprintln!("{}: {}×{} ({})", args.output.display(), img.width(), img.height(), renderer.gpu.describe());
    Ok(())
}

/// A fly-through: every frame of the camera path drawn by the one prepared
/// pipeline (only the `Frame` uniform changes), written as numbered PNGs.
fn render_camera_path(
    renderer: &crate::render::Renderer,
    prepared: &crate::render::Prepared,
    g: &SceneGraph,
    path_file: &Path,
    out: &Path,
) -> Result<(), String> {
    let path = crate::graph::camera_path::load(path_file).map_err(|d| {
        let sources: Vec<(PathBuf, String)> =
            std::fs::read_to_string(path_file).map(|t| vec![(path_file.to_path_buf(), t)]).unwrap_or_default();
        d.render(&sources)
    })?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create the frames folder: {e}", out.display()))?;
    let cameras = path.cameras(&g.camera);
    let digits = cameras.len().saturating_sub(1).to_string().len().max(4);
    let mut frame = g.clone();
    for (i, cam) in cameras.into_iter().enumerate() {
        frame.camera = cam;
        let img = renderer.render_view(prepared, &frame, frame.scene.size).map_err(|e| render_error(e, &frame))?;
        let file = out.join(format!("frame_{i:0digits$}.png"));
        crate::render::save_png(&img, &file).map_err(|e| e.to_string())?;
    }
    eprintln!("{}: {} frames of {}×{} ({})", out.display(), path.frames, g.scene.size[0], g.scene.size[1], renderer.gpu.describe());
    Ok(())
}

fn batch_cmd(dirs: &[PathBuf], args: BatchArgs) -> Result<(), String> {
    use std::io::IsTerminal;
    let reg = registry(dirs)?;
    let spec = crate::batch::BatchSpec {
        template: args.template,
        cases: args.cases,
        out: args.out,
        jobs: args.jobs as usize,
        shard: args.shard,
        size: args.size,
        force: args.force,
        gpu_memory: args.gpu_memory,
    };
    // A bar with ETA on a terminal; one line per row otherwise (logs).
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} rows, {elapsed} elapsed, ETA {eta} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let mut progress = |r: &crate::batch::CaseReport, done: usize, total: usize| {
        let status = match r.status {
            crate::batch::Status::Rendered => "rendered",
            crate::batch::Status::Skipped => "skipped (up to date)",
            crate::batch::Status::Failed => "FAILED",
        };
        match &bar {
            Some(bar) => {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
                bar.set_message(format!("{}: {status}", r.case));
            }
            None => eprintln!("[{done}/{total}] {}: {status} ({:.0} ms)", r.case, r.ms.get("total").copied().unwrap_or(0.0)),
        }
    };
    let summary = crate::batch::run(&spec, &reg, &mut progress)?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    if summary.failed.is_empty() {
        eprintln!("{summary}");
        Ok(())
    } else {
        Err(summary.to_string())
    }
}

fn bench_cmd(dirs: &[PathBuf], args: BenchArgs) -> Result<(), String> {
    let reg = registry(dirs)?;
    let mut g = load_graph(&args.graph)?;
    apply_sets(&mut g, &args.set)?;
    if let Some(s) = args.size {
        g.scene.size = s;
    }
    let spec = crate::bench::BenchSpec {
        frames: args.frames,
        compile_only: args.compile_only,
        against: crate::bench::Against::from_env()?,
        gpu_memory: args.gpu_memory,
    };
    let report = crate::bench::measure(&g, &reg, &spec).map_err(|e| render_error(e, &g))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    } else {
        print!("{report}");
    }
    Ok(())
}

fn volume_info(v: &crate::volume::Volume, reg: &Registry) -> String {
    let (lo, hi) = v.value_range();
    let q = crate::quicklook::percentiles(v, &[1.0, 50.0, 99.0]);
    let mut s = format!("{}\n", v.source.display());
    s.push_str(&format!(
        "  grid:      {} × {} × {} voxels, {} frame(s), stored as {}\n",
        v.dims[0],
        v.dims[1],
        v.dims[2],
        v.frames,
        v.voxels.type_name()
    ));
    s.push_str(&format!("  spacing:   {:.4} × {:.4} × {:.4} mm\n", v.spacing[0], v.spacing[1], v.spacing[2]));
    s.push_str(&format!("  scaling:   value = stored × {} + {}\n", v.slope, v.intercept));
    s.push_str(&format!("  values:    {lo} … {hi} (1st/50th/99th percentiles {:.4} / {:.4} / {:.4})\n", q[0], q[1], q[2]));
    s.push_str("  affine (voxel → world mm, RAS):\n");
    for r in 0..3 {
        let row = v.affine.row(r);
        s.push_str(&format!("    [{:10.4} {:10.4} {:10.4} {:10.4}]\n", row.x, row.y, row.z, row.w));
    }
    s.push_str(&format!("  hint:      {:?}; quick look uses preset `{}`\n", v.kind_hint, crate::quicklook::guess_modality(v, reg)));
    s.extend(v.notices.iter().map(|n| format!("  notice:    {n}\n")));
    // What it takes on the GPU (16-bit data: 2 B where the device has R16Unorm, else 4).
    let n = v.voxel_count() as u64;
    let (r8, r16) = (crate::encoding::texels::format_for(v, false), crate::encoding::texels::format_for(v, true));
    let texture = if v.frames > 1 {
        format!("{} as R32Float (a 4D volume's texture holds one blended frame)", crate::render::budget::mb(n * 4))
    } else if r8 == r16 {
        format!("{} as {r8:?} ({} B/voxel)", crate::render::budget::mb(n * r8.bytes_per_texel() as u64), r8.bytes_per_texel())
    } else {
        format!(
            "{} as {r16:?} ({} B/voxel; {} where the device lacks 16-bit normalized textures)",
            crate::render::budget::mb(n * r16.bytes_per_texel() as u64),
            r16.bytes_per_texel(),
            crate::render::budget::mb(n * 4)
        )
    };
    s.push_str(&format!(
        "  gpu:       {texture}; precomputed gradients {}\n",
        crate::render::budget::mb(n * crate::render::budget::GRADIENT_BYTES_PER_VOXEL)
    ));
    s
}

fn write_output(path: Option<&Path>, bytes: &[u8]) -> Result<(), String> {
    match path {
        Some(p) => graph_file::write_atomic(p, bytes).map_err(|e| format!("{}: cannot write: {e}", p.display())),
        None => {
            use std::io::Write;
            std::io::stdout().write_all(bytes).map_err(|e| format!("cannot write to stdout: {e}"))
        }
    }
}

fn nodes_text(reg: &Registry) -> String {
    let mut s = String::new();
    for k in reg.kinds() {
        s.push_str(&format!("{}  [{}]\n    {}\n", k.name, k.stage.name(), k.doc));
        if !matches!(k.stage, crate::registry::Stage::Volume | crate::registry::Stage::Control) {
            s.push_str(&format!("    contract: {}\n", crate::registry::contract::kind_signature(k)));
        }
        for i in k.inputs.iter() {
            let mut line = format!("    < {}: {}{}", i.name, i.ty.name(), if i.multi { " (several)" } else { "" });
            if !i.required {
                line.push_str(", optional");
            }
            if !i.doc.is_empty() {
                line.push_str(&format!(" — {}", i.doc));
            }
            s.push_str(&format!("{line}\n"));
        }
        if let Some(o) = k.output {
            s.push_str(&format!("    > {}\n", o.name()));
        }
        if let Some((lo, hi)) = k.arity {
            s.push_str(&format!("    takes {lo}–{hi} inputs\n"));
        }
        for p in &k.params {
            let mut line = format!("    - {}: {}", p.name, p.ty.describe());
            if let Some(d) = &p.default {
                line.push_str(&format!(", default {d}"));
            } else {
                line.push_str(", required");
            }
            if let Some((lo, hi)) = p.range {
                line.push_str(&format!(", range {lo} ..= {hi}"));
            }
            if let Some(u) = &p.unit {
                line.push_str(&format!(", {u}"));
            }
            s.push_str(&format!("{line}\n        {}\n", p.doc));
        }
        for r in &k.resources {
            s.push_str(&format!("    * resource {} ({:?} from `{}`): {}\n", r.name, r.ty, r.param.as_deref().unwrap_or(""), r.doc));
        }
        s.push('\n');
    }
    s.push_str("Modality presets:\n");
    for p in reg.presets() {
        s.push_str(&format!("  {}  ({}; window {} / {}): {}\n", p.name, p.units, p.window.0, p.window.1, p.doc));
    }
    s.push_str("\nColour maps:\n");
    for c in reg.colormaps() {
        s.push_str(&format!("  {}: {}\n", c.name, c.doc));
    }
    s
}

fn nodes_json(reg: &Registry) -> String {
    use serde_json::json;
    let kinds: Vec<_> = reg
        .kinds()
        .map(|k| {
            json!({
                "kind": k.name,
                "stage": k.stage.name(),
                "doc": k.doc,
                "contract": crate::registry::contract::kind_signature(k),
                "arity": k.arity.map(|(a, b)| [a, b]),
                "params": k.params.iter().map(|p| json!({
                    "name": p.name,
                    "type": p.ty.describe(),
                    "wgsl": p.ty.wgsl(),
                    "default": p.default.as_ref().map(|d| d.to_string()),
                    "range": p.range.map(|(a, b)| [a, b]),
                    "unit": p.unit,
                    "doc": p.doc,
                })).collect::<Vec<_>>(),
                "resources": k.resources.iter().map(|r| json!({"name": r.name, "type": format!("{:?}", r.ty), "param": r.param, "doc": r.doc})).collect::<Vec<_>>(),
                "inputs": k.inputs.iter().map(|p| json!({"name": p.name, "type": p.ty.name(), "multi": p.multi, "required": p.required, "doc": p.doc})).collect::<Vec<_>>(),
                "output": k.output.map(|o| o.name()),
                "manifest": k.manifest_path.display().to_string(),
            })
        })
        .collect();
    let presets: Vec<_> = reg
        .presets()
        .map(|p| json!({"name": p.name, "doc": p.doc, "units": p.units, "window": [p.window.0, p.window.1], "auto_window": p.auto_window.map(|(a, b)| [a, b])}))
        .collect();
    let maps: Vec<_> = reg.colormaps().map(|c| json!({"name": c.name, "doc": c.doc})).collect();
    serde_json::to_string_pretty(&json!({"kinds": kinds, "presets": presets, "colormaps": maps})).unwrap_or_default() + "\n"
}
