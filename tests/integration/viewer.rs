//! The viewer, headless: egui_kittest drives the real UI with simulated
//! input and renders it with egui-wgpu on lavapipe. The 3D view is kept at
//! ≤ 96 pixels (software Vulkan).

use crate::common;
use volgraph::diag::Code;

use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, wgpu::WgpuTestRenderer};
use volgraph::viewer::slices::Axis;
use volgraph::viewer::{Source, Viewer, ViewerOptions, node_editor};

fn harness() -> Option<Harness<'static, Viewer>> {
    let h = harness_on(Source::Graph(common::root().join("graphs/demo.toml")))?;
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    assert!(h.state().graph().is_some(), "the demo case loaded");
    Some(h)
}

fn harness_on(source: Source) -> Option<Harness<'static, Viewer>> {
    harness_with(source, common::registry())
}

fn harness_with(source: Source, reg: volgraph::registry::Registry) -> Option<Harness<'static, Viewer>> {
    harness_opts(source, reg, ViewerOptions { max_res: 96, ..Default::default() })
}

/// Presses the primary button at `start` and moves `moves` steps of `step`
/// with it held, a UI frame each; returns where the pointer is (to drop there).
fn press_and_move(h: &mut Harness<'static, Viewer>, start: egui::Pos2, step: egui::Vec2, moves: u32) -> egui::Pos2 {
    h.drag_at(start);
    h.step();
    for k in 1..=moves {
        h.hover_at(start + step * k as f32);
        h.step();
    }
    start + step * moves as f32
}

fn harness_opts(source: Source, reg: volgraph::registry::Registry, opts: ViewerOptions) -> Option<Harness<'static, Viewer>> {
    if std::env::var_os("VOLGRAPH_SKIP_GPU").is_some() {
        eprintln!("skipping viewer test (VOLGRAPH_SKIP_GPU is set)");
        return None;
    }
    // The harness's device is volgraph's, as eframe's is in `volgraph view`.
    let mut setup = egui_kittest::wgpu::default_wgpu_setup();
    if let egui_wgpu::WgpuSetup::CreateNew(new) = &mut setup {
        new.device_descriptor = std::sync::Arc::new(volgraph::render::device_descriptor);
    }
    let rs = egui_kittest::wgpu::create_render_state(setup, egui_wgpu::RendererOptions::PREDICTABLE);
    // The harness's frame times are simulated (0.1 s a step): nothing to learn
    // a frame budget from, so a fixed one (whole frames unless a test sets less).
    let opts = ViewerOptions { frame_budget_px: opts.frame_budget_px.or(Some(1 << 20)), ..opts };
    let viewer = Viewer::new(rs.clone(), reg, source, opts);
    let mut h = Harness::builder()
        .with_size(egui::vec2(800.0, 600.0))
        // 0.1 s per step: two clicks one step apart make a double-click (egui: < 0.3 s).
        .with_step_dt(0.1)
        .renderer(WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(|ui, v: &mut Viewer| v.show(ui), viewer);
    settle(&mut h);
    Some(h)
}

/// Steps until loading and compiling are done and the view has stopped
/// refining (each step is 0.1 s of UI time; the real wait is bounded).
fn settle(h: &mut Harness<'static, Viewer>) {
    let start = std::time::Instant::now();
    while h.state().is_loading() || h.state().is_busy() {
        h.step();
        if h.state().is_busy() {
            // A 3D frame is drawn during render, not during step.
            let _ = h.render();
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
        assert!(start.elapsed().as_secs() < 120, "viewer did not settle: {:?}", h.state().error());
    }
    h.run_steps(5);
}

/// The 3D view's pixels in a rendered UI image.
fn view3d(h: &mut Harness<'static, Viewer>) -> image::RgbaImage {
    let img = h.render().expect("render");
    let r = h.state().view3d_rect();
    image::imageops::crop_imm(&img, r.left() as u32, r.top() as u32, r.width() as u32, r.height() as u32).to_image()
}

/// One slice view's pixels in a rendered UI image.
fn slice(h: &mut Harness<'static, Viewer>, axis: Axis) -> image::RgbaImage {
    let img = h.render().expect("render");
    let r = h.state().slice_rect(axis);
    image::imageops::crop_imm(&img, r.left() as u32, r.top() as u32, r.width() as u32, r.height() as u32).to_image()
}

fn differing(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    a.pixels().zip(b.pixels()).filter(|(x, y)| x.0.iter().zip(y.0).any(|(p, q)| p.abs_diff(q) > 8)).count()
}

fn distinct(a: &image::RgbaImage) -> usize {
    a.pixels().map(|p| p.0).collect::<std::collections::BTreeSet<_>>().len()
}

#[test]
fn viewer_drag_slider_and_node_editor() {
    let Some(mut h) = harness() else { return };
    let still_size = h.state().render_size();
    assert_eq!(still_size[0].max(still_size[1]), 96, "still frames at --max-res");
    let before = view3d(&mut h);
    common::keep(&before, "viewer_3d_before.png");
    assert!(distinct(&before) > 200, "the 3D view shows the volume ({} colours)", distinct(&before));
    let builds = h.state().pipeline_builds();
    assert_eq!(builds, 1);

    // A drag on the 3D view orbits the camera and changes the image.
    let eye = h.state().graph().unwrap().camera.eye;
    let c = h.state().view3d_rect().center();
    h.hover_at(c);
    h.step();
    let end = press_and_move(&mut h, c, egui::vec2(12.0, 4.0), 6);
    let moving = h.state().render_size();
    assert!(moving[0] < still_size[0] && moving[1] < still_size[1], "reduced resolution while dragging: {moving:?} < {still_size:?}");
    h.drop_at(end);
    h.step();
    assert_ne!(h.state().graph().unwrap().camera.eye, eye, "the drag moved the camera");
    settle(&mut h);
    assert_eq!(h.state().render_size(), still_size, "refined when still");
    let orbited = view3d(&mut h);
    common::keep(&orbited, "viewer_3d_orbited.png");
    let n = differing(&before, &orbited);
    assert!(n > 500, "the orbit changed the drawn image ({n} pixels)");
    assert_eq!(h.state().pipeline_builds(), builds, "camera edits build no pipeline");

    // A slider (the T1's opacity) changes the image and builds no pipeline.
    let op0 = h.state().graph().unwrap().node(2).unwrap().params.get("opacity").cloned();
    let r = h.get_all_by_label("opacity").next().expect("an opacity slider").rect();
    let p = egui::pos2(r.left() + r.width() * 0.95, r.center().y);
    h.hover_at(p);
    h.step();
    h.drag_at(p);
    h.step();
    h.drop_at(p);
    h.step();
    let op1 = h.state().graph().unwrap().node(2).unwrap().params.get("opacity").cloned();
    assert_ne!(op0, op1, "the slider changed node 2's opacity");
    settle(&mut h);
    let opaque = view3d(&mut h);
    common::keep(&opaque, "viewer_3d_opacity.png");
    let n = differing(&orbited, &opaque);
    assert!(n > 300, "the opacity change altered the image ({n} pixels)");
    assert_eq!(h.state().pipeline_builds(), builds, "a slider builds no pipeline");

    // Slice views: right-drag is window/level, the wheel steps through
    // slices, a double-click on the 3D view picks the first visible surface.
    let w0 = h.state().graph().unwrap().node(2).unwrap().params.get("window_width").cloned();
    let a = h.state().slice_rect(Axis::Axial).center();
    let press = |h: &mut Harness<'static, Viewer>, pos, button, pressed| {
        h.event(egui::Event::PointerButton { pos, button, pressed, modifiers: egui::Modifiers::NONE });
    };
    h.hover_at(a);
    h.step();
    press(&mut h, a, egui::PointerButton::Secondary, true);
    h.step();
    for k in 1..=4 {
        h.hover_at(a + egui::vec2(10.0 * k as f32, 0.0));
        h.step();
    }
    press(&mut h, a + egui::vec2(40.0, 0.0), egui::PointerButton::Secondary, false);
    h.step();
    let w1 = h.state().graph().unwrap().node(2).unwrap().params.get("window_width").cloned();
    assert_ne!(w0, w1, "right-drag in a slice view changed the window");
    let z0 = h.state().crosshair().z;
    h.hover_at(a);
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: egui::vec2(0.0, 1.0),
        modifiers: egui::Modifiers::NONE,
        phase: egui::TouchPhase::Move,
    });
    h.step();
    assert!(h.state().crosshair().z > z0, "the wheel moved the axial slice up");
    let before_pick = h.state().crosshair();
    let c = h.state().view3d_rect().center();
    h.hover_at(c);
    h.step();
    // Two clicks a step apart: a double-click.
    for _ in 0..2 {
        press(&mut h, c, egui::PointerButton::Primary, true);
        press(&mut h, c, egui::PointerButton::Primary, false);
        h.step();
    }
    wait_for_picks(&mut h);
    let picked = h.state().crosshair();
    assert!(picked.distance(before_pick) > 5.0, "double-click picked a surface point: {picked:?} ({})", h.state().status());
    h.get_by_label("A").click();
    h.step();
    let cam = &h.state().graph().unwrap().camera;
    assert!(cam.eye[1] > cam.target[1] + 50.0 && (cam.eye[0] - cam.target[0]).abs() < 1e-3, "A looks from anterior: {cam:?}");
    settle(&mut h);
    assert_eq!(h.state().pipeline_builds(), builds, "view and slice interaction build no pipeline");
    let opaque = view3d(&mut h);

    // Node editor model: a clip plane without its master plane is an error
    // shown on that node, and the last good pipeline keeps drawing.
    let hash0 = h.state().structure_hash().unwrap();
    let good = h.state().render_image([48, 48]).expect("render");
    let mut clip = 0;
    h.state_mut().edit(|g, reg| {
        clip = node_editor::add_node(g, "clip.plane");
        node_editor::insert_after(g, reg, 1, clip);
    });
    settle(&mut h);
    assert!(h.state().node_errors().contains_key(&clip), "error on the clip node: {:?}", h.state().node_errors());
    assert_eq!(h.state().structure_hash().unwrap(), hash0, "the broken graph never replaced the drawn one");
    // (The error text above the views moves them, so compare the drawn graph offscreen.)
    let still = view3d(&mut h);
    assert!(distinct(&still) > 200, "the view is not blank while the graph is broken");
    assert_eq!(common::max_diff(&good, &h.state().render_image([48, 48]).expect("render")), 0, "the last good pipeline keeps drawing");

    // Wiring the master plane fixes it: new structure, one new pipeline, a cut image.
    h.state_mut().edit(|g, reg| {
        let plane = node_editor::add_node(g, "control.plane");
        node_editor::connect(g, reg, plane, clip, "plane");
    });
    settle(&mut h);
    assert!(h.state().node_errors().is_empty(), "{:?}", h.state().node_errors());
    assert_ne!(h.state().structure_hash().unwrap(), hash0, "the structure hash changed");
    assert_eq!(h.state().pipeline_builds(), builds + 1, "one pipeline for the new structure");
    let cut = view3d(&mut h);
    common::keep(&cut, "viewer_3d_clipped.png");
    let n = differing(&opaque, &cut);
    assert!(n > 300, "the clip plane changed what is drawn ({n} pixels)");
}

