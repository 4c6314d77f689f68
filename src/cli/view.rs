//! `volgraph view GRAPH | FILE... [--screenshot OUT.png [--frames N]]`.

use super::QuickArgs;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    /// A graph file (.toml), or one or more volume files / DICOM folders.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Render N frames, write the window's image to this PNG and exit.
    #[arg(long, value_name = "OUT.png")]
    pub screenshot: Option<PathBuf>,
    /// Frames to render before the screenshot (it also waits for loading and compiling).
    #[arg(long, default_value_t = 3)]
    pub frames: u32,
    /// Window size in points, e.g. 1280x800.
    #[arg(long, value_parser = super::parse_size, default_value = "1280x800")]
    pub window_size: [u32; 2],
    /// Longest side (pixels) of a still 3D frame; lower is faster on software Vulkan.
    #[arg(long, default_value_t = 256)]
    pub max_res: u32,
    /// With --screenshot: once loaded, play this interaction and print the UI-thread time per frame (p50, p95)
    #[arg(long, value_enum, requires = "screenshot")]
    pub script: Option<crate::viewer::script::Interaction>,
    /// Frames the --script interaction is played for.
    #[arg(long, default_value_t = 60)]
    pub script_frames: u32,
    /// Pixels the 3D view may draw per UI frame, fixed (default: learned from frame times, about 33 ms a frame); a huge value draws every frame whole
    #[arg(long, value_name = "PIXELS")]
    pub frame_budget: Option<u32>,
    /// GPU memory the case may take (e.g. 512M, 4G): volumes that do not fit are drawn at coarser levels, which the 3D view says
    #[arg(long, value_name = "SIZE", value_parser = crate::render::budget::parse_size)]
    pub gpu_memory: Option<u64>,
    #[command(flatten)]
    pub quick: QuickArgs,
}

pub fn run(dirs: &[PathBuf], args: ViewArgs) -> Result<(), String> {
    let reg = super::registry(dirs)?;
    // Missing inputs are reported here, before a window opens.
    for p in &args.inputs {
        if !p.exists() {
            return Err(format!("{}: no such file or folder", p.display()));
        }
    }
    let source = if super::is_graph_input(&args.inputs) {
        // A broken graph is reported on stderr too, not only in the window.
        super::load_graph(&args.inputs[0])?;
        crate::viewer::Source::Graph(args.inputs[0].clone())
    } else if let Some(p) = &args.quick.emit_graph {
        // As for render: write the quick-look graph, then open it as a case.
        let mut cache = crate::render::VolumeCache::default();
        super::input_graph(&args.inputs, &args.quick, None, &reg, &mut cache)?;
        crate::viewer::Source::Graph(p.clone())
    } else {
        let q = &args.quick;
        crate::viewer::Source::Files(
            args.inputs.clone(),
            crate::quicklook::QuickLook {
                mode: q.mode,
                view: q.view,
                ortho: q.ortho,
                window: q.window,
                modality: q.modality.clone(),
                size: None,
            },
        )
    };
    let opts = crate::viewer::ViewerOptions {
        max_res: args.max_res.clamp(8, 4096),
        screenshot: args.screenshot.clone(),
        frames: args.frames,
        script: args.script.map(|i| (i, args.script_frames.clamp(2, 100_000))),
        frame_budget_px: args.frame_budget,
        gpu_memory: args.gpu_memory,
        ..Default::default()
    };
    crate::viewer::run(reg, source, opts, [args.window_size[0] as f32, args.window_size[1] as f32])
}
