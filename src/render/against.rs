//! Rendering a prepared graph with a hand-written shader instead of the
//! composed one, for `volgraph bench` (`VOLGRAPH_BENCH_AGAINST`) and the tests
//! that hold the composed shader to a hand-written reference
//! (benches/avm_case_reference.wgsl). The hand-written shader must declare the
//! same bindings with the same layouts as the generated one (it runs on the
//! [`Prepared`] buffers and bind groups as they are); its pipeline is built
//! once against the cached pipeline's bind group layouts, so frame timings
//! exclude pipeline creation.

use super::{Prepared, RenderError, Renderer};
use crate::graph::SceneGraph;

/// A render pipeline from hand-written WGSL, compatible with the bind groups
/// of the [`Prepared`] graph it was built for.
pub struct HandWritten {
    pipeline: wgpu::RenderPipeline,
    structure_hash: String,
}

impl Renderer {
    /// Builds a pipeline from `wgsl` (entry points `vs_main` and `fs_main`)
    /// with the bind group layouts of `p`'s pipeline. Shader and pipeline
    /// validation errors come back as [`RenderError::Gpu`].
    pub fn hand_written(&self, p: &Prepared, wgsl: &str) -> Result<HandWritten, RenderError> {
        let pipeline = self.pipeline_like(p, wgsl, "hand-written shader")?;
        Ok(HandWritten { pipeline, structure_hash: p.structure_hash().to_string() })
    }

    /// A ray-casting pipeline from `wgsl` on the bind group layouts of `p`'s
    /// cached pipeline, so it draws with `p`'s buffers and bind groups as they
    /// are (the hand-written shader, the statistics variant).
    pub(super) fn pipeline_like(&self, p: &Prepared, wgsl: &str, label: &str) -> Result<wgpu::RenderPipeline, RenderError> {
        let cached = self
            .pipelines
            .get(p.structure_hash())
            .ok_or_else(|| RenderError::Gpu(format!("no pipeline cached for structure {}", p.structure_hash())))?;
        super::raycast::raycast_pipeline(&self.gpu.device, &cached.layouts, wgsl, label)
    }

    /// [`Renderer::render_image`] with the hand-written pipeline: same frame
    /// uniform, bind groups, target and readback.
    pub fn render_image_hand_written(
        &self,
        p: &Prepared,
        g: &SceneGraph,
        size: [u32; 2],
        hw: &HandWritten,
    ) -> Result<image::RgbaImage, RenderError> {
        if hw.structure_hash != p.structure_hash() {
            return Err(RenderError::Gpu(format!(
                "hand-written pipeline was built for structure {}, not {}",
                hw.structure_hash,
                p.structure_hash()
            )));
        }
        self.render_image_with(&hw.pipeline, p, g, size)
    }
}