#[test]
fn viewer_case_save_load_renders_identically() {
    let Some(mut h) = harness() else { return };
    // Edit camera and a parameter the way the UI does, then save the case.
    h.state_mut().edit(|g, _| {
        volgraph::viewer::camera::orbit(&mut g.camera, 30.0, -10.0);
        volgraph::viewer::scene::set_param(g, 5, "window_width", volgraph::value::Value::Float(90.0));
    });
    settle(&mut h);
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("sub/case.toml");
    std::fs::create_dir_all(case.parent().unwrap()).unwrap();
    h.state_mut().save_case(&case).expect("save");
    let original = h.state().render_image([64, 64]).expect("render");
    let g = volgraph::graph::file::load(&case).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    assert_eq!(&g.camera, &h.state().graph().unwrap().camera, "camera saved");
    let reg = common::registry();
    let mut r = common::renderer().expect("renderer");
    let p = r.prepare(&g, &reg).expect("prepare reloaded");
    let reloaded = r.render_image(&p, &g, [64, 64]).expect("render reloaded");
    common::keep(&original, "viewer_case_original.png");
    assert_eq!(common::max_diff(&original, &reloaded), 0, "save → load → render gives the identical image");
}

#[test]
fn viewer_opens_a_broken_graph_and_recovers_when_it_is_fixed() {
    // The demo with its compositor unplugged: loads, fails the check.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(common::root().join("graphs/demo.toml")).unwrap();
    let text = text.replace("inputs = { in = 7 }", "inputs = { }").replace("../data/", &format!("{}/data/", common::root().display()));
    let path = dir.path().join("broken.toml");
    std::fs::write(&path, text).unwrap();
    let Some(mut h) = harness_on(Source::Graph(path)) else { return };
    assert!(h.state().graph().is_some(), "a graph that fails the check still opens");
    assert!(
        h.state().node_errors().get(&8).is_some_and(|e| e.contains(Code::InputNotConnected.as_str())),
        "the error is on node 8: {:?}",
        h.state().node_errors()
    );
    assert!(h.state().structure_hash().is_none(), "nothing drawable yet");
    let _ = h.render().expect("the UI renders without a pipeline");
    h.state_mut().edit(|g, reg| node_editor::connect(g, reg, 7, 8, "in"));
    settle(&mut h);
    assert!(h.state().node_errors().is_empty() && h.state().error().is_none(), "{:?}", h.state().error());
    let img = view3d(&mut h);
    assert!(distinct(&img) > 200, "the fixed graph draws ({} colours)", distinct(&img));

    // Another file for node 4 (a parameter): it loads, no pipeline is built.
    let builds = h.state().pipeline_builds();
    let t1 = common::root().join("data/mni_icbm152_t1.nii.gz").display().to_string();
    h.state_mut().edit(|g, _| {
        volgraph::viewer::scene::set_param(g, 4, "file", volgraph::value::Value::Str(t1));
    });
    settle(&mut h);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    assert_eq!(h.state().pipeline_builds(), builds, "a new file is data, not structure");
    // What the viewer draws is a fresh prepare of the case with the new file …
    let drawn = h.state().render_image([48, 48]).unwrap();
    let fresh = {
        let mut r = common::renderer().unwrap();
        let g = h.state().graph().unwrap().clone();
        let p = r.prepare(&g, &common::registry()).unwrap();
        r.render_image(&p, &g, [48, 48]).unwrap()
    };
    assert_eq!(common::max_diff(&drawn, &fresh), 0, "the new file is what is drawn (a fresh prepare of the edited case)");
    // … and not the old file's picture.
    assert_ne!(
        common::max_diff(&drawn, &{
            let mut r = common::renderer().unwrap();
            let g = h.state().graph().unwrap().clone();
            let mut g0 = g.clone();
            volgraph::viewer::scene::set_param(
                &mut g0,
                4,
                "file",
                volgraph::value::Value::Str(common::root().join("data/mni_icbm152_gm.nii.gz").display().to_string()),
            );
            let p = r.prepare(&g0, &common::registry()).unwrap();
            r.render_image(&p, &g0, [48, 48]).unwrap()
        }),
        0,
        "the old file is no longer drawn"
    );
}

/// Issue 6 in the viewer: with Shift held, moving the pointer over the 3D
/// view moves the probe's centre to the visible surface under it (2D → 3D
/// picking), as a uniform edit (no pipeline): at each move the centre
/// changes, and after the last it is the point `reference::pick` finds
/// under the pointer (with the probe where the move before left it), where
/// the crosshair is too.
#[test]
fn viewer_probe_follows_the_pointer_with_shift() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/probe.toml"))) else { return };
    let builds = h.state().pipeline_builds();
    let centre = |h: &Harness<'static, Viewer>| h.state().graph().unwrap().node(3).unwrap().params.get("center").cloned();
    let before = centre(&h);
    let rect = h.state().view3d_rect();
    let c = rect.center();
    h.hover_at(c);
    h.step();
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::SHIFT));
    let mut trail = vec![before.clone()];
    let mut last_pos = c;
    for k in 1..=3 {
        last_pos = c + egui::vec2(4.0 * k as f32, 2.0 * k as f32);
        h.event(egui::Event::PointerMoved(last_pos));
        h.step();
        wait_for_picks(&mut h);
        let now = centre(&h);
        assert_ne!(trail.last().unwrap(), &now, "move {k}: the probe did not follow the pointer ({})", h.state().status());
        trail.push(now);
    }
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.step();
    let after = centre(&h);
    assert_ne!(before, after, "the probe followed the pointer ({})", h.state().status());
    assert!(h.state().status().starts_with("picked"), "{}", h.state().status());
    assert_eq!(&after, trail.last().unwrap(), "releasing Shift moved the probe");
    // The last centre is the surface point under the pointer, picked as the viewer picks
    // (the view's size in points, the probe where the second move put it).
    let vec3 = |v: &Option<volgraph::value::Value>| -> glam::Vec3 {
        let l = v.as_ref().and_then(|v| v.as_f64_list()).expect("a centre");
        glam::Vec3::new(l[0] as f32, l[1] as f32, l[2] as f32)
    };
    let mut g = h.state().graph().unwrap().clone();
    g.node_mut(3).unwrap().params.insert("center".into(), trail[2].clone().unwrap());
    let reg = common::registry();
    let mut r = common::renderer().unwrap();
    let p = r.prepare(&g, &reg).unwrap();
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    let size = [rect.width() as u32, rect.height() as u32];
    let pixel = [(last_pos.x - rect.left()) as u32, (last_pos.y - rect.top()) as u32];
    let picked = volgraph::reference::pick(&g, &reg, p.plan(), &vols, size, pixel).unwrap().expect("a surface under the pointer");
    assert!(vec3(&after).distance(picked) < 1e-3, "the probe is at {:?}, the surface under the pointer at {picked:?}", vec3(&after));
    assert!(h.state().crosshair().as_vec3().distance(picked) < 1e-3, "the crosshair {:?} is not at the pick", h.state().crosshair());
    settle(&mut h);
    assert_eq!(h.state().pipeline_builds(), builds, "moving the probe builds no pipeline");
}

