//! The GPU the renderer draws with: opening an adapter and device (a real
//! GPU, or lavapipe), the sink that turns uncaught wgpu errors into frame
//! errors, and a one-line description for reports.

use super::RenderError;
use std::sync::{Arc, Mutex};

/// The wgpu device and queue.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    /// GPU errors no error scope caught; wgpu's default handler would panic,
    /// ours records them and the next frame returns them as an error.
    uncaptured: Arc<Mutex<Vec<String>>>,
}

impl Gpu {
    /// Whether the device can hold 16-bit volumes as `R16Unorm` textures
    /// (wgpu's TEXTURE_FORMAT_16BIT_NORM; absent on the web and on some
    /// devices someone else opened, such as the viewer's).
    pub fn has_r16_unorm(&self) -> bool {
        self.device.features().contains(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM)
    }

    /// Opens the first adapter wgpu offers (a real GPU, or lavapipe).
    pub fn new() -> Result<Gpu, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if std::env::var_os("WGPU_BACKEND").is_none() {
            desc.backends = wgpu::Backends::PRIMARY;
        }
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            compatible_surface: None,
            force_fallback_adapter: false,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("volgraph"),
            // 16-bit normalized textures hold int16/uint16 volumes at 2 bytes a voxel.
            required_features: adapter.features() & wgpu::Features::TEXTURE_FORMAT_16BIT_NORM,
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(Gpu::from_device(device, queue, adapter_info))
    }

    /// Wraps a device and queue someone else opened (the viewer: eframe's),
    /// so the viewer draws with the same [`Renderer`](super::Renderer) as
    /// `render`. Installs the same uncaptured-error sink as [`Gpu::new`]
    /// (replacing the owner's handler: a wgpu validation error then shows as
    /// a frame error instead of a panic). Needs only the features and limits
    /// [`Gpu::new`] asks for.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, adapter_info: wgpu::AdapterInfo) -> Gpu {
        let uncaptured = Arc::new(Mutex::new(Vec::new()));
        let sink = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        Gpu { device, queue, adapter_info, uncaptured }
    }

    /// Errors recorded since the last call (see `uncaptured`).
    pub fn take_errors(&self) -> Result<(), RenderError> {
        let errors = self.uncaptured.lock().map(|mut v| std::mem::take(&mut *v)).unwrap_or_default();
        if errors.is_empty() { Ok(()) } else { Err(RenderError::Gpu(errors.join("; "))) }
    }

    /// "llvmpipe (LLVM 15.0.6, 256 bits) / Vulkan", for reports and benchmarks.
    pub fn describe(&self) -> String {
        format!("{} / {:?}", self.adapter_info.name, self.adapter_info.backend)
    }
}
