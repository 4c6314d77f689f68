//! The compiler: checked graph → [`plan`] → [`emit`] (WGSL + source map) →
//! [`validate`] (naga). Never touches wgpu.
//!
//! Set `VOLGRAPH_DUMP_WGSL=dir` to write every compiled shader to
//! `dir/<structure hash>.wgsl` (and each volume pass's compute module to
//! `dir/<structure hash>.pass<node>.wgsl`) for debugging.

pub mod emit;
mod layout;
pub mod plan;
pub mod prelude;
pub mod validate;
mod wiring;

use crate::diag::Diagnostics;
use crate::graph::SceneGraph;
use crate::registry::Registry;
pub use emit::{Origin, SourceMap};
pub use plan::Plan;

/// A compiled, validated shader and everything needed to feed it.
#[derive(Debug, Clone)]
pub struct Compiled {
    pub plan: Plan,
    pub wgsl: String,
    pub source_map: SourceMap,
    pub module: naga::Module,
    pub info: naga::valid::ModuleInfo,
    /// One compute module per volume pass (`plan.volume_passes`), in order.
    pub passes: Vec<CompiledPass>,
}

/// A volume pass's compute module (see [`emit::emit_volume_pass`]), validated.
#[derive(Debug, Clone)]
pub struct CompiledPass {
    pub node: u32,
    pub wgsl: String,
    pub source_map: SourceMap,
    pub module: naga::Module,
    pub info: naga::valid::ModuleInfo,
}

/// Checks, plans, emits and validates.
pub fn compile(g: &SceneGraph, reg: &Registry) -> Result<Compiled, Diagnostics> {
    compile_with(g, reg, &crate::check::Options::default())
}

/// [`compile`] with `opts` for the check (e.g. `no_data`: the shader never
/// depends on the volume files, so they need not exist).
pub fn compile_with(g: &SceneGraph, reg: &Registry, opts: &crate::check::Options) -> Result<Compiled, Diagnostics> {
    crate::check::check_with(g, reg, opts)?;
    let plan = plan::plan(g, reg)?;
    let (wgsl, source_map) = emit::emit(&plan, g, reg);
    if let Ok(dir) = std::env::var("VOLGRAPH_DUMP_WGSL") {
        let _ = std::fs::create_dir_all(&dir);
        let _ = std::fs::write(std::path::Path::new(&dir).join(format!("{}.wgsl", plan.structure_hash)), &wgsl);
    }
    let (module, info) = validate::validate(&wgsl, &source_map, &plan, g)?;
    let mut passes = Vec::new();
    for vp in &plan.volume_passes {
        let (wgsl, source_map) = emit::emit_volume_pass(&plan, g, reg, vp);
        if let Ok(dir) = std::env::var("VOLGRAPH_DUMP_WGSL") {
            let _ = std::fs::write(std::path::Path::new(&dir).join(format!("{}.pass{}.wgsl", plan.structure_hash, vp.node)), &wgsl);
        }
        let (module, info) = validate::validate(&wgsl, &source_map, &plan, g)?;
        passes.push(CompiledPass { node: vp.node, wgsl, source_map, module, info });
    }
    Ok(Compiled { plan, wgsl, source_map, module, info, passes })
}