#[test]
fn node_editor_adds_a_kind_from_its_menu() {
    let Some(mut h) = harness() else { return };
    let n0 = h.state().graph().unwrap().nodes().count();
    // Right-click the editor's background (below the graph), then Add node › clip › clip.plane.
    let r = h.state().view3d_rect();
    let p = egui::pos2(r.left() + 20.0, 590.0);
    h.hover_at(p);
    h.step();
    h.event(egui::Event::PointerButton { pos: p, button: egui::PointerButton::Secondary, pressed: true, modifiers: egui::Modifiers::NONE });
    h.step();
    h.event(egui::Event::PointerButton {
        pos: p,
        button: egui::PointerButton::Secondary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.run_steps(2);
    assert!(h.query_by_label("Add node").is_some(), "the graph menu opened");
    h.get_by_label("clip ⏵").click();
    h.run_steps(2);
    h.get_by_label("clip.plane").click();
    h.run_steps(2);
    let g = h.state().graph().unwrap();
    assert_eq!(g.nodes().count(), n0 + 1, "a node was added");
    let id = g.nodes().find(|n| n.kind == "clip.plane").expect("the new clip.plane").id;
    settle(&mut h);
    // Unwired, it is an error on that node (E006 missing input), and nothing crashed.
    assert!(h.state().node_errors().contains_key(&id), "{:?}", h.state().node_errors());
}

#[test]
fn slice_views_set_the_master_plane_and_the_focus_point() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/avm_case.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let builds = h.state().pipeline_builds();
    let vec3 = |h: &Harness<'static, Viewer>, id: u32, name: &str| {
        let g = h.state().graph().unwrap();
        volgraph::viewer::scene::vec3(volgraph::viewer::scene::param(g, h.state().registry(), id, name)).unwrap()
    };
    // "clip here" on the coronal view: the plane takes its normal (+y) through the crosshair.
    h.get_all_by_label("clip here").nth(1).expect("three clip buttons").click();
    h.run_steps(2);
    assert_eq!(vec3(&h, 5, "normal"), [0.0, 1.0, 0.0]);
    let x = h.state().crosshair().as_vec3().to_array();
    assert_eq!(vec3(&h, 5, "point"), x);
    // Shift-click in the axial view places the focus point there (same height as the crosshair).
    let r = h.state().slice_rect(Axis::Axial);
    let p = r.center() + egui::vec2(10.0, -8.0);
    h.hover_at(p);
    h.step();
    h.event_modifiers(
        egui::Event::PointerButton { pos: p, button: egui::PointerButton::Primary, pressed: true, modifiers: egui::Modifiers::SHIFT },
        egui::Modifiers::SHIFT,
    );
    h.event_modifiers(
        egui::Event::PointerButton { pos: p, button: egui::PointerButton::Primary, pressed: false, modifiers: egui::Modifiers::SHIFT },
        egui::Modifiers::SHIFT,
    );
    h.run_steps(2);
    let f = vec3(&h, 6, "pos");
    assert!((f[2] - x[2]).abs() < 1e-3 && (f[0] - x[0]).abs() > 1.0, "focus placed in the axial plane: {f:?} vs crosshair {x:?}");
    settle(&mut h);
    assert_eq!(h.state().pipeline_builds(), builds, "plane and focus are parameters: no pipeline");
}

#[test]
fn clicks_on_the_3d_view_draw_the_incision_live_without_a_pipeline() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/clipped_skull_peeling.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let builds = h.state().pipeline_builds();
    let incision =
        |h: &Harness<'static, Viewer>| volgraph::viewer::scene::polygon(h.state().graph().unwrap(), h.state().registry(), 9, "incision");
    assert_eq!(incision(&h).len(), 6);
    let drawn = h.state().render_image([48, 48]).expect("render");
    common::keep(&drawn, "viewer_clipped_case.png");
    let press = |h: &mut Harness<'static, Viewer>, pos, button| {
        h.hover_at(pos);
        h.step();
        for pressed in [true, false] {
            h.event(egui::Event::PointerButton { pos, button, pressed, modifiers: egui::Modifiers::NONE });
        }
        // Well apart: no double-click.
        h.run_steps(4);
    };
    // The side panel's tool selector: clicks now draw the incision.
    h.get_by_label("incision").click_accesskit();
    h.step();
    assert_eq!(h.state().polygon_tool(), Some(&(9, "incision".to_string())));
    let r = h.state().view3d_rect();
    // A right click clears it: the unshaded MR everywhere.
    press(&mut h, r.center(), egui::PointerButton::Secondary);
    assert!(incision(&h).is_empty(), "right click cleared the incision: {:?} ({})", incision(&h), h.state().status());
    settle(&mut h);
    let cleared = h.state().render_image([48, 48]).expect("render");
    common::keep(&cleared, "viewer_clipped_cleared.png");
    assert!(differing(&drawn, &cleared) > 200, "clearing the incision changed the image");
    // Three left clicks: a triangle over the head's centre, in image coordinates.
    let at = |u: f32, v: f32| r.min + egui::vec2(u * r.width(), v * r.height());
    let clicks = [(0.3, 0.3), (0.75, 0.4), (0.45, 0.75)];
    for (k, (u, v)) in clicks.iter().enumerate() {
        press(&mut h, at(*u, *v), egui::PointerButton::Primary);
        // Two vertices are no polygon yet: the graph keeps the empty one.
        assert_eq!(incision(&h).len(), if k < 2 { 0 } else { 3 }, "after click {k}");
    }
    for (p, (u, v)) in incision(&h).iter().zip(clicks) {
        assert!((p[0] - u as f64).abs() < 0.01 && (p[1] - v as f64).abs() < 0.01, "vertex {p:?} where the click was ({u}, {v})");
    }
    settle(&mut h);
    let triangle = h.state().render_image([48, 48]).expect("render");
    common::keep(&triangle, "viewer_clipped_triangle.png");
    common::keep(&view3d(&mut h), "viewer_clipped_triangle_ui.png");
    assert!(differing(&cleared, &triangle) > 100, "the drawn incision shows the skull");
    // A fourth vertex, then back to orbiting: clicks no longer draw.
    press(&mut h, at(0.25, 0.6), egui::PointerButton::Primary);
    assert_eq!(incision(&h).len(), 4);
    h.get_by_label("none").click_accesskit();
    h.step();
    press(&mut h, at(0.6, 0.2), egui::PointerButton::Primary);
    assert_eq!(incision(&h).len(), 4, "with no tool a click adds nothing");
    settle(&mut h);
    assert_eq!(h.state().pipeline_builds(), builds, "drawing polygons builds no pipeline");
}

/// "Capture mask from this view" on a `pass.skull_mask` node copies the
/// camera into its capture view — a parameter edit: no pipeline is built,
/// and the case saved afterwards holds it.
#[test]
fn capture_mask_from_this_view_copies_the_camera() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/skull_mask_view_independent.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    h.state_mut().edit(|g, _| volgraph::viewer::camera::orbit(&mut g.camera, 40.0, 15.0));
    settle(&mut h);
    let builds = h.state().pipeline_builds();
    // The button sits below the fold of the side panel: press it through accesskit.
    h.get_by_label("Capture mask from this view").click_accesskit();
    settle(&mut h);
    let g = h.state().graph().unwrap().clone();
    let eye: Vec<f64> = match g.node(3).unwrap().params.get("eye") {
        Some(volgraph::value::Value::List(v)) => v.iter().filter_map(|x| x.as_f64()).collect(),
        other => panic!("eye not set: {other:?}"),
    };
    for (a, b) in eye.iter().zip(g.camera.eye) {
        assert!((*a as f32 - b).abs() < 1e-4, "capture eye {eye:?} is not the camera's {:?}", g.camera.eye);
    }
    assert_eq!(h.state().pipeline_builds(), builds, "capturing the view built a pipeline");
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case.toml");
    h.state_mut().save_case(&case).expect("save");
    let saved = volgraph::graph::file::load(&case).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    assert_eq!(saved.node(3).unwrap().params.get("eye"), g.node(3).unwrap().params.get("eye"), "the capture view is saved with the case");
}

