//! GPU images (lavapipe in CI) against the CPU reference ray caster and
//! against analytic expectations. Images land in target/test-images/.

use crate::common;
use common::*;
use volgraph::phantom::Phantom;

fn header(size: u32, projection: &str, eye: [f32; 3], extra: &str) -> String {
    format!(
        "[scene]\nsize = [{size}, {size}]\nbackground = [0.1, 0.1, 0.2, 1.0]\nstep = 0.5\nstep_unit = \"voxel\"\njitter = false\n{extra}\n\
         [camera]\nprojection = \"{projection}\"\neye = [{}, {}, {}]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov_y = 40.0\northo_height = 40.0\n",
        eye[0], eye[1], eye[2]
    )
}

fn chain(vol: u32, file: &str, tf: &str, center: f32, width: f32, shade: bool) -> String {
    let mut s = format!(
        "\n[[node]]\nid = {vol}\nkind = \"volume\"\nparams = {{ file = \"{file}\" }}\n\n[[node]]\nid = {}\nkind = \"classify.lut1d\"\ninputs = {{ in = {vol} }}\n[node.params]\ntf = {tf}\nwindow_center = {center:?}\nwindow_width = {width:?}\n",
        vol + 1
    );
    if shade {
        s.push_str(&format!("\n[[node]]\nid = {}\nkind = \"shade.phong\"\ninputs = {{ in = {} }}\n", vol + 2, vol + 1));
    }
    s
}

fn tail(combine: &str, inputs: &[u32], composite: &str) -> String {
    let ins = inputs.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ");
    format!(
        "\n[[node]]\nid = 90\nkind = \"{combine}\"\ninputs = {{ in = [{ins}] }}\n\n[[node]]\nid = 91\nkind = \"{composite}\"\ninputs = {{ in = 90 }}\n"
    )
}

fn blob() -> Phantom {
    let mut p = Phantom::centred([24, 20, 16], [1.0, 1.25, 1.5]);
    p.fill(|w, _| {
        let d = ((w.x / 9.0).powi(2) + (w.y / 10.0).powi(2) + (w.z / 9.0).powi(2)).sqrt();
        (1.0 - d).max(0.0) as f32 + 0.15 * (w.x * 0.3).sin() as f32
    });
    p
}

#[test]
fn front_to_back_shaded_matches_reference_perspective_and_ortho() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti(&dir.path().join("blob.nii")).unwrap();
    for (projection, eye) in [("perspective", [40.0, -55.0, 30.0]), ("orthographic", [0.0, -60.0, 0.0])] {
        let text = header(64, projection, eye, "")
            + &chain(1, "blob.nii", "\"hot\"", 0.5, 1.0, true)
            + &tail("combine.linear", &[3], "composite.front_to_back");
        let g = graph_in(dir.path(), "g.toml", &text);
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        keep(&gpu, &format!("ftb_{projection}_gpu.png"));
        keep(&cpu, &format!("ftb_{projection}_cpu.png"));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "{projection}: GPU and CPU reference differ by {d}/255");
        // Not a blank picture: the blob covers a good part of the image.
        let bg = image::Rgba([26u8, 26, 51, 255]);
        let covered = gpu.pixels().filter(|p| **p != bg).count();
        assert!(covered > 64 * 64 / 8, "{projection}: only {covered} pixels differ from the background");
    }
}

#[test]
fn two_volumes_with_different_grids_match_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti(&dir.path().join("a.nii")).unwrap();
    // A second grid: coarser, shifted, different extent.
    let mut b = Phantom::new([10, 12, 9], [2.0, 1.5, 2.5], [-4.0, -10.0, -8.0]);
    b.fill(|w, _| if (w - glam::DVec3::new(6.0, 0.0, 2.0)).length() < 7.0 { 0.9 } else { 0.0 });
    b.write_nifti(&dir.path().join("b.nii")).unwrap();
    for combine in ["combine.linear", "combine.max"] {
        let text = header(48, "perspective", [-30.0, -50.0, 25.0], "")
            + &chain(1, "a.nii", "\"gray\"", 0.5, 1.0, true)
            + &chain(10, "b.nii", "\"red\"", 0.5, 1.0, false)
            + &tail(combine, &[3, 11], "composite.front_to_back");
        let g = graph_in(dir.path(), "g.toml", &text);
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        keep(&gpu, &format!("two_{combine}_gpu.png"));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "{combine}: GPU and CPU reference differ by {d}/255");
    }
}

#[test]
fn projections_match_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti(&dir.path().join("blob.nii")).unwrap();
    for composite in ["composite.mip", "composite.minip", "composite.average"] {
        let text = header(48, "perspective", [35.0, -45.0, 20.0], "")
            + &chain(1, "blob.nii", "\"gray_opaque\"", 0.5, 1.2, false)
            + &tail("combine.max", &[2], composite);
        let g = graph_in(dir.path(), "g.toml", &text);
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        keep(&gpu, &format!("{composite}_gpu.png"));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "{composite}: GPU and CPU reference differ by {d}/255");
    }
}

