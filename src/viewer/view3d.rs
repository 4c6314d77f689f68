//! The 3D view: the same [`Renderer`] as `volgraph render`, on eframe's
//! device, drawing into an offscreen [`TARGET_FORMAT`] texture from inside
//! egui's frame ([`egui_wgpu::CallbackTrait::prepare`], recorded into egui's
//! own encoder before egui's pass). The texture is registered with egui and
//! shown as an image, so a low-resolution frame scales up while interacting.
//! The graph the core holds is the last one that compiled: a broken edit
//! never reaches it, and the last good pipeline keeps drawing.
//!
//! Progressive refinement in time: a still frame larger than the pixel
//! budget of one UI frame is drawn band by band ([`Renderer::draw_rows`])
//! into a second texture over the next UI frames, while the last whole
//! image stays on screen; when its last band is drawn the two textures
//! swap. A change restarts it. The budget is learned from the UI frames'
//! times (about 33 ms a frame), and while the view is dragged or edited
//! whole frames are drawn at the resolution that budget allows.

use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::render::{Prepared, Renderer, TARGET_FORMAT};
use std::sync::{Arc, Mutex};

pub struct Target {
    /// Owned here so the texture lives as long as the view egui samples.
    texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    pub size: [u32; 2],
}

/// Shared between the app and the paint callback.
pub struct Core {
    pub renderer: Renderer,
    pub prepared: Option<Prepared>,
    /// The graph `prepared` draws (the last good one).
    pub graph: Option<SceneGraph>,
    pub reg: Arc<Registry>,
    pub target: Option<Target>,
    /// A frame must be drawn at the next prepare.
    pub dirty: bool,
    /// Frames drawn so far.
    pub drawn: u64,
    /// The renderer has a device of its own (not egui's): frames are read
    /// back and shown as an egui image instead of drawn into `target`.
    pub own_device: bool,
    /// The size of the last frame drawn that way.
    pub own_size: [u32; 2],
    /// The still frame being refined band by band (shown once whole).
    pub back: Option<Target>,
    /// Rows of `back` drawn so far for the frame due (`None`: none yet).
    pub refined_rows: Option<u32>,
    /// The frame due is refined in bands into `back` (a still frame larger
    /// than the budget), not drawn whole into `target`.
    pub refine: bool,
    /// Pixels one UI frame may draw.
    pub budget_px: u32,
    /// `back` became `target`: egui's texture must be pointed at it.
    pub swapped: bool,
    /// The most pixels one UI frame drew so far (tests hold it to the budget).
    pub max_pixels_per_frame: u64,
    /// The structure `budget_px` was learned on, and the budgets learned on
    /// others: a pixel of a new structure (a MIP instead of a skipping
    /// front-to-back) may cost many times what one of the last did.
    budget_structure: Option<String>,
    budgets: std::collections::BTreeMap<String, u32>,
}

/// The pixel budget of a UI frame before any frame time is measured.
pub const INITIAL_BUDGET_PX: u32 = 16_384;
/// The smallest pixel budget of a UI frame.
pub const MIN_BUDGET_PX: u32 = 1024;

/// The next pixel budget after a UI frame that drew 3D work took `ms`:
/// scaled towards 33 ms when it took over 40 ms (by at most half), grown by
/// a quarter when it took under 25 ms, kept in between; 1024 px to 16 Mpx.
pub fn next_budget(budget_px: u32, ms: f32) -> u32 {
    let b = budget_px as f32;
    let next = if ms > 40.0 {
        b * (33.0 / ms).max(0.5)
    } else if ms < 25.0 {
        b * 1.25
    } else {
        b
    };
    next.clamp(MIN_BUDGET_PX as f32, (1u32 << 24) as f32) as u32
}

impl Core {
    pub fn new(renderer: Renderer, reg: Arc<Registry>) -> Core {
        Core {
            renderer,
            prepared: None,
            graph: None,
            reg,
            target: None,
            dirty: true,
            drawn: 0,
            own_device: false,
            own_size: [0, 0],
            back: None,
            refined_rows: None,
            refine: false,
            budget_px: INITIAL_BUDGET_PX,
            swapped: false,
            max_pixels_per_frame: 0,
            budget_structure: None,
            budgets: std::collections::BTreeMap::new(),
        }
    }

    /// Keeps `budget_px` that of the structure being drawn: on a change the
    /// old one's budget is kept for a return to it, and the new one starts
    /// from what it had before, or a quarter of the current budget when it
    /// is new (the budget then grows by a quarter a frame while frames are fast).
    pub fn follow_structure(&mut self) {
        let Some(hash) = self.prepared.as_ref().map(|p| p.structure_hash().to_string()) else { return };
        if self.budget_structure.as_deref() == Some(hash.as_str()) {
            return;
        }
        if let Some(old) = self.budget_structure.take() {
            self.budgets.insert(old, self.budget_px);
            self.budget_px = self.budgets.get(&hash).copied().unwrap_or((self.budget_px / 4).max(MIN_BUDGET_PX));
        }
        self.budget_structure = Some(hash);
    }

    /// Something the frame shows changed: draw it again (a refinement
    /// under way starts over).
    pub fn invalidate(&mut self) {
        self.dirty = true;
        self.refined_rows = None;
    }