/// The object list of the segmented case's `classify.objects` (node 10).
fn segmented_objects(h: &Harness<'static, Viewer>) -> Vec<volgraph::value::Value> {
    match h.state().graph().unwrap().node(10).unwrap().params.get("objects") {
        Some(volgraph::value::Value::List(v)) => v.clone(),
        other => panic!("objects: {other:?}"),
    }
}

/// `img` (the viewer's 48² render) is the renderer's image of the viewer's
/// case, and that is the CPU reference's within the real-data tolerance of
/// graphs_render (≤ 0.5 % of channels over 2/255, none over 8).
fn matches_the_reference(h: &Harness<'static, Viewer>, img: &image::RgbaImage) {
    let Some(mut r) = common::renderer() else { return };
    let mut g = h.state().graph().unwrap().clone();
    g.scene.size = [48, 48];
    let (gpu, cpu) = common::gpu_and_reference(&mut r, &g, &common::registry());
    assert_eq!(common::max_diff(&gpu, img), 0, "the viewer renders the edited case");
    let over: Vec<u8> = gpu.as_raw().iter().zip(cpu.as_raw()).map(|(a, b)| a.abs_diff(*b)).filter(|d| *d > 2).collect();
    assert!(over.len() * 200 <= gpu.as_raw().len() && over.iter().all(|d| *d <= 8), "GPU vs reference: {over:?}");
}

/// The side panel's object list for `classify.objects`: unticking an object
/// (its checkbox is named after it) hides it — a uniform write, no pipeline
/// — the 3D view then matches the CPU reference of the edited case, and the
/// entry's `visible = false` is saved with the case while every other key of
/// the entry is kept as written.
#[test]
fn the_object_list_hides_an_object_without_a_pipeline() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/segmented_multivolume.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let original = segmented_objects(&h);
    let builds = h.state().pipeline_builds();
    let shown = h.state().render_image([48, 48]).expect("render");
    let slices_shown = slice(&mut h, Axis::Axial);
    h.get_by_label("white matter").click_accesskit();
    settle(&mut h);
    let edited = segmented_objects(&h);
    let volgraph::value::Value::Table(wm) = &edited[1] else { panic!("entry 1: {:?}", edited[1]) };
    assert_eq!(wm.get("visible"), Some(&volgraph::value::Value::Bool(false)), "white matter is hidden");
    let volgraph::value::Value::Table(wm0) = &original[1] else { unreachable!() };
    assert!(wm0.iter().all(|(k, v)| wm.get(k) == Some(v)), "the entry's other keys are kept: {wm:?}");
    assert_eq!(edited[0], original[0], "the other objects are untouched");
    assert_eq!(h.state().pipeline_builds(), builds, "hiding an object built a pipeline");
    let hidden = h.state().render_image([48, 48]).expect("render");
    common::keep(&shown, "viewer_objects_shown.png");
    common::keep(&hidden, "viewer_objects_white_matter_hidden.png");
    common::keep(&h.render().expect("render"), "viewer_objects_ui.png");
    // The slices show the T1 under the labels, white matter filled in its own
    // colour; hidden, its fill is gone and only the T1 shows there.
    let slices_hidden = slice(&mut h, Axis::Axial);
    common::keep(&slices_shown, "viewer_objects_axial.png");
    common::keep(&slices_hidden, "viewer_objects_axial_white_matter_hidden.png");
    let changed = differing(&slices_shown, &slices_hidden);
    assert!(changed > 50, "hiding white matter changed {changed} slice pixels");
    let grey = |p: &image::Rgba<u8>| p[0].abs_diff(p[1]) <= 1 && p[1].abs_diff(p[2]) <= 1;
    let greys = |img: &image::RgbaImage| img.pixels().filter(|p| grey(p) && p[0] > 20).count();
    assert!(
        greys(&slices_hidden) > greys(&slices_shown) + changed / 2,
        "where the fill was, the grey T1 shows: {} grey pixels shown, {} hidden, {changed} changed",
        greys(&slices_shown),
        greys(&slices_hidden)
    );
    assert!(differing(&shown, &hidden) > 20, "hiding white matter changed {} pixels", differing(&shown, &hidden));
    // Against the CPU reference of the edited case (real data: graphs_render's tolerance).
    matches_the_reference(&h, &hidden);
    // Ticking it again restores the image exactly.
    h.get_by_label("white matter").click_accesskit();
    settle(&mut h);
    assert_eq!(common::max_diff(&h.state().render_image([48, 48]).expect("render"), &shown), 0, "shown again");
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case.toml");
    h.get_by_label("white matter").click_accesskit();
    settle(&mut h);
    h.state_mut().save_case(&case).expect("save");
    let saved = volgraph::graph::file::load(&case).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    assert_eq!(
        saved.node(10).unwrap().params.get("objects"),
        Some(&volgraph::value::Value::List(segmented_objects(&h))),
        "the object list is saved"
    );
}

/// Two clicks a step apart at `pos`: a double-click, and the pick it asks
/// for (cast on a worker) applied.
fn double_click(h: &mut Harness<'static, Viewer>, pos: egui::Pos2) {
    h.hover_at(pos);
    h.step();
    for _ in 0..2 {
        for pressed in [true, false] {
            h.event(egui::Event::PointerButton { pos, button: egui::PointerButton::Primary, pressed, modifiers: egui::Modifiers::NONE });
        }
        h.step();
    }
    wait_for_picks(h);
}

/// Steps until no pick is being cast (each result is applied at the start
/// of a frame after it arrives).
fn wait_for_picks(h: &mut Harness<'static, Viewer>) {
    let start = std::time::Instant::now();
    while h.state().is_picking() {
        std::thread::sleep(std::time::Duration::from_millis(5));
        h.step();
        assert!(start.elapsed().as_secs() < 60, "a pick did not finish");
    }
}

/// Picking in a segmented case goes through the objects: a double-click
/// lands on a voxel of a visible object inside its clip box, and once that
/// object is hidden the same pixel picks deeper, on another object.
#[test]
fn double_click_picks_segmented_objects_and_sees_through_hidden_ones() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/segmented_multivolume.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let labels = volgraph::volume::load(&common::root().join("data/phantoms/mni_objects.nii.gz")).expect("label map");
    let w2v = labels.world_to_voxel();
    let label_at = |p: glam::DVec3| {
        let ijk = w2v.transform_point3(p).round();
        labels.value(ijk.x as usize, ijk.y as usize, ijk.z as usize, 0) as u32
    };
    // Object names by label, from the case's own list (plain labels only here).
    let mut names = std::collections::BTreeMap::new();
    let Some(volgraph::value::Value::List(entries)) = h.state().graph().unwrap().node(10).unwrap().params.get("objects").cloned() else {
        panic!("no object list")
    };
    for e in &entries {
        let volgraph::value::Value::Table(m) = e else { continue };
        let (Some(volgraph::value::Value::Str(name)), Some(l)) = (m.get("name"), m.get("labels").and_then(|l| l.as_f64_list())) else {
            continue;
        };
        for l in l {
            names.insert(l as u32, name.clone());
        }
    }
    let eye = glam::Vec3::from(h.state().graph().unwrap().camera.eye).as_dvec3();
    let c = h.state().view3d_rect().center();
    double_click(&mut h, c);
    let first = h.state().crosshair();
    assert!(h.state().status().starts_with("picked"), "{}", h.state().status());
    let l1 = label_at(first);
    let name = names.get(&l1).unwrap_or_else(|| panic!("picked {first:?}, label {l1}: not an object")).clone();
    // Inside the object's own clip box: what the box clips away is not picked
    // (grey matter keeps x ≤ 0, so the right hemisphere in front is passed).
    let entry = entries.iter().find_map(|e| match e {
        volgraph::value::Value::Table(m) if m.get("name") == Some(&volgraph::value::Value::Str(name.clone())) => Some(m),
        _ => None,
    });
    let bound = |key: &str, default: f64| entry.and_then(|m| m.get(key)).and_then(|v| v.as_f64_list()).unwrap_or(vec![default; 3]);
    let (lo, hi) = (bound("clip_min", f64::NEG_INFINITY), bound("clip_max", f64::INFINITY));
    assert!((0..3).all(|a| first[a] >= lo[a] - 1.0 && first[a] <= hi[a] + 1.0), "{first:?} outside {name}'s clip box {lo:?}..{hi:?}");
    h.get_by_label(&name).click_accesskit();
    settle(&mut h);
    double_click(&mut h, c);
    let second = h.state().crosshair();
    assert!(h.state().status().starts_with("picked"), "{}", h.state().status());
    let l2 = label_at(second);
    assert!(names.contains_key(&l2) && l2 != l1, "the second pick ({second:?}, label {l2}) is on another visible object than {name}");
    assert!(second.distance(eye) > first.distance(eye) + 1.0, "{name} hidden, the pick went deeper: {first:?} then {second:?}");
    eprintln!("picked {name} at {first:?}; with it hidden, {} at {second:?}", names[&l2]);
}