#[test]
fn transform_node_moves_the_volume_where_the_reference_says() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti(&dir.path().join("blob.nii")).unwrap();
    let text = header(48, "perspective", [30.0, -60.0, 20.0], "")
        + "\n[[node]]\nid = 1\nkind = \"volume\"\nparams = { file = \"blob.nii\" }\n\n[[node]]\nid = 5\nkind = \"transform\"\ninputs = { in = 1 }\n[node.params]\ntranslate = [4.0, 0.0, -3.0]\nrotate = [10.0, 20.0, 30.0]\nscale = [1.2, 0.9, 1.0]\n\n[[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = { in = 5 }\n[node.params]\ntf = \"hot\"\n\n[[node]]\nid = 3\nkind = \"shade.phong\"\ninputs = { in = 2 }\n"
        + &tail("combine.linear", &[3], "composite.front_to_back");
    let g = graph_in(dir.path(), "g.toml", &text);
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "transform_gpu.png");
    let d = max_diff(&gpu, &cpu);
    assert!(d <= 2, "GPU and CPU reference differ by {d}/255");
}

/// A constant slab of opacity α seen face-on through n samples composites to
/// 1 − (1 − α)ⁿ (opacity unit = sample distance, so no correction applies).
#[test]
fn constant_slab_composites_to_closed_form() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let n = 10usize;
    let mut p = Phantom::centred([8, 8, n], [1.0; 3]);
    p.fill(|_, _| 1.0);
    p.write_nifti(&dir.path().join("slab.nii")).unwrap();
    let alpha = 0.2f32;
    let text = "[scene]\nsize = [8, 8]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 1.0\nstep_unit = \"mm\"\nopacity_unit = 1.0\n\
         [camera]\nprojection = \"orthographic\"\neye = [0.0, 0.0, 50.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\northo_height = 4.0\n"
        .to_string()
        + &format!("\n[[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"slab.nii\" }}\n\n[[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\n[node.params]\ntf = [[0.0, 1.0, 1.0, 1.0, {alpha:?}], [1.0, 1.0, 1.0, 1.0, {alpha:?}]]\n")
        + "\n[[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = { in = [2] }\n\n[[node]]\nid = 4\nkind = \"composite.front_to_back\"\ninputs = { in = 3 }\n[node.params]\nert = 1.0\n";
    let g = graph_in(dir.path(), "slab.toml", &text);
    let prep = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&prep, &g, [8, 8]).unwrap();
    let expected = 1.0 - (1.0 - alpha).powi(n as i32);
    let want = (expected * 255.0).round() as i32;
    for px in img.pixels() {
        let got = px.0[0] as i32;
        assert!((got - want).abs() <= 1, "pixel {got}, closed form {want} (1 - (1 - {alpha})^{n})");
    }
}

/// An axis-aligned orthographic MIP of the MNI T1 equals the maximum over
/// each voxel column, windowed to the data range (quick-look path).
#[test]
fn axial_ortho_mip_of_mni_t1_is_the_column_maximum() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let file = root().join("data/mni_icbm152_t1.nii.gz");
    let vol = r.volumes.get(&file).unwrap();
    let (lo, hi) = vol.value_range();
    let q = volgraph::quicklook::QuickLook {
        mode: volgraph::quicklook::Mode::Mip,
        view: volgraph::quicklook::View::Axial,
        ortho: true,
        window: Some((lo as f64, hi as f64)),
        modality: None,
        size: None,
    };
    let g = volgraph::quicklook::build(&[(file.clone(), vol.as_ref())], &q, &reg, &root().join("quicklook.toml")).unwrap();
    let [nx, ny, nz] = vol.dims;
    assert_eq!(g.scene.size, [nx as u32, ny as u32], "one pixel per in-plane voxel");
    let prep = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&prep, &g, g.scene.size).unwrap();
    keep(&img, "mni_axial_mip.png");
    let mut worst = 0i32;
    for row in 0..ny {
        for i in 0..nx {
            let j = ny - 1 - row; // anterior (+y, high j) at the top
            let m = (0..nz).map(|k| vol.value(i, j, k, 0)).fold(f32::MIN, f32::max);
            let want = (((m - lo) / (hi - lo)).clamp(0.0, 1.0) * 255.0).round() as i32;
            let got = img.get_pixel(i as u32, row as u32).0[0] as i32;
            worst = worst.max((got - want).abs());
        }
    }
    assert!(worst <= 2, "MIP differs from the column maximum by up to {worst}/255");
}