    /// Whether frames are read back and shown as an egui image
    /// ([`Core::draw_own`]) rather than drawn into `target`: on a device of
    /// its own, and for stereo (two eyes composed into one image).
    pub fn reads_back(&self) -> bool {
        self.own_device || self.graph.as_ref().is_some_and(|g| g.scene.stereo.mode != crate::graph::StereoMode::Off)
    }

    /// Read back ([`Core::reads_back`]): draws the frame if it is due and returns it.
    pub fn draw_own(&mut self, size: [u32; 2]) -> Option<Result<image::RgbaImage, crate::render::RenderError>> {
        if self.own_size != size {
            self.own_size = size;
            self.dirty = true;
        }
        let (true, Some(p), Some(g)) = (self.dirty, &self.prepared, &self.graph) else { return None };
        let frame = self.renderer.render_view(p, g, size);
        if frame.is_ok() {
            self.drawn += 1;
            self.dirty = false;
        }
        Some(frame)
    }

    /// Makes sure the target has `size`; returns whether it was (re)created.
    pub fn ensure_target(&mut self, size: [u32; 2]) -> bool {
        if self.target.as_ref().is_some_and(|t| t.size == size) {
            return false;
        }
        self.target = Some(self.new_target(size));
        self.invalidate();
        true
    }

    /// Makes sure the refinement texture has `size` (a new one restarts the
    /// refinement).
    pub fn ensure_back(&mut self, size: [u32; 2]) {
        if self.back.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        self.back = Some(self.new_target(size));
        self.refined_rows = None;
    }

    /// The rows a band of a frame `width` pixels wide may have.
    pub fn band_rows(&self, width: u32) -> u32 {
        (self.budget_px / width.max(1)).max(1)
    }

    fn new_target(&self, size: [u32; 2]) -> Target {
        let texture = self.renderer.gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("volgraph view"),
            size: wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: TARGET_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Target { texture, view, size }
    }

    /// The shown target's pixels, read back (tests).
    pub fn read_target(&self) -> Option<image::RgbaImage> {
        crate::render::read_rgba(&self.renderer.gpu, &self.target.as_ref()?.texture).ok()
    }
}

/// Draws the ray caster into the core's target during egui's prepare.
pub struct RayCast(pub Arc<Mutex<Core>>);

impl egui_wgpu::CallbackTrait for RayCast {
    fn prepare(
        &self,
        _device: &wgpu::Device,
        _queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        _resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Ok(mut guard) = self.0.lock() else { return Vec::new() };
        let c = &mut *guard;
        if !c.dirty {
            return Vec::new();
        }
        if c.refine {
            // One band of the still frame into `back`; the shown target keeps the last whole image.
            if let (Some(p), Some(g), Some(b)) = (&c.prepared, &c.graph, &c.back) {
                let start = c.refined_rows.unwrap_or(0);
                let end = (start + c.band_rows(b.size[0])).min(b.size[1]);
                c.renderer.draw_rows(p, g, encoder, &b.view, b.size, start..end);
                c.max_pixels_per_frame = c.max_pixels_per_frame.max((end - start) as u64 * b.size[0] as u64);
                if end >= b.size[1] {
                    std::mem::swap(&mut c.target, &mut c.back);
                    c.swapped = true;
                    c.refined_rows = None;
                    c.drawn += 1;
                    c.dirty = false;
                } else {
                    c.refined_rows = Some(end);
                }
            }
        } else if let (Some(p), Some(g), Some(t)) = (&c.prepared, &c.graph, &c.target) {
            c.renderer.draw(p, g, encoder, &t.view, t.size);
            c.max_pixels_per_frame = c.max_pixels_per_frame.max(t.size[0] as u64 * t.size[1] as u64);
            c.drawn += 1;
            c.dirty = false;
        }
        Vec::new()
    }

    fn paint(&self, _info: egui::PaintCallbackInfo, _pass: &mut wgpu::RenderPass<'static>, _resources: &egui_wgpu::CallbackResources) {
        // Nothing: egui shows the target as an image in the same frame.
    }
}

#[cfg(test)]
mod tests {
    use super::next_budget;

    #[test]
    fn the_budget_steers_ui_frames_towards_33_ms() {
        assert_eq!(next_budget(10_000, 66.0), 5_000, "twice too slow: half the pixels");
        assert_eq!(next_budget(10_000, 400.0), 5_000, "never less than half at once");
        assert_eq!(next_budget(10_000, 30.0), 10_000, "near 33 ms: kept");
        assert_eq!(next_budget(10_000, 10.0), 12_500, "fast: a quarter more");
        assert_eq!(next_budget(1_100, 500.0), 1_024, "a floor");
        // Frames that cost time in proportion to their pixels settle in the band.
        let (mut b, us_per_px) = (INITIAL, 6.0);
        for _ in 0..40 {
            b = next_budget(b, b as f32 * us_per_px / 1000.0);
        }
        let ms = b as f32 * us_per_px / 1000.0;
        assert!((25.0..=40.0).contains(&ms), "settled at {ms} ms a frame");
    }

    const INITIAL: u32 = super::INITIAL_BUDGET_PX;
}