/// Each segmented object's table has the transfer-function editor: picking
/// the "hot" colour map for the arteries rewrites that entry's `tf` (and
/// nothing else of the list), builds no pipeline, and the view then matches
/// the CPU reference of the edited case.
#[test]
fn an_object_table_takes_a_colour_map_from_its_editor() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/segmented_multivolume.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let original = segmented_objects(&h);
    let builds = h.state().pipeline_builds();
    let before = h.state().render_image([48, 48]).expect("render");
    h.get_by_label("arteries: table").click_accesskit();
    h.run_steps(2);
    h.get_by_value("preset…").click_accesskit();
    h.run_steps(2);
    h.get_by_label("hot").click_accesskit();
    settle(&mut h);
    let edited = segmented_objects(&h);
    let volgraph::value::Value::Table(arteries) = &edited[3] else { panic!("entry 3: {:?}", edited[3]) };
    assert_eq!(arteries.get("tf"), Some(&volgraph::value::Value::Str("hot".into())), "{arteries:?}");
    for (k, (a, b)) in original.iter().zip(&edited).enumerate() {
        if k != 3 {
            assert_eq!(a, b, "entry {k} is untouched");
        }
    }
    assert_eq!(h.state().pipeline_builds(), builds, "a table edit built a pipeline");
    let after = h.state().render_image([48, 48]).expect("render");
    common::keep(&after, "viewer_objects_arteries_hot.png");
    assert!(differing(&before, &after) > 10, "the arteries' colour changed ({} pixels)", differing(&before, &after));
    matches_the_reference(&h, &after);
}