#[test]
fn parameter_edits_build_no_pipeline_and_change_the_image() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti(&dir.path().join("blob.nii")).unwrap();
    let text = header(32, "perspective", [40.0, -55.0, 30.0], "")
        + &chain(1, "blob.nii", "\"hot\"", 0.5, 1.0, true)
        + &tail("combine.linear", &[3], "composite.front_to_back");
    let mut g = graph_in(dir.path(), "g.toml", &text);
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let builds = r.pipeline_builds();
    let first = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
    let edits: Vec<(u32, &str, volgraph::value::Value)> = vec![
        (2, "window_center", volgraph::value::Value::Float(0.3)),
        (2, "tf", volgraph::value::Value::Str("winter".into())),
        (3, "specular", volgraph::value::Value::Float(0.9)),
        (91, "ert", volgraph::value::Value::Float(0.5)),
    ];
    let mut last = first.clone();
    for (id, name, v) in edits {
        g.node_mut(id).unwrap().params.insert(name.into(), v);
        r.sync(&mut prepared, &g, &reg).unwrap();
        let img = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
        assert_edit_matches_fresh_prepare(&mut r, &g, &reg, &img, &last, &format!("editing {id}.{name}"));
        last = img;
    }
    g.camera.eye = [-40.0, -55.0, 30.0];
    r.sync(&mut prepared, &g, &reg).unwrap();
    let moved = r.render_image(prepared.as_ref().unwrap(), &g, [32, 32]).unwrap();
    assert_edit_matches_fresh_prepare(&mut r, &g, &reg, &moved, &last, "moving the camera");
    assert_eq!(r.pipeline_builds(), builds, "parameter edits built pipelines");
}

#[test]
fn structure_edit_recompiles_and_undo_hits_the_cache() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti(&dir.path().join("blob.nii")).unwrap();
    let text = header(32, "perspective", [40.0, -55.0, 30.0], "")
        + &chain(1, "blob.nii", "\"hot\"", 0.5, 1.0, false)
        + &tail("combine.linear", &[2], "composite.front_to_back");
    let g = graph_in(dir.path(), "g.toml", &text);
    let mut prepared = None;
    r.sync(&mut prepared, &g, &reg).unwrap();
    let hash = prepared.as_ref().unwrap().structure_hash().to_string();
    assert_eq!(r.pipeline_builds(), 1);
    // Insert a shading node between classify and combine.
    let mut edited = g.clone();
    let _ = edited.add_node(volgraph::graph::Node {
        id: 50,
        kind: "shade.phong".into(),
        label: None,
        params: Default::default(),
        spans: Default::default(),
    });
    edited.disconnect(90, "in");
    edited.connect(2, 50, "in");
    edited.connect(50, 90, "in");
    r.sync(&mut prepared, &edited, &reg).unwrap();
    let new_hash = prepared.as_ref().unwrap().structure_hash().to_string();
    assert_ne!(new_hash, hash, "adding a node must change the structure hash");
    assert_eq!(r.pipeline_builds(), 2);
    r.sync(&mut prepared, &g, &reg).unwrap();
    assert_eq!(prepared.as_ref().unwrap().structure_hash(), hash, "removing it restores the old hash");
    assert_eq!(r.pipeline_builds(), 2, "the old structure's pipeline is a cache hit");
}

/// Coordinates, analytically: two volumes on different grids (spacing and
/// origin differ) each hold one bright voxel at a known world point; in
/// orthographic axis views the voxels appear at the pixels their affines
/// predict, with the patient's right (+x) on the image's right (axial, from
/// above; coronal, from behind) and anterior (+y) on the image's left in the
/// sagittal view (from the patient's left).
#[test]
fn volumes_land_where_their_affines_say() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    // Volume A: 1 mm grid from (-20,-20,-20); bright voxel at world (10, 5, -6).
    let mut a = Phantom::new([41, 41, 41], [1.0; 3], [-20.0, -20.0, -20.0]);
    a.fill(|w, _| if (w - glam::DVec3::new(10.0, 5.0, -6.0)).length() < 0.1 { 1.0 } else { 0.0 });
    a.write_nifti(&dir.path().join("a.nii")).unwrap();
    // Volume B: 2 × 2.5 × 4 mm grid from (-18, -15, -16); bright voxel at world (-8, -10, 8).
    let mut b = Phantom::new([19, 13, 9], [2.0, 2.5, 4.0], [-18.0, -15.0, -16.0]);
    b.fill(|w, _| if (w - glam::DVec3::new(-8.0, -10.0, 8.0)).length() < 0.1 { 1.0 } else { 0.0 });
    b.write_nifti(&dir.path().join("b.nii")).unwrap();
    // The camera looks at the origin; 1 pixel = 1 mm over a 41 mm field.
    let views = [
        ("axial", [0.0, 0.0, 100.0], [0.0, 1.0, 0.0], [0usize, 1]),
        ("coronal", [0.0, -100.0, 0.0], [0.0, 0.0, 1.0], [0, 2]),
        ("sagittal", [-100.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1, 2]),
    ];
    for (name, eye, up, axes) in views {
        let text = format!(
            "[scene]\nsize = [41, 41]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.25\nstep_unit = \"mm\"\n\
             [camera]\nprojection = \"orthographic\"\neye = {eye:?}\ntarget = [0.0, 0.0, 0.0]\nup = {up:?}\northo_height = 41.0\n"
        ) + &chain(1, "a.nii", "\"gray_opaque\"", 0.5, 1.0, false)
            + &chain(10, "b.nii", "\"gray_opaque\"", 0.5, 1.0, false)
            + &tail("combine.max", &[2, 11], "composite.mip");
        let g = graph_in(dir.path(), "g.toml", &text);
        let prep = r.prepare(&g, &reg).unwrap();
        let img = r.render_image(&prep, &g, [41, 41]).unwrap();
        keep(&img, &format!("coords_{name}.png"));
        for world in [[10.0f32, 5.0, -6.0], [-8.0, -10.0, 8.0]] {
            // Image x: +x (axial, coronal) or −y (sagittal: anterior on the left); image y: up axis downwards.
            let u = if name == "sagittal" { -world[axes[0]] } else { world[axes[0]] };
            let v = world[axes[1]];
            let (col, row) = ((20.0 + u).round() as u32, (20.0 - v).round() as u32);
            // Brightest pixel in a 3×3 window around the prediction (trilinear spreads a voxel over neighbours).
            let peak = (col.saturating_sub(1)..=col + 1)
                .flat_map(|c| (row.saturating_sub(1)..=row + 1).map(move |r| (c, r)))
                .map(|(c, r)| img.get_pixel(c.min(40), r.min(40)).0[0])
                .max()
                .unwrap();
            assert!(peak > 100, "{name}: voxel at world {world:?} not found near pixel ({col}, {row}); peak {peak}");
            // And it is the local maximum: the pixel at the mirror position is dark.
            let mirror = img.get_pixel(40 - col, row).0[0];
            assert!(mirror < 30, "{name}: mirrored position ({}, {row}) is bright ({mirror}): left/right flipped?", 40 - col);
        }
    }
}

