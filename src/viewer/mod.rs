//! The interactive viewer, `volgraph view GRAPH | FILE...` (eframe/egui on
//! wgpu). It owns the UI only: the 3D view draws with the same
//! [`crate::render::Renderer`] as `volgraph render`, on eframe's device (see
//! [`view3d`]); the scene graph stays the model every widget edits, so a saved
//! case reproduces the view. Parameter and camera edits are uniform writes;
//! structural edits (node editor) are checked and compiled in a background
//! thread while the last good pipeline keeps drawing, and errors are shown on
//! the offending node.
//!
//! Modules: `app` (state, files, edits, the frame loop), one per panel
//! (`top_bar`, `side_panel`, `view3d_ui`, `slices_ui`), `view3d` (the paint
//! callback), [`slices`] (CPU MPR), `tf_editor`, [`node_editor`] (egui-snarl;
//! its model edits are public for tests), [`camera`] (orbit/pan/zoom/standard
//! views), [`scene`] (graph queries and parameter edits), `widgets`
//! (parameter widgets from the registry's types), `worker` (background
//! threads below the UI thread's priority).

mod app;
pub mod camera;
pub mod node_editor;
pub mod scene;
pub mod script;
mod side_panel;
pub mod slices;
mod slices_ui;
mod tf_editor;
mod top_bar;
mod view3d;
mod view3d_ui;
mod widgets;
mod worker;

pub use app::{Source, Viewer, ViewerOptions, default_quicklook};

/// eframe's wgpu setup with volgraph's device ([`crate::render::device_descriptor`]):
/// the viewer's volumes then take the bytes `render`'s do (int16 at 2 bytes a
/// voxel where the adapter has 16-bit normalized textures).
pub fn wgpu_configuration() -> egui_wgpu::WgpuConfiguration {
    let mut setup = egui_wgpu::WgpuSetupCreateNew::without_display_handle();
    setup.device_descriptor = std::sync::Arc::new(crate::render::device_descriptor);
    egui_wgpu::WgpuConfiguration { wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(setup), ..Default::default() }
}

/// Opens the viewer window (eframe, wgpu backend) and runs until it closes.
/// `window` is the inner size in points. Native only: in a browser eframe
/// runs on a canvas instead (issue 17), not in a window of its own.
#[cfg(not(target_arch = "wasm32"))]
pub fn run(reg: crate::registry::Registry, source: Source, opts: ViewerOptions, window: [f32; 2]) -> Result<(), String> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size(window).with_title("volgraph"),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: wgpu_configuration(),
        ..Default::default()
    };
    eframe::run_native(
        "volgraph",
        native,
        Box::new(move |cc| {
            let rs = cc.wgpu_render_state.clone().ok_or("eframe did not start its wgpu renderer")?;
            Ok(Box::new(App(Viewer::new(rs, reg, source, opts))))
        }),
    )
    .map_err(|e| format!("cannot open the viewer window: {e}"))
}

#[cfg(not(target_arch = "wasm32"))]
struct App(Viewer);

#[cfg(not(target_arch = "wasm32"))]
impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.0.show(ui);
    }

    /// A `--script` plays its input events through egui, as a user's would arrive.
    fn raw_input_hook(&mut self, _ctx: &egui::Context, raw_input: &mut egui::RawInput) {
        raw_input.events.extend(self.0.take_script_events());
    }
}