/// A kind the CPU reference does not model (a user's, from `--nodes`):
/// picking falls back to the lut1d tables along the ray and says that it
/// is approximate, instead of failing.
#[test]
fn picking_a_user_kind_falls_back_to_an_approximate_pick() {
    let dir = tempfile::tempdir().unwrap();
    let nodes = dir.path().join("nodes/classify");
    std::fs::create_dir_all(&nodes).unwrap();
    std::fs::write(
        nodes.join("ramp.toml"),
        "kind = \"classify.ramp\"\nstage = \"classify\"\ndoc = \"A faint grey ramp.\"\nbody = \"ramp.wgsl\"\n",
    )
    .unwrap();
    std::fs::write(
        nodes.join("ramp.wgsl"),
        "fn classify(s: Sample, p: Params) -> vec4f { return vec4f(vec3f(s.value), 0.02 * s.value); }\n",
    )
    .unwrap();
    let reg = volgraph::registry::Registry::with_dirs(&[dir.path().join("nodes")]).unwrap_or_else(|d| panic!("{d}"));
    common::blob_and_tube(dir.path());
    let text = common::G::new(48, "perspective", common::PERSP, common::UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(2, "classify.ramp", "in = 1", "")
        .node(3, "volume", "", "file = \"tube.nii\"")
        .node(4, "classify.lut1d", "in = 3", "tf = \"hot\", window_center = 0.5, window_width = 0.2")
        .node(5, "combine.linear", "in = [2, 4]", "")
        .node(6, "composite.front_to_back", "in = 5", "");
    let case = dir.path().join("case.toml");
    std::fs::write(&case, &text.text).unwrap();
    let Some(mut h) = harness_with(Source::Graph(case), reg) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let before = h.state().crosshair();
    // The tube runs along z at x = 3, y = −2: the view's centre looks at the origin, past it;
    // pick where the tube is drawn instead, found in the rendered view.
    let img = view3d(&mut h);
    let r = h.state().view3d_rect();
    let (w, hgt) = (img.width() as f32, img.height() as f32);
    let hot = img.enumerate_pixels().find(|(_, _, p)| p[0] > 150 && p[2] < 80).map(|(x, y, _)| (x as f32, y as f32));
    let (x, y) = hot.expect("the tube shows in hot colours");
    double_click(&mut h, r.min + egui::vec2(x / w * r.width(), y / hgt * r.height()));
    let status = h.state().status().to_string();
    assert!(status.starts_with("picked") && status.contains("approximate") && status.contains("classify.ramp"), "{status}");
    let p = h.state().crosshair();
    assert!(p.distance(before) > 1.0, "the crosshair moved: {p:?}");
    // On the tube: within its 3 mm radius of the axis (x = 3, y = −2), give or take a voxel.
    let off_axis = ((p.x - 3.0).powi(2) + (p.y + 2.0).powi(2)).sqrt();
    assert!(off_axis < 4.5, "picked {p:?}, {off_axis:.1} mm from the tube's axis");
}

/// Smooth boundaries (Beyer §5.5) are switched off while the view is
/// dragged, as the paper does to keep rotation interactive, and back on
/// when it is still: mid-drag the view is exactly the case with
/// `enabled = false` at the dragged camera, after it the case as written —
/// and neither switch builds a pipeline.
#[test]
fn smooth_boundaries_switch_off_while_the_view_is_dragged() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/smooth_boundaries.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let Some(mut r) = common::renderer() else { return };
    let reg = common::registry();
    let builds = h.state().pipeline_builds();
    let render = |r: &mut volgraph::render::Renderer, g: &volgraph::graph::SceneGraph| {
        let p = r.prepare(g, &reg).unwrap();
        r.render_image(&p, g, [48, 48]).unwrap()
    };
    let eye0 = h.state().graph().unwrap().camera.eye;
    let c = h.state().view3d_rect().center();
    h.hover_at(c);
    h.step();
    h.event(egui::Event::PointerButton { pos: c, button: egui::PointerButton::Primary, pressed: true, modifiers: egui::Modifiers::NONE });
    for k in 1..=4 {
        h.hover_at(c + egui::vec2(6.0 * k as f32, 0.0));
        h.step();
    }
    // Mid-drag: the button is still down.
    let mut off = h.state().graph().unwrap().clone();
    off.node_mut(10).unwrap().params.insert("enabled".into(), volgraph::value::Value::Bool(false));
    let dragging = h.state().render_image([48, 48]).expect("render");
    assert_eq!(common::max_diff(&dragging, &render(&mut r, &off)), 0, "mid-drag the view is the case with smooth boundaries off");
    let on = h.state().graph().unwrap().clone();
    assert_ne!(on.camera.eye, eye0, "the drag orbits the camera");
    let smooth = render(&mut r, &on);
    assert!(differing(&dragging, &smooth) > 5, "smooth boundaries change the view ({} pixels)", differing(&dragging, &smooth));
    h.event(egui::Event::PointerButton {
        pos: c + egui::vec2(24.0, 0.0),
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    settle(&mut h);
    assert_eq!(h.state().graph().unwrap().camera.eye, on.camera.eye, "the camera did not move after the release");
    let still = h.state().render_image([48, 48]).expect("render");
    assert_eq!(common::max_diff(&still, &smooth), 0, "still again, smooth boundaries are back on");
    assert_eq!(h.state().pipeline_builds(), builds, "switching smooth boundaries built a pipeline");
}

/// The blob phantom case (`common::blob_and_tube`) in `dir`, as the viewer opens it.
fn blob_source(dir: &std::path::Path) -> Source {
    common::blob_and_tube(dir);
    std::fs::write(dir.join("blob.toml"), common::blob_case_text()).unwrap();
    Source::Graph(dir.join("blob.toml"))
}

#[test]
fn a_lost_device_is_replaced_and_the_view_comes_back() {
    let dir = tempfile::tempdir().unwrap();
    // On a device of its own from the start, so that the forced loss (a
    // real `destroy`) spares the device the harness paints with.
    let opts = ViewerOptions { max_res: 96, own_device: true, ..Default::default() };
    let Some(mut h) = harness_opts(blob_source(dir.path()), common::registry(), opts) else { return };
    let before = view3d(&mut h);
    assert!(distinct(&before) > 8, "the blob is not on screen");
    let drawn = h.state().frames_drawn();

    h.state().inject_fault(volgraph::render::Fault::LoseDevice);
    settle(&mut h);
    assert_eq!(h.state().device_recoveries(), 1, "status: {}; error: {:?}", h.state().status(), h.state().error());
    assert!(h.state().status().contains("device was lost"), "{}", h.state().status());
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    assert!(h.state().frames_drawn() > drawn, "nothing was drawn on the new device");
    let after = view3d(&mut h);
    assert_eq!(common::max_diff(&before, &after), 0, "the view differs after the recovery");
    // Edits keep working on the new device.
    h.state_mut().edit(|g, _| {
        volgraph::viewer::scene::set_param(g, 2, "opacity", volgraph::value::Value::Float(1.0));
    });
    settle(&mut h);
    assert!(differing(&after, &view3d(&mut h)) > 0, "an edit after the recovery changed nothing");
}

/// The viewer's device holds volumes as `render`'s does (int16 at 2 bytes a
/// voxel where the adapter has 16-bit normalized textures), and on a
/// `--gpu-memory` budget the 3D view draws a coarser level and says so over
/// the image.
#[test]
fn the_viewer_holds_volumes_at_their_width_and_says_when_it_draws_coarser() {
    let dir = tempfile::tempdir().unwrap();
    let mut ct = volgraph::phantom::Phantom::centred([40, 36, 32], [1.0, 1.0, 1.0]);
    ct.fill(|w, _| (1000.0 * (1.0 - w.length() / 14.0).max(0.0) - 200.0) as f32);
    let file = dir.path().join("ct.nii");
    ct.write_nifti_i16(&file).unwrap();
    let r16 = common::renderer().is_some_and(|r| r.gpu.has_r16_unorm());
    // Under the int16 file's 92 kB: the view holds a 2× coarser level.
    let opts = ViewerOptions { max_res: 96, gpu_memory: Some(40 * 36 * 32), ..Default::default() };
    let Some(mut h) = harness_opts(Source::from_paths(std::slice::from_ref(&file)), common::registry(), opts) else { return };
    let memory = h.state().gpu_memory();
    assert_eq!(memory.len(), 1);
    assert_eq!(memory[0].bytes_per_voxel, if r16 { 2 } else { 4 }, "{memory:?}");
    assert_eq!((memory[0].level, memory[0].voxels), ([2, 2, 2], 20 * 18 * 16), "{memory:?}");
    let notices = h.state().level_notices();
    assert_eq!(notices.len(), 1);
    assert!(notices[0].contains("ct.nii) is drawn at a coarser level, 2× coarser (20×18×16 voxels of 40×36×32)"), "{notices:?}");
    let _ = h.render();
    let shown = h.query_by_label_contains("is drawn at a coarser level").map(|n| n.rect());
    let Some(label) = shown else { panic!("the 3D view does not say that it draws a coarser level") };
    // The notice lies over the view and does not take its drags: one that
    // starts on it still orbits the camera.
    let eye = h.state().graph().unwrap().camera.eye;
    let start = label.center();
    assert!(h.state().view3d_rect().contains(start), "the notice {label:?} is not over the 3D view");
    h.hover_at(start);
    h.step();
    let end = press_and_move(&mut h, start, egui::vec2(10.0, 6.0), 5);
    h.drop_at(end);
    h.step();
    assert_ne!(h.state().graph().unwrap().camera.eye, eye, "a drag over the notice did not orbit the camera");
}

#[test]
fn running_out_of_gpu_memory_keeps_the_last_image_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let Some(mut h) = harness_opts(blob_source(dir.path()), common::registry(), ViewerOptions { max_res: 96, ..Default::default() }) else {
        return;
    };
    let before = h.state().render_image([48, 48]).unwrap();
    h.state().inject_fault(volgraph::render::Fault::OutOfMemoryOnUpload);
    // A new volume file needs an upload, which fails: the error names the
    // file and the core still draws the last good case.
    h.state_mut().edit(|g, _| {
        volgraph::viewer::scene::set_param(g, 1, "file", volgraph::value::Value::Str("tube.nii".into()));
    });
    let e = h.state().error().unwrap_or_default().to_string();
    assert!(e.contains("ran out of memory") && e.contains("tube.nii"), "{e}");
    assert_eq!(common::max_diff(&before, &h.state().render_image([48, 48]).unwrap()), 0, "the last good case is gone");
    h.step();
    let _ = h.render();
    assert!(distinct(&view3d(&mut h)) > 8, "the 3D view went blank");
    // When the interaction ends the viewer brings the core to the model
    // again; memory is there now, so the tube is drawn and the error goes.
    settle(&mut h);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let after = h.state().render_image([48, 48]).unwrap();
    common::keep(&after, "viewer_after_oom.png");
    assert!(differing(&before, &after) > 20, "the tube case did not replace the blob");
}

/// Fly navigation: held W moves eye and target forward together at the fly
/// speed (mm/s × the frame's dt), the view direction kept; A does not jump
/// to the anterior view; a drag turns the view about the eye (the eye stays).
#[test]
fn fly_navigation_moves_the_eye_and_looks_around() {
    let dir = tempfile::tempdir().unwrap();
    let Some(mut h) = harness_on(blob_source(dir.path())) else { return };
    h.state_mut().edit(|g, _| {
        g.camera.navigation = volgraph::graph::Navigation::Fly;
        g.camera.fly_speed = Some(50.0);
    });
    settle(&mut h);
    let cam0 = h.state().graph().unwrap().camera.clone();
    let v = |a: [f32; 3]| glam::Vec3::from(a);
    let forward = (v(cam0.target) - v(cam0.eye)).normalize();
    let c = h.state().view3d_rect().center();
    h.hover_at(c);
    h.step();
    h.key_down(egui::Key::W);
    for _ in 0..5 {
        h.step();
    }
    h.key_up(egui::Key::W);
    h.step();
    let cam1 = h.state().graph().unwrap().camera.clone();
    let moved = v(cam1.eye) - v(cam0.eye);
    // Each frame moves 50 mm/s × 0.1 s = 5 mm.
    let along = moved.dot(forward);
    assert!((10.0..=35.0).contains(&along) && (along / 5.0 - (along / 5.0).round()).abs() < 1e-3, "moved {along} mm forward");
    assert!((moved - forward * along).length() < 1e-3, "moved off the view axis: {moved}");
    assert!((v(cam1.target) - v(cam0.target) - moved).length() < 1e-3, "the target moved with the eye");
    // A (strafe left) is not the anterior view while flying.
    h.key_press(egui::Key::A);
    h.step();
    let cam2 = h.state().graph().unwrap().camera.clone();
    let d = (v(cam2.target) - v(cam2.eye)).normalize();
    assert!((d - forward).length() < 1e-5, "A changed the view direction");
    assert!((v(cam2.eye) - v(cam1.eye)).dot(forward).abs() < 1e-3, "A moved along the view");
    // Mouse-look: the eye stays, the view turns.
    let end = press_and_move(&mut h, c, egui::vec2(10.0, 0.0), 4);
    h.drop_at(end);
    h.step();
    let cam3 = h.state().graph().unwrap().camera.clone();
    assert!((v(cam3.eye) - v(cam2.eye)).length() < 1e-3, "mouse-look moved the eye");
    let turned = (v(cam3.target) - v(cam3.eye)).normalize();
    assert!(turned.dot(d) < 0.99, "the drag did not turn the view");
    assert!(((v(cam3.target) - v(cam3.eye)).length() - (v(cam2.target) - v(cam2.eye)).length()).abs() < 1e-2);
}

/// Stereo in the viewer: the 3D view shows both eyes (read back through
/// the same pipeline), exactly the image `render` draws of the case.
#[test]
fn the_viewer_shows_the_stereo_pair() {
    let dir = tempfile::tempdir().unwrap();
    let Some(mut h) = harness_on(blob_source(dir.path())) else { return };
    let builds = h.state().pipeline_builds();
    h.state_mut().edit(|g, _| g.scene.stereo.mode = volgraph::graph::StereoMode::SideBySide);
    settle(&mut h);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    assert_eq!(h.state().pipeline_builds(), builds, "stereo builds no pipeline");
    let size = h.state().render_size();
    let shown = h.state().render_image(size).unwrap();
    let (w, hh) = shown.dimensions();
    let left = image::imageops::crop_imm(&shown, 0, 0, w / 2, hh).to_image();
    let right = image::imageops::crop_imm(&shown, w / 2, 0, w / 2, hh).to_image();
    assert!(distinct(&left) > 8 && distinct(&right) > 8, "both eyes show the blob");
    assert!(differing(&left, &right) > 0, "the eyes see the blob from two places");
    let g = h.state().graph().unwrap().clone();
    let mut r = common::renderer().unwrap();
    let p = r.prepare(&g, h.state().registry()).unwrap();
    assert_eq!(common::max_diff(&shown, &r.render_view(&p, &g, size).unwrap()), 0, "the viewer's pair is render's");
    let on_screen = view3d(&mut h);
    common::keep(&on_screen, "viewer_stereo.png");
    assert!(distinct(&on_screen) > 8, "the pair is on screen");
}

/// A dark 40³ volume of 1 mm voxels centred on the origin holding a bright
/// cube of half-side `half` mm at world `centre`, written to `path`.
fn write_bright_cube(path: &std::path::Path, centre: glam::DVec3, half: f64) {
    let mut p = volgraph::phantom::Phantom::centred([40, 40, 40], [1.0; 3]);
    p.fill(|w, _| if (w - centre).abs().max_element() <= half { 1.0 } else { 0.0 });
    p.write_nifti(path).unwrap();
}

/// Picking in a side-by-side pair casts the ray of the eye whose half was
/// double-clicked: a bright cube's projection in the right eye's half, and
/// then in the left eye's, both pick the cube (the centre camera over the
/// whole view would look far off to the side at either pixel).
#[test]
fn a_stereo_pick_casts_the_clicked_eyes_ray() {
    let dir = tempfile::tempdir().unwrap();
    let spot = glam::DVec3::new(6.0, 0.0, 4.0);
    write_bright_cube(&dir.path().join("spot.nii"), spot, 3.0);
    let text = common::G::new(64, "perspective", [0.0, -150.0, 0.0], [0.0, 0.0, 1.0], "")
        .node(1, "volume", "", "file = \"spot.nii\"")
        .node(3, "classify.lut1d", "in = 1", "tf = \"gray\", window_center = 0.5, window_width = 0.2")
        .node(4, "combine.linear", "in = [3]", "")
        .node(5, "composite.front_to_back", "in = 4", "")
        .text;
    std::fs::write(dir.path().join("pair.toml"), text).unwrap();
    let Some(mut h) = harness_on(Source::Graph(dir.path().join("pair.toml"))) else { return };
    h.state_mut().edit(|g, _| {
        g.scene.stereo.mode = volgraph::graph::StereoMode::SideBySide;
        g.scene.stereo.eye_separation = 30.0;
    });
    settle(&mut h);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let g = h.state().graph().unwrap().clone();
    let rect = h.state().view3d_rect();
    let size = [rect.width() as u32, rect.height() as u32];
    let eyes = volgraph::encoding::stereo::eye_graphs(&g, size).unwrap().unwrap();
    let half = volgraph::encoding::stereo::eye_size(volgraph::graph::StereoMode::SideBySide, size);
    for (k, eye) in eyes.iter().enumerate().rev() {
        let m = volgraph::encoding::camera_matrices(&eye.camera, half).clip_from_world;
        let clip = m * spot.as_vec3().extend(1.0);
        let ndc = clip.truncate() / clip.w;
        let x = k as f32 * half[0] as f32 + (ndc.x * 0.5 + 0.5) * half[0] as f32;
        let pos = egui::pos2(rect.left() + x, rect.top() + (0.5 - ndc.y * 0.5) * rect.height());
        double_click(&mut h, pos);
        settle(&mut h);
        let picked = h.state().crosshair();
        assert!(h.state().status().starts_with("picked"), "eye {k}: {}", h.state().status());
        assert!(picked.distance(spot) < 5.5, "eye {k}: picked {picked:?}, the cube is at {spot:?}");
    }
}

/// Registered slices: a volume moved by a `transform` (rotated 30° about z
/// and about x, translated) shows its bright cube at the same world point
/// in the 3D pick and in all three slices through the crosshair; where the
/// file alone would put it, the slices are dark.
#[test]
fn slices_resample_through_the_registration_as_the_3d_view_does() {
    let dir = tempfile::tempdir().unwrap();
    // A 5 mm bright cube at file-world (6, −5, 4) in a dark 40³ volume.
    let spot = glam::DVec3::new(6.0, -5.0, 4.0);
    write_bright_cube(&dir.path().join("spot.nii"), spot, 2.5);
    let (rotate, translate) = ([20.0f32, 0.0, 30.0], [9.0f32, 4.0, -7.0]);
    let text = common::G::new(64, "perspective", [0.0, -150.0, 0.0], [0.0, 0.0, 1.0], "")
        .node(1, "volume", "", "file = \"spot.nii\"")
        .node(2, "transform", "in = 1", &format!("rotate = {rotate:?}, translate = {translate:?}"))
        .node(3, "classify.lut1d", "in = 2", "tf = \"gray\", window_center = 0.5, window_width = 0.2")
        .node(4, "combine.linear", "in = [3]", "")
        .node(5, "composite.front_to_back", "in = 4", "")
        .text;
    std::fs::write(dir.path().join("registered.toml"), text).unwrap();
    let Some(mut h) = harness_on(Source::Graph(dir.path().join("registered.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    // Where the registration puts the cube: T · Rz · Ry · Rx · p (the transform node's definition).
    let r = glam::Vec3::from(rotate).as_dvec3() * (std::f64::consts::PI / 180.0);
    let registration = glam::DMat4::from_translation(glam::Vec3::from(translate).as_dvec3())
        * glam::DMat4::from_rotation_z(r.z)
        * glam::DMat4::from_rotation_y(r.y)
        * glam::DMat4::from_rotation_x(r.x);
    let world = registration.transform_point3(spot);
    // Double-click the cube's projection in the 3D view: the pick lands on its surface.
    let g = h.state().graph().unwrap().clone();
    let rect = h.state().view3d_rect();
    let m = volgraph::encoding::camera_matrices(&g.camera, [rect.width() as u32, rect.height() as u32]).clip_from_world;
    let clip = m * world.as_vec3().extend(1.0);
    let ndc = clip.truncate() / clip.w;
    let pos = egui::pos2(rect.left() + (ndc.x * 0.5 + 0.5) * rect.width(), rect.top() + (0.5 - ndc.y * 0.5) * rect.height());
    double_click(&mut h, pos);
    settle(&mut h);
    let picked = h.state().crosshair();
    assert!(h.state().status().starts_with("picked"), "{}", h.state().status());
    assert!(picked.distance(world) < 5.0, "picked {picked:?}, the registered cube is at {world:?}");
    // Every slice through the crosshair shows the cube there: bright pixels
    // near the pick, and each bright pixel is a point of the registered cube
    // (mapped back through the registration, it lies in the file's cube).
    let _ = h.render();
    h.step();
    let back = registration.inverse();
    for axis in Axis::ALL {
        let s = h.state().slice(axis).unwrap_or_else(|| panic!("no {axis:?} slice"));
        let [w, hh] = s.image.size;
        let (mut near_pick, mut bright, mut near_file_spot) = (0, 0, 0);
        for y in 0..hh {
            for x in 0..w {
                if s.image.pixels[y * w + x].r() < 200 {
                    continue;
                }
                bright += 1;
                let p = s.world([x as f64 + 0.5, y as f64 + 0.5], picked);
                let in_file = back.transform_point3(p);
                assert!(
                    (in_file - spot).abs().max_element() <= 2.5 + 1.0,
                    "{axis:?}: bright at {p:?}, which is {in_file:?} in the file: not the cube"
                );
                near_pick += (p.distance(picked) < 3.0) as usize;
                near_file_spot += (p.distance(spot) < 3.0) as usize;
            }
        }
        eprintln!("{axis:?}: {bright} bright pixels, {near_pick} within 3 mm of the pick");
        assert!(near_pick > 0, "{axis:?}: the slice is dark around the picked point");
        assert_eq!(near_file_spot, 0, "{axis:?}: bright where the file alone puts the cube");
    }
}

/// Nothing heavy on the UI thread. A structural edit returns at once and
/// the last good pipeline keeps drawing (its image unchanged) while a
/// worker checks, compiles and builds; the pipeline the UI thread then
/// uses was built there (adopted, none built here). A pick is cast on a
/// worker: the frame that asks for it returns before it is applied, and
/// of picks asked for faster than they finish only the latest is shown.
#[test]
fn structural_edits_and_picks_run_off_the_ui_thread() {
    let dir = tempfile::tempdir().unwrap();
    let Some(mut h) = harness_on(blob_source(dir.path())) else { return };
    assert_eq!(h.state().adopted_builds(), h.state().pipeline_builds(), "the loaded case's pipeline was built on the loading thread");
    let (builds, hash) = (h.state().pipeline_builds(), h.state().structure_hash());
    let before = h.state().render_image([48, 48]).unwrap();
    h.state_mut().edit(|g, _| g.node_mut(4).unwrap().kind = "composite.mip".into());
    // Adoption happens only at the start of a later frame: right after the
    // edit the old pipeline is the one drawing, whatever the worker's speed.
    assert!(h.state().is_busy(), "the structural edit is being built");
    assert_eq!(h.state().structure_hash(), hash, "the edit waited for its build");
    assert_eq!(common::max_diff(&before, &h.state().render_image([48, 48]).unwrap()), 0, "the last good image stays on screen");
    let mut frames_during_build = 0;
    let start = std::time::Instant::now();
    while h.state().is_busy() {
        h.step();
        let _ = h.render();
        frames_during_build += 1;
        std::thread::sleep(std::time::Duration::from_millis(5));
        assert!(start.elapsed().as_secs() < 120, "the edit did not finish: {:?}", h.state().error());
    }
    assert!(frames_during_build >= 1, "no UI frame came while the edit was built");
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    assert_ne!(h.state().structure_hash(), hash, "the new structure draws");
    assert_eq!(h.state().pipeline_builds(), builds + 1);
    assert_eq!(h.state().adopted_builds(), h.state().pipeline_builds(), "a pipeline was built on the UI thread");
    eprintln!("{frames_during_build} UI frames while the edit was checked, compiled and built");

    // Picks: two asked for in successive frames (Shift + move), without waiting.
    let rect = h.state().view3d_rect();
    let (a, b) = (rect.center(), rect.center() + egui::vec2(6.0, -4.0));
    h.hover_at(a - egui::vec2(4.0, 0.0));
    h.step();
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::SHIFT));
    h.event(egui::Event::PointerMoved(a));
    h.step();
    assert!(h.state().is_picking(), "the pick runs after the frame that asked for it");
    assert!(!h.state().status().starts_with("picked"), "the frame waited for its pick");
    h.event(egui::Event::PointerMoved(b));
    h.step();
    wait_for_picks(&mut h);
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.step();
    // What shows is the pick at b, the latest asked for.
    let g = h.state().graph().unwrap().clone();
    let reg = common::registry();
    let mut r = common::renderer().unwrap();
    let p = r.prepare(&g, &reg).unwrap();
    let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
    let size = [rect.width() as u32, rect.height() as u32];
    let pixel = [(b.x - rect.left()) as u32, (b.y - rect.top()) as u32];
    let at_b = volgraph::reference::pick(&g, &reg, p.plan(), &vols, size, pixel).unwrap().expect("the blob under b");
    assert!(h.state().crosshair().as_vec3().distance(at_b) < 1e-3, "the crosshair {:?} is not b's pick {at_b:?}", h.state().crosshair());
    eprintln!("picks dropped as stale: {}", h.state().picks_dropped());
}

/// A `--script` drag, fed to the harness as the window's input hook feeds
/// it: the camera orbits, and every frame after the first has its UI-thread
/// time recorded for the printed percentiles.
#[test]
fn a_scripted_drag_orbits_and_times_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let Some(mut h) = harness_on(blob_source(dir.path())) else { return };
    let eye = h.state().graph().unwrap().camera.eye;
    h.state_mut().play_script_now(volgraph::viewer::script::Interaction::Drag, 6);
    let start = std::time::Instant::now();
    while !h.state().script().is_some_and(|s| s.done()) {
        for e in h.state_mut().take_script_events() {
            h.event(e);
        }
        h.step();
        assert!(start.elapsed().as_secs() < 60, "the script did not finish");
    }
    for e in h.state_mut().take_script_events() {
        h.event(e);
    }
    h.step();
    let s = h.state().script().unwrap();
    assert_eq!(s.frame_ms.len(), 5, "one time per frame after the first");
    assert!(s.frame_ms.iter().all(|ms| *ms > 0.0));
    assert!(s.summary().contains("over 5 frames"), "{}", s.summary());
    assert_ne!(h.state().graph().unwrap().camera.eye, eye, "the scripted drag orbits the camera");
}

/// Progressive refinement in time: with a budget of 1500 pixels a UI
/// frame, a still 96-pixel frame is drawn in bands over several UI frames —
/// none drawing more than the budget — while the last whole image stays
/// shown; once whole, the shown frame is exactly the frame drawn at once.
/// A change during the refinement restarts it, and what shows at the end is
/// the changed case.
#[test]
fn still_frames_refine_band_by_band_within_the_frame_budget() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ViewerOptions { max_res: 96, frame_budget_px: Some(1500), ..Default::default() };
    let Some(mut h) = harness_opts(blob_source(dir.path()), common::registry(), opts) else { return };
    let size = h.state().render_size();
    assert!(size[0] as u64 * size[1] as u64 > 3 * 1500, "the still frame {size:?} is several budgets");
    let full = h.state().render_image(size).unwrap();
    assert_eq!(common::max_diff(&h.state().shown_frame().unwrap(), &full), 0, "the refined frame is the whole frame");
    assert!(h.state().max_pixels_per_frame() <= 1500, "a UI frame drew {} pixels", h.state().max_pixels_per_frame());

    // An opacity edit: the old image stays until the new one is whole.
    h.state_mut().edit(|g, _| {
        volgraph::viewer::scene::set_param(g, 2, "opacity", volgraph::value::Value::Float(1.0));
    });
    // Past the interaction (0.3 s of simulated time), then refining.
    h.run_steps(4);
    let mut shown_while_refining = Vec::new();
    let start = std::time::Instant::now();
    while h.state().is_busy() {
        let _ = h.render();
        if h.state().is_refining() {
            shown_while_refining.push(h.state().shown_frame().unwrap());
        }
        h.step();
        assert!(start.elapsed().as_secs() < 60, "the refinement did not finish");
    }
    let _ = h.render();
    let edited = h.state().render_image(size).unwrap();
    assert_ne!(edited, full, "the edit changes the frame");
    let last = h.state().shown_frame().unwrap();
    assert_eq!(common::max_diff(&last, &edited), 0, "after refining, the edited frame shows");
    assert!(shown_while_refining.len() >= 2, "the edited still frame took {} UI frames to refine", shown_while_refining.len());
    // While it refined, a whole older image showed (the last interactive
    // frame, smaller), never the bands drawn so far.
    for f in &shown_while_refining {
        assert!(f.dimensions() != last.dimensions() || *f == full, "a half-drawn frame was shown");
    }
    assert!(h.state().max_pixels_per_frame() <= 1500, "a UI frame drew {} pixels", h.state().max_pixels_per_frame());
}