/// An image larger than the GPU allows is a typed error, not a wgpu panic.
#[test]
fn oversized_images_are_refused_with_an_error() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti(&dir.path().join("blob.nii")).unwrap();
    let text = header(16, "perspective", [40.0, -55.0, 30.0], "")
        + &chain(1, "blob.nii", "\"hot\"", 0.5, 1.0, false)
        + &tail("combine.linear", &[2], "composite.mip");
    let g = graph_in(dir.path(), "g.toml", &text);
    let p = r.prepare(&g, &reg).unwrap();
    let max = r.gpu.device.limits().max_texture_dimension_2d;
    match r.render_image(&p, &g, [max + 1, 4]) {
        Err(volgraph::render::RenderError::Limits(m)) => assert!(m.contains("limit"), "{m}"),
        other => panic!("expected a limits error, got {:?}", other.map(|i| i.dimensions())),
    }
    // The renderer still works afterwards.
    assert!(r.render_image(&p, &g, [16, 16]).is_ok());
}

/// The camera ray (shared by the prelude's `camera_ray` and the reference) is
/// good to a few ulp: unprojecting through the far plane was off by up to
/// 0.05 mm at 0.5 m, which moved the samples of rays grazing a volume face by
/// 30× that and split GPU from reference on a real CT seen from just above.
#[test]
fn camera_rays_are_accurate_to_a_few_ulp() {
    use glam::{DMat4, DVec2, Vec2};
    use volgraph::graph::Projection;
    let reg = registry();
    let mut g = volgraph::graph::file::load(&root().join("graphs/demo.toml")).unwrap();
    g.camera.eye = [-560.0, -370.0, 180.0];
    g.camera.target = [-122.0, -122.0, 80.0];
    g.camera.up = [0.0, 0.0, 1.0];
    let plan = volgraph::compile::compile(&g, &reg).unwrap().plan;
    for projection in [Projection::Perspective, Projection::Orthographic] {
        g.camera.projection = projection;
        let f = volgraph::encoding::frame_data(&g, &plan, &[], [48, 48]);
        // The same camera in f64.
        let eye = f.eye.as_dvec3();
        let view = DMat4::look_to_rh(eye, f.forward.as_dvec3(), glam::DVec3::Z);
        let proj = match projection {
            Projection::Perspective => DMat4::perspective_rh((g.camera.fov_y as f64).to_radians(), 1.0, 1.0, 10_000.0),
            Projection::Orthographic => {
                let h = g.camera.ortho_height as f64 * 0.5;
                DMat4::orthographic_rh(-h, h, -h, h, -1000.0, 10_000.0)
            }
        };
        let m = (proj * view).inverse();
        let mut worst = 0.0f64;
        for py in 0..48 {
            for px in 0..48 {
                let pixel = Vec2::new(px as f32 + 0.5, py as f32 + 0.5);
                let (o, d) = volgraph::encoding::camera_ray(&f, pixel);
                let ndc = DVec2::new(pixel.x as f64 / 24.0 - 1.0, 1.0 - pixel.y as f64 / 24.0);
                let (a, b) = (m * ndc.extend(0.0).extend(1.0), m * ndc.extend(1.0).extend(1.0));
                let (a, b) = (a.truncate() / a.w, b.truncate() / b.w);
                let exact = a + 530.0 * (b - a).normalize();
                worst = worst.max((o.as_dvec3() + 530.0 * d.as_dvec3() - exact).length());
            }
        }
        assert!(worst < 1e-3, "{projection:?}: the camera ray is {worst:.2e} mm off at 530 mm");
        // "A few ulp": at most 6 × (530 mm × f32::EPSILON ≈ 6.3e-5 mm), the rounding
        // of an f32 coordinate there (1.5 and 3.2 measured, perspective and orthographic).
        let ulp = 530f64 * f32::EPSILON as f64;
        assert!(worst <= 6.0 * ulp, "{projection:?}: the camera ray is {:.1} ulp off at 530 mm", worst / ulp);
    }
}

