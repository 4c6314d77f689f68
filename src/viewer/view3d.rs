//! The 3D view: the same [`Renderer`] as `volgraph render`, on eframe's
//! device, drawing into an offscreen [`TARGET_FORMAT`] texture from inside
//! egui's frame ([`egui_wgpu::CallbackTrait::prepare`], recorded into egui's
//! own encoder before egui's pass). The texture is registered with egui and
//! shown as an image, so a low-resolution frame scales up while interacting.
//! The graph the core holds is the last one that compiled: a broken edit
//! never reaches it, and the last good pipeline keeps drawing.

use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::render::{Prepared, Renderer, TARGET_FORMAT};
use std::sync::{Arc, Mutex};

pub struct Target {
    /// Owned here so the texture lives as long as the view egui samples.
    _texture: wgpu::Texture,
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
}

impl Core {
    pub fn new(renderer: Renderer, reg: Arc<Registry>) -> Core {
        Core { renderer, prepared: None, graph: None, reg, target: None, dirty: true, drawn: 0, own_device: false, own_size: [0, 0] }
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
        self.target = Some(Target { _texture: texture, view, size });
        self.dirty = true;
        true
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
        if c.dirty
            && let (Some(p), Some(g), Some(t)) = (&c.prepared, &c.graph, &c.target)
        {
            c.renderer.draw(p, g, encoder, &t.view, t.size);
            c.drawn += 1;
            c.dirty = false;
        }
        Vec::new()
    }

    fn paint(&self, _info: egui::PaintCallbackInfo, _pass: &mut wgpu::RenderPass<'static>, _resources: &egui_wgpu::CallbackResources) {
        // Nothing: egui shows the target as an image in the same frame.
    }
}
