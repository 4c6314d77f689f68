//! The GPU the renderer draws with: opening an adapter and device (a real
//! GPU, or lavapipe), the sink that turns uncaught wgpu errors into frame
//! errors, the record of a lost device, the faults tests can force, and a
//! one-line description for reports.
//!
//! # Faults
//! Running out of GPU memory and losing the device (a driver reset, a GPU
//! removed) are rare and hard to cause on purpose, so tests force them:
//! [`Gpu::inject`] (or, for a whole process such as `volgraph render`, the
//! environment variable [`FAULT_ENV`] = `oom-upload` | `oom-render` |
//! `device-lost`) makes the next volume upload or frame fail as a real one
//! would, through the same error path. A forced device loss is real: the
//! device is destroyed (`wgpu::Device::destroy`) and wgpu reports it lost.

use super::RenderError;
use std::sync::{Arc, Mutex};

/// Names a fault to force in every GPU the process opens (tests only).
pub const FAULT_ENV: &str = "VOLGRAPH_FAULT";

/// A failure [`Gpu::inject`] forces once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Fault {
    /// The next 3D texture (a volume, gradients, a mask) fails to allocate.
    OutOfMemoryOnUpload,
    /// The next frame's render target fails to allocate.
    OutOfMemoryOnRender,
    /// The device is destroyed before the next frame is drawn.
    LoseDevice,
}

impl Fault {
    /// The [`FAULT_ENV`] spelling.
    pub fn parse(s: &str) -> Option<Fault> {
        match s {
            "oom-upload" => Some(Fault::OutOfMemoryOnUpload),
            "oom-render" => Some(Fault::OutOfMemoryOnRender),
            "device-lost" => Some(Fault::LoseDevice),
            _ => None,
        }
    }
}

/// The wgpu device and queue.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    /// GPU errors no error scope caught; wgpu's default handler would panic,
    /// ours records them and the next frame returns them as an error.
    uncaptured: Arc<Mutex<Vec<String>>>,
    /// Why the device was lost, once wgpu has said so.
    lost: Arc<Mutex<Option<String>>>,
    /// Faults forced by [`Gpu::inject`] and not yet taken.
    faults: Mutex<Vec<Fault>>,
}

/// The device volgraph asks an adapter for, in `render` and in the viewer
/// (eframe's device is opened with it too, so both hold volumes alike):
/// 16-bit normalized textures where the adapter has them (int16/uint16
/// volumes at 2 bytes a voxel instead of 4), and every sampled-texture
/// binding it offers (each volume binds a texture, two when shaded from
/// precomputed gradients; the downlevel 16 would cap a graph at 7 such
/// volumes), on the downlevel limits at the adapter's resolutions.
pub fn device_descriptor(adapter: &wgpu::Adapter) -> wgpu::DeviceDescriptor<'static> {
    wgpu::DeviceDescriptor {
        label: Some("volgraph"),
        required_features: adapter.features() & wgpu::Features::TEXTURE_FORMAT_16BIT_NORM,
        required_limits: wgpu::Limits {
            max_sampled_textures_per_shader_stage: adapter.limits().max_sampled_textures_per_shader_stage,
            ..wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits())
        },
        experimental_features: wgpu::ExperimentalFeatures::disabled(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: wgpu::Trace::Off,
    }
}

impl Gpu {
    /// Whether the device can hold 16-bit volumes as `R16Unorm` textures
    /// (wgpu's TEXTURE_FORMAT_16BIT_NORM; absent on the web and on some
    /// devices someone else opened, such as the viewer's).
    pub fn has_r16_unorm(&self) -> bool {
        self.device.features().contains(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM)
    }

    /// Opens the first adapter wgpu offers (a real GPU, or lavapipe), with
    /// [`device_descriptor`].
    pub fn new() -> Result<Gpu, RenderError> {
        pollster::block_on(Gpu::open())
    }

    /// [`Gpu::new`] without blocking: where a thread must not wait (a
    /// browser's), await it instead.
    pub async fn open() -> Result<Gpu, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if std::env::var_os("WGPU_BACKEND").is_none() {
            desc.backends = wgpu::Backends::PRIMARY;
        }
        let instance = wgpu::Instance::new(desc);
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                compatible_surface: None,
                force_fallback_adapter: false,
                apply_limit_buckets: false,
            })
            .await
            .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let (device, queue) = adapter.request_device(&device_descriptor(&adapter)).await.map_err(|e| RenderError::Device(e.to_string()))?;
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
        let lost = Arc::new(Mutex::new(None));
        let record = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut l) = record.lock() {
                let why = match reason {
                    wgpu::DeviceLostReason::Destroyed => "the device was destroyed",
                    wgpu::DeviceLostReason::Unknown => "the driver gave up on it",
                };
                *l = Some(if message.is_empty() { why.to_string() } else { format!("{why}: {message}") });
            }
        });
        let faults = std::env::var(FAULT_ENV).ok().and_then(|s| Fault::parse(&s)).into_iter().collect();
        Gpu { device, queue, adapter_info, uncaptured, lost, faults: Mutex::new(faults) }
    }

    /// Forces `fault` once, at the next point where it can happen.
    pub fn inject(&self, fault: Fault) {
        if let Ok(mut f) = self.faults.lock() {
            f.push(fault);
        }
    }

    /// Whether `fault` was forced; it is then taken (it happens once).
    pub(super) fn take_fault(&self, fault: Fault) -> bool {
        let Ok(mut f) = self.faults.lock() else { return false };
        match f.iter().position(|x| *x == fault) {
            Some(i) => {
                f.remove(i);
                true
            }
            None => false,
        }
    }

    /// Why the device was lost, if it was: nothing drawn on it can come back.
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|l| l.clone())
    }

    /// An error when the device is lost.
    pub(super) fn check_lost(&self) -> Result<(), RenderError> {
        match self.lost() {
            Some(why) => Err(RenderError::DeviceLost(why)),
            None => Ok(()),
        }
    }

    /// Errors recorded since the last call (see `uncaptured`); a lost device
    /// first, since the errors after it only repeat that.
    pub fn take_errors(&self) -> Result<(), RenderError> {
        let errors = self.uncaptured.lock().map(|mut v| std::mem::take(&mut *v)).unwrap_or_default();
        self.check_lost()?;
        if errors.is_empty() { Ok(()) } else { Err(RenderError::Gpu(errors.join("; "))) }
    }

    /// Runs `allocate` inside an out-of-memory error scope: a failed GPU
    /// allocation (or a forced `fault`) becomes [`RenderError::OutOfMemory`]
    /// naming `what` and its `bytes`, and nothing half-made is kept.
    pub(super) fn allocate<T>(&self, what: &str, bytes: u64, fault: Fault, allocate: impl FnOnce() -> T) -> Result<T, RenderError> {
        self.check_lost()?;
        let oom = || RenderError::OutOfMemory { what: what.to_string(), bytes };
        if self.take_fault(fault) {
            return Err(oom());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let made = allocate();
        match pollster::block_on(scope.pop()) {
            Some(_) => Err(oom()),
            None => Ok(made),
        }
    }

    /// "llvmpipe (LLVM 15.0.6, 256 bits) / Vulkan", for reports and benchmarks.
    pub fn describe(&self) -> String {
        format!("{} / {:?}", self.adapter_info.name, self.adapter_info.backend)
    }
}