/// `path` (a float32 NIfTI-1 as `Phantom::write_nifti` writes it) rewritten
/// with datatype `code` / `bitpix`, `scl_slope` and `scl_inter`: each value
/// r is stored as round((r − inter) / slope), encoded by `put`.
fn requantize(path: &std::path::Path, out: &std::path::Path, code: i16, bitpix: i16, slope: f32, inter: f32, put: &dyn Fn(f64) -> Vec<u8>) {
    let bytes = std::fs::read(path).unwrap();
    let mut h = bytes[..352].to_vec();
    h[70..72].copy_from_slice(&code.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    h[112..116].copy_from_slice(&slope.to_le_bytes());
    h[116..120].copy_from_slice(&inter.to_le_bytes());
    for v in bytes[352..].chunks(4) {
        let r = f64::from(f32::from_le_bytes([v[0], v[1], v[2], v[3]]));
        h.extend(put(((r - f64::from(inter)) / f64::from(slope)).round()));
    }
    std::fs::write(out, h).unwrap();
}

/// Volumes go to the GPU in their native width (uint8/int8 → 1 byte a voxel,
/// uint16/int16 → 2 where the device has R16Unorm, float → 4) and still
/// render within 2/255 of the CPU reference, shaded (the gradients decode
/// too), with scale and intercept applied; int16 keeps −32768 exact.
#[test]
fn native_width_textures_match_the_reference_and_take_their_stored_size() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    // Real values from -200 to about 950, as a CT-like range.
    let mut p = blob();
    p.fill(|w, _| {
        let d = ((w.x / 9.0).powi(2) + (w.y / 10.0).powi(2) + (w.z / 9.0).powi(2)).sqrt();
        (1000.0 * (1.0 - d).max(0.0) + 150.0 * (w.x * 0.3).sin() - 200.0) as f32
    });
    let float = dir.path().join("f32.nii");
    p.write_nifti(&float).unwrap();
    let r16 = r.gpu.has_r16_unorm();
    type Put = Box<dyn Fn(f64) -> Vec<u8>>;
    let cases: Vec<(&str, i16, i16, f32, f32, Put, u32)> = vec![
        ("u8", 2, 8, 5.0, -360.0, Box::new(|s| vec![s.clamp(0.0, 255.0) as u8]), 1),
        ("i8", 256, 8, 5.0, 300.0, Box::new(|s| (s.clamp(-128.0, 127.0) as i8).to_le_bytes().to_vec()), 1),
        ("u16", 512, 16, 0.02, -400.0, Box::new(|s| (s.clamp(0.0, 65535.0) as u16).to_le_bytes().to_vec()), if r16 { 2 } else { 4 }),
        ("i16", 4, 16, 1.0, 0.0, Box::new(|s| (s.clamp(-32768.0, 32767.0) as i16).to_le_bytes().to_vec()), if r16 { 2 } else { 4 }),
    ];
    let mut files = vec![("f32".to_string(), "f32.nii".to_string(), 4)];
    for (name, code, bitpix, slope, inter, put, bpv) in &cases {
        let file = format!("{name}.nii");
        requantize(&float, &dir.path().join(&file), *code, *bitpix, *slope, *inter, put.as_ref());
        files.push((name.to_string(), file, *bpv));
    }
    // int16 with the padding value −32768 in one corner voxel.
    let i16_pad = dir.path().join("i16pad.nii");
    let mut bytes = std::fs::read(dir.path().join("i16.nii")).unwrap();
    bytes[352..354].copy_from_slice(&(-32768i16).to_le_bytes());
    std::fs::write(&i16_pad, bytes).unwrap();
    files.push(("i16 with -32768".into(), "i16pad.nii".into(), if r16 { 2 } else { 4 }));
    for (name, file, bytes_per_voxel) in files {
        let text = header(40, "perspective", [35.0, -45.0, 20.0], "")
            + &chain(1, &file, "\"gray\"", 150.0, 300.0, true)
            + &tail("combine.linear", &[3], "composite.front_to_back");
        let g = graph_in(dir.path(), "g.toml", &text);
        let prepared = r.prepare(&g, &reg).unwrap_or_else(|e| panic!("{name}: {e}"));
        let memory = prepared.gpu_memory();
        assert_eq!(memory[0].bytes_per_voxel, bytes_per_voxel, "{name}: {memory:?}");
        assert_eq!(memory[0].texture_bytes, memory[0].voxels * u64::from(bytes_per_voxel));
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        keep(&gpu, &format!("native_{}_gpu.png", name.replace(' ', "_")));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "{name}: GPU and CPU reference differ by {d}/255");
        assert!(gpu.pixels().filter(|p| p.0[0] > 50).count() > 60, "{name}: the blob is not visible");
    }
}