/// A mask recompute does not hold up the UI thread: the edit that moves
/// the skull mask's capture view returns with the mask's CPU copy still on
/// its way, yet the 3D view already draws the new mask (the pass wrote its
/// texture), exactly as `render` draws the edited case; once the copy has
/// arrived the slices and picks read the same mask `render` computes.
#[test]
fn a_mask_recompute_draws_at_once_and_its_copy_arrives_later() {
    let Some(mut h) = harness_on(Source::Graph(common::root().join("graphs/skull_mask_view_independent.toml"))) else { return };
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let before = h.state().drawn_volumes();
    h.state_mut().edit(|g, _| {
        volgraph::viewer::camera::orbit(&mut g.camera, 50.0, 10.0);
        assert!(volgraph::mask::capture_view(g, 3));
    });
    assert_eq!(h.state().masks_pending(), 1, "the edit waited for the mask's readback");
    let g = h.state().graph().unwrap().clone();
    let size = h.state().render_size();
    let shown = h.state().render_image(size).unwrap();
    let mut r = common::renderer().unwrap();
    let p = r.prepare(&g, h.state().registry()).unwrap();
    assert_eq!(common::max_diff(&shown, &r.render_view(&p, &g, size).unwrap()), 0, "the view drew the new mask before its copy arrived");
    settle(&mut h);
    assert_eq!(h.state().masks_pending(), 0);
    let after = h.state().drawn_volumes();
    assert_eq!(after.len(), p.volumes.len());
    let mut changed = 0;
    for ((a, b), old) in after.iter().zip(&p.volumes).zip(&before) {
        assert_eq!(a.source, b.source);
        assert!(a.frame_f32(0) == b.frame_f32(0), "{}: the viewer's copy is not render's", a.source.display());
        changed += usize::from(a.frame_f32(0) != old.frame_f32(0));
    }
    assert_eq!(changed, 1, "the edit changed the mask and nothing else");
}