/// The memory estimate made before allocating equals what the prepared
/// case then holds (the renderer's own accounting, per slot, gradients
/// included); a budget one byte short refuses the case, naming the volumes
/// and the way out, and a budget of exactly the need renders it.
#[test]
fn a_gpu_memory_budget_is_checked_before_anything_is_allocated() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob().write_nifti_u8_gz(&dir.path().join("a.nii.gz")).unwrap();
    blob().write_nifti(&dir.path().join("b.nii")).unwrap();
    let text = header(24, "perspective", [35.0, -45.0, 20.0], "")
        + &chain(1, "a.nii.gz", "\"gray\"", 0.5, 1.0, true)
        + &chain(10, "b.nii", "\"red\"", 0.5, 1.0, true)
        + &tail("combine.linear", &[3, 12], "composite.front_to_back");
    let mut g = graph_in(dir.path(), "g.toml", &text);
    volgraph::graph::apply_sets(&mut g, &["3.gradient=precomputed".to_string()]).unwrap();
    let compiled = volgraph::compile::compile(&g, &reg).unwrap();
    let vols: Vec<_> = compiled.plan.volumes.iter().map(|s| r.volumes.get(&g.resolve_path(&s.file)).unwrap()).collect();
    let need = volgraph::render::budget::estimate(&compiled.plan, &g, &reg, &vols, r.gpu.has_r16_unorm()).unwrap();
    let p = r.prepare(&g, &reg).unwrap();
    let held = p.gpu_memory();
    assert_eq!(held.len(), 2);
    for (n, h) in need.volumes.iter().zip(&held) {
        assert_eq!(
            (n.node, n.texture_bytes, n.gradient_bytes),
            (h.node, h.texture_bytes, h.gradient_bytes),
            "estimate vs held: {n:?} {h:?}"
        );
    }
    assert_eq!(held[0].bytes_per_voxel, 1, "the uint8 file is one byte a voxel");
    assert_eq!(held[1].bytes_per_voxel, 4, "the float file is four");
    assert!(held[0].gradient_bytes > 0 && held[1].gradient_bytes == 0);
    drop(p);

    // One byte short: the case is drawn with its largest volume (the uint8
    // file with its precomputed gradients, 1 + 8 B a voxel, against the
    // float file's 4) one level coarser, saying so, within the budget.
    r.budget = Some(need.total_bytes - 1);
    let p = r.prepare(&g, &reg).expect("a case just over its budget draws at a coarser level");
    assert_eq!(p.levels(), &[[2, 2, 2], [1, 1, 1]], "the largest volume is halved first");
    let notices = p.level_notices().join("\n");
    assert!(
        notices.contains("node 1 (") && notices.contains("a.nii.gz) is drawn at a coarser level, 2× coarser (12×10×8 voxels of 24×20×16)"),
        "{notices}"
    );
    assert!(notices.contains("over the GPU memory budget") && notices.contains("--gpu-memory"), "{notices}");
    let held: u64 = p.gpu_memory().iter().map(|m| m.texture_bytes + m.gradient_bytes).sum();
    assert!(held + need.table_bytes < need.total_bytes, "the renderer's own accounting: {held} B held");
    drop(p);
    // A budget of the tables alone cannot hold any volume at any level: refused, naming what it needs.
    r.budget = Some(need.table_bytes);
    let err = match r.prepare(&g, &reg) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a case over its budget at every level was prepared"),
    };
    assert!(err.contains("over the budget") && err.contains("node 1 (a.nii.gz)") && err.contains("node 10 (b.nii)"), "{err}");
    assert!(err.contains("--set 3.gradient=central"), "the way out names the shading node: {err}");
    r.budget = Some(need.total_bytes);
    let p = r.prepare(&g, &reg).unwrap();
    assert_eq!(p.levels(), &[[1, 1, 1], [1, 1, 1]]);
    assert!(p.level_notices().is_empty());
    let held: u64 = p.gpu_memory().iter().map(|m| m.texture_bytes + m.gradient_bytes).sum();
    assert!(held + need.table_bytes <= need.total_bytes);
}

/// A case four times its budget is drawn at a coarser level that fits, and
/// the picture is the CPU reference's of that level within 2/255; with the
/// budget raised it is drawn in full again (and matches the full reference).
#[test]
fn a_case_over_its_budget_draws_a_coarser_level_that_matches_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut p = Phantom::centred([48, 40, 32], [0.5, 0.625, 0.75]);
    p.fill(|w, _| {
        let d = ((w.x / 9.0).powi(2) + (w.y / 10.0).powi(2) + (w.z / 9.0).powi(2)).sqrt();
        (1.0 - d).max(0.0) as f32 + 0.15 * (w.x * 0.3).sin() as f32
    });
    p.write_nifti(&dir.path().join("big.nii")).unwrap();
    let text = header(48, "perspective", [35.0, -45.0, 20.0], "")
        + &chain(1, "big.nii", "\"gray\"", 0.5, 1.0, true)
        + &tail("combine.linear", &[3], "composite.front_to_back");
    let g = graph_in(dir.path(), "g.toml", &text);
    let compiled = volgraph::compile::compile(&g, &reg).unwrap();
    let vols: Vec<_> = compiled.plan.volumes.iter().map(|s| r.volumes.get(&g.resolve_path(&s.file)).unwrap()).collect();
    let need = volgraph::render::budget::estimate(&compiled.plan, &g, &reg, &vols, r.gpu.has_r16_unorm()).unwrap();
    let budget = need.total_bytes / 4;
    r.budget = Some(budget);
    let (coarse, coarse_ref) = gpu_and_reference(&mut r, &g, &reg);
    let prepared = r.prepare(&g, &reg).unwrap();
    assert_eq!(prepared.levels(), &[[2, 2, 2]]);
    assert_eq!(prepared.volumes[0].dims, [24, 20, 16], "the reference sampled the level drawn");
    assert!(prepared.level_notices()[0].contains("2× coarser (24×20×16 voxels of 48×40×32)"), "{:?}", prepared.level_notices());
    let held: u64 = prepared.gpu_memory().iter().map(|m| m.texture_bytes + m.gradient_bytes).sum();
    assert!(held + need.table_bytes <= budget, "{held} B of volumes held on a budget of {budget} B");
    drop(prepared);
    keep(&coarse, "level_coarse_gpu.png");
    keep(&coarse_ref, "level_coarse_reference.png");
    let d = max_diff(&coarse, &coarse_ref);
    assert!(d <= 2, "the coarse level: GPU and CPU reference differ by {d}/255");

    r.budget = Some(need.total_bytes);
    let (full, full_ref) = gpu_and_reference(&mut r, &g, &reg);
    keep(&full, "level_full_gpu.png");
    assert!(r.prepare(&g, &reg).unwrap().level_notices().is_empty());
    let d = max_diff(&full, &full_ref);
    assert!(d <= 2, "the full level: GPU and CPU reference differ by {d}/255");
    // The levels are different pictures of the same blob: most pixels agree
    // roughly, and some differ (the coarse one was not the full one drawn again).
    let close = full.pixels().zip(coarse.pixels()).filter(|(a, b)| a.0.iter().zip(b.0).all(|(x, y)| x.abs_diff(y) <= 24)).count();
    assert!(close * 10 >= full.pixels().count() * 9, "only {close} pixels of {} near the full picture", full.pixels().count());
    assert!(max_diff(&full, &coarse) > 2, "the coarse level drew the full picture");
}

/// A volume longer than the device's 3D texture limit is drawn halved along
/// that axis only (not refused), saying so, and matches the reference there.
#[test]
fn a_volume_longer_than_the_texture_limit_draws_coarser_along_that_axis() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let max = r.gpu.device.limits().max_texture_dimension_3d as usize;
    let long = max + 252;
    // A rod along x, 0.1 mm voxels: 2300 × 0.1 = 230 mm on lavapipe's 2048 limit.
    let mut p = Phantom::centred([long, 24, 24], [0.1, 1.0, 1.0]);
    p.fill(|w, _| {
        let r = (w.y * w.y + w.z * w.z).sqrt();
        ((1.0 - r / 10.0).max(0.0) * (0.6 + 0.4 * (w.x * 0.05).cos())) as f32
    });
    p.write_nifti_u8_gz(&dir.path().join("rod.nii.gz")).unwrap();
    let size = 64;
    let text = header(size, "orthographic", [0.0, -300.0, 60.0], "")
        .replace("ortho_height = 40.0", &format!("ortho_height = {}", long as f64 * 0.1 * 1.05))
        + &chain(1, "rod.nii.gz", "\"gray\"", 0.5, 1.0, false)
        + &tail("combine.linear", &[2], "composite.front_to_back");
    let g = graph_in(dir.path(), "g.toml", &text);
    let prepared = r.prepare(&g, &reg).unwrap_or_else(|e| panic!("a volume over the texture limit was refused: {e}"));
    assert_eq!(prepared.levels(), &[[2, 1, 1]]);
    assert_eq!(prepared.volumes[0].dims, [long.div_ceil(2), 24, 24]);
    let notice = &prepared.level_notices()[0];
    assert!(notice.contains("2× along x") && notice.contains(&format!("3D texture limit of {max} per axis")), "{notice}");
    drop(prepared);
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "level_long_rod_gpu.png");
    let d = max_diff(&gpu, &cpu);
    assert!(d <= 2, "GPU and CPU reference differ by {d}/255");
    // The rod spans the image: its left, middle and right thirds are lit.
    let lit = |x0: u32, x1: u32| (x0..x1).any(|x| (0..size).any(|y| gpu.get_pixel(x, y).0[0] > 60));
    assert!(lit(2, 20) && lit(24, 40) && lit(44, 62), "the rod is not drawn end to end");
}

/// A frame drawn band by band (as the viewer refines a still frame over
/// several UI frames, each band its own submission) is the frame drawn at
/// once, byte for byte — with a pre-pass too (the IDVR frustum's depth
/// texture, drawn with the first band and read by the later ones).
#[test]
fn a_frame_drawn_in_bands_equals_the_whole_frame() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    for case in ["graphs/demo.toml", "graphs/idvr_cutaway.toml"] {
        let mut g = volgraph::graph::file::load(&root().join(case)).unwrap();
        if let Some(missing) = crate::common::absent_extra_data(&g) {
            crate::common::cannot_run(format!("{case}: {} is absent", missing.display()));
            continue;
        }
        g.scene.size = [64, 48];
        let p = r.prepare(&g, &reg).unwrap();
        let whole = r.render_image(&p, &g, [64, 48]).unwrap();
        for band in [1, 7, 48] {
            let banded = r.render_image_in_bands(&p, &g, [64, 48], band).unwrap();
            assert_eq!(max_diff(&whole, &banded), 0, "{case}: bands of {band} rows differ from the whole frame");
        }
        assert!(whole.pixels().any(|p| p.0[3] > 0 && p.0[0] > 0), "{case}: an empty image proves nothing");
    }
}

/// Twelve shaded volumes, each from its own file and with precomputed
/// gradients, in one graph: it compiles, renders and matches the CPU
/// reference, and every one of the twelve is drawn where its file places it.
/// The shader binds 25 textures (a volume and its gradients per slot, and
/// the table atlas), over the downlevel 16: it runs because the device asks
/// for every binding the adapter has (lavapipe's are many); bindings that do
/// not grow with the number of volumes are still to come (issue 18).
#[test]
fn twelve_shaded_volumes_render_and_match_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let (dims, spacing) = ([16usize, 14, 12], [1.0, 1.0, 1.0]);
    let mut text = header(64, "orthographic", [0.0, -200.0, 0.0], "").replace("ortho_height = 40.0", "ortho_height = 96.0");
    let mut shaded = Vec::new();
    let mut centres = Vec::new();
    for n in 0..12u32 {
        // A 4 × 3 grid in the x–z plane, 22 mm apart.
        let centre = glam::DVec3::new(22.0 * (f64::from(n % 4) - 1.5), 0.0, 22.0 * (f64::from(n / 4) - 1.0));
        let origin = [0, 1, 2].map(|a| centre[a] - (dims[a] as f64 - 1.0) * spacing[a] / 2.0);
        let mut p = Phantom::new(dims, spacing, origin);
        let level = 0.4 + 0.05 * f64::from(n);
        p.fill(|w, _| (level * (1.0 - (w - centre).length() / 6.5).max(0.0)) as f32);
        let file = format!("blob{n}.nii");
        p.write_nifti(&dir.path().join(&file)).unwrap();
        let id = 1 + 3 * n;
        text += &chain(id, &file, "\"gray\"", 0.5, 1.0, true);
        shaded.push(id + 2);
        centres.push(centre);
    }
    text += &tail("combine.linear", &shaded, "composite.front_to_back");
    let mut g = graph_in(dir.path(), "g.toml", &text);
    let sets: Vec<String> = shaded.iter().map(|id| format!("{id}.gradient=precomputed")).collect();
    volgraph::graph::apply_sets(&mut g, &sets).unwrap();
    let prepared = r.prepare(&g, &reg).unwrap_or_else(|e| panic!("twelve volumes: {e}"));
    assert_eq!(prepared.plan().volumes.len(), 12);
    assert!(prepared.precomputed_gradients().iter().all(|on| *on), "{:?}", prepared.precomputed_gradients());
    drop(prepared);
    let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
    keep(&gpu, "twelve_volumes_gpu.png");
    let d = max_diff(&gpu, &cpu);
    assert!(d <= 2, "GPU and CPU reference differ by {d}/255");
    // Orthographic from −y, 96 mm high at 64 px: world (x, z) → pixel.
    let px = |c: glam::DVec3| ((32.0 + c.x * 64.0 / 96.0) as u32, (32.0 - c.z * 64.0 / 96.0) as u32);
    let background = gpu.get_pixel(0, 0).0;
    for (n, c) in centres.iter().enumerate() {
        let (x, y) = px(*c);
        let centre_px = gpu.get_pixel(x, y).0;
        assert!(centre_px[0].abs_diff(background[0]) > 30, "volume {n} is not drawn at its centre ({x}, {y}): {centre_px:?}");
    }
}

/// A frame read back without blocking (`start_image`, then `try_take` until
/// it arrives: what a browser's event loop must do) is the frame
/// `render_image` waits for, byte for byte; taking it does not block.
#[test]
fn a_frame_taken_without_waiting_is_the_waited_frame() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let mut g = volgraph::graph::file::load(&root().join("graphs/demo.toml")).unwrap();
    g.scene.size = [48, 40];
    let p = r.prepare(&g, &reg).unwrap();
    let waited = r.render_image(&p, &g, [48, 40]).unwrap();
    let mut pending = r.start_image(&p, &g, [48, 40]).unwrap();
    let started = std::time::Instant::now();
    let mut polls = 0u32;
    let taken = loop {
        let t = std::time::Instant::now();
        let got = pending.try_take(&r).unwrap();
        assert!(t.elapsed() < std::time::Duration::from_secs(2), "try_take blocked for {:?}", t.elapsed());
        polls += 1;
        if let Some(img) = got {
            break img;
        }
        assert!(started.elapsed() < std::time::Duration::from_secs(60), "the frame never arrived ({polls} polls)");
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    assert_eq!(max_diff(&waited, &taken), 0, "the frame taken without waiting differs");
    assert!(waited.pixels().any(|px| px.0[0] > 0), "an empty image proves nothing");
    eprintln!("arrived after {polls} polls");
}
