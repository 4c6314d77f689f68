//! Ground truth for what the renderer and the oracle share. The GPU-vs-oracle
//! tests hand both paths the same camera rays, frame encoding, tables and
//! parameters, so they test the WGSL arithmetic only; the tests here hold
//! that shared code to expectations computed independently: rays and
//! projections from first principles ([`Pinhole`]), table texels and atlas
//! rows worked out by hand from their definitions, the object table's bytes
//! against naga's layout of the prelude, parameter defaults against the
//! manifest files, and the oracle on its own against closed forms (a slab's
//! opacity, a ball's silhouette, Phong on a plane).

use crate::common;
use common::*;
use glam::{DVec3, Vec2};
use volgraph::encoding;
use volgraph::phantom::Phantom;

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

/// A graph whose camera is `camera` (TOML lines of `[camera]`), with one
/// volume and a MIP of it, for the ray tests.
fn camera_graph(dir: &std::path::Path, size: [u32; 2], camera: &str, file: &str) -> volgraph::graph::SceneGraph {
    let text = format!(
        "[scene]\nsize = [{}, {}]\nbackground = [0.0, 0.0, 0.0, 1.0]\nstep = 0.25\nstep_unit = \"mm\"\n\n[camera]\n{camera}\n\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"{file}\" }}\n\n\
         [[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\nparams = {{ tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0]], window_center = 0.5, window_width = 1.0 }}\n\n\
         [[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = {{ in = [2] }}\n\n\
         [[node]]\nid = 4\nkind = \"composite.mip\"\ninputs = {{ in = 3 }}\n",
        size[0], size[1]
    );
    graph_in(dir, "camera.toml", &text)
}

const CAMERAS: [&str; 3] = [
    "projection = \"perspective\"\neye = [90.0, -60.0, 40.0]\ntarget = [2.0, 1.0, -3.0]\nup = [0.0, 0.0, 1.0]\nfov_y = 40.0",
    "projection = \"perspective\"\neye = [-5.0, 70.0, -20.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.3, 0.0, 1.0]\nfov_y = 65.0",
    "projection = \"orthographic\"\neye = [0.0, -80.0, 30.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\northo_height = 50.0",
];

const SIZES: [[u32; 2]; 3] = [[96, 48], [40, 72], [48, 48]];

/// The library's camera ray through every test pixel, square and not,
/// perspective and orthographic, points where the first-principles ray does.
#[test]
fn camera_rays_follow_from_fov_aspect_and_up() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = Phantom::centred([8, 8, 8], [1.0; 3]);
    p.fill(|_, _| 0.0);
    p.write_nifti(&dir.path().join("v.nii")).unwrap();
    let vol = volgraph::volume::load(&dir.path().join("v.nii")).unwrap();
    for camera in CAMERAS {
        for size in SIZES {
            let g = camera_graph(dir.path(), size, camera, "v.nii");
            let frame = encoding::frame_data_with(&g.camera, &g.scene, &[&vol], size);
            let pin = Pinhole::of(&g, size);
            for (px, py) in [(0, 0), (size[0] - 1, 0), (0, size[1] - 1), (size[0] / 2, size[1] / 3), (size[0] - 1, size[1] - 1)] {
                let pixel = [px as f64 + 0.5, py as f64 + 0.5];
                let (origin, d) = encoding::camera_ray(&frame, Vec2::new(pixel[0] as f32, pixel[1] as f32));
                let want = pin.dir(pixel);
                assert!(d.as_dvec3().distance(want) < 2e-6, "{camera} at {size:?}, pixel ({px}, {py}): ray {d}, expected {want}");
                let off = origin.as_dvec3() - pin.eye;
                if pin.ortho {
                    // In the image plane, the offset is the pixel's position on the visible rectangle.
                    let (nx, ny) = pin.ndc(pixel);
                    assert!((off.dot(pin.right) - nx * pin.half.0).abs() < 1e-3, "{camera}: orthographic ray offset along right");
                    assert!((off.dot(pin.up) - ny * pin.half.1).abs() < 1e-3, "{camera}: orthographic ray offset along up");
                } else {
                    // The ray starts on the eye's line of sight through the pixel.
                    assert!(off.normalize().distance(want) < 1e-4, "{camera}: the ray does not start on the line from the eye");
                }
            }
        }
    }
}

/// A single bright voxel projects, in a MIP, onto the pixel that the field
/// of view, the aspect ratio and the up vector predict — on the GPU and in
/// the oracle, for non-square images and with the eye inside the volume.
#[test]
fn a_bright_voxel_lands_where_the_projection_predicts() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    // 61³ at 1 mm: index (i, j, k) sits at world (i − 30, j − 30, k − 30).
    let voxels = [[40usize, 18, 37], [20, 45, 30], [33, 30, 52]];
    for (n, v) in voxels.iter().enumerate() {
        let mut p = Phantom::centred([61, 61, 61], [1.0; 3]);
        // A cone of radius 3 mm about the voxel: a MIP ray's maximum falls as
        // its distance from the voxel centre grows, whatever the sampling.
        let c = DVec3::new(v[0] as f64 - 30.0, v[1] as f64 - 30.0, v[2] as f64 - 30.0);
        p.fill(|w, _| (1.0 - w.distance(c) / 3.0).max(0.0) as f32);
        p.write_nifti(&dir.path().join(format!("dot{n}.nii"))).unwrap();
    }
    let inside = "projection = \"perspective\"\neye = [2.0, -3.0, -20.0]\ntarget = [0.0, 0.0, 10.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 50.0";
    let mut cases: Vec<(&str, [u32; 2])> = Vec::new();
    for camera in CAMERAS {
        for size in SIZES {
            cases.push((camera, size));
        }
    }
    cases.push((inside, [80, 40]));
    cases.push((inside, [36, 64]));
    for (camera, size) in cases {
        for (n, v) in voxels.iter().enumerate() {
            let g = camera_graph(dir.path(), size, camera, &format!("dot{n}.nii"));
            let pin = Pinhole::of(&g, size);
            let world = DVec3::new(v[0] as f64 - 30.0, v[1] as f64 - 30.0, v[2] as f64 - 30.0);
            let Some(want) = pin.project(world) else { continue };
            if want[0] < 1.0 || want[1] < 1.0 || want[0] > size[0] as f64 - 1.0 || want[1] > size[1] as f64 - 1.0 {
                continue; // off the image for this camera
            }
            let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
            for (what, img) in [("GPU", &gpu), ("oracle", &cpu)] {
                let (mut best, mut at) = (0u8, (0u32, 0u32));
                for (x, y, p) in img.enumerate_pixels() {
                    if p.0[0] > best {
                        best = p.0[0];
                        at = (x, y);
                    }
                }
                assert!(best > 60, "{what}: voxel {v:?} is not visible at {size:?} ({camera})");
                let (cx, cy) = (at.0 as f64 + 0.5, at.1 as f64 + 0.5);
                assert!(
                    (cx - want[0]).abs() <= 1.0 && (cy - want[1]).abs() <= 1.0,
                    "{what}: voxel {v:?} at world {world} shows at pixel {at:?}; the projection predicts ({:.2}, {:.2}) for {size:?} ({camera})",
                    want[0],
                    want[1]
                );
            }
        }
    }
}

/// `rasterize_2d`'s texels against the definition worked out by hand:
/// texel (i, j) sits at x = i/255, g = j/63; a box covers its rectangle
/// with a one-texel linear edge. For the box x ∈ [0.25, 0.5], g ∈ [0.5, 1],
/// row 31 (g = 0.4921) is half inside (coverage (g − 0.5)·63 + 1 = 0.5),
/// row 30 outside, rows 32…63 inside; along x, texel 63 (x = 0.2471) is
/// (x − 0.25)·255 + 1 = 0.25 covered, texel 64 (0.2510) fully.
#[test]
fn two_d_table_texels_match_the_box_definition() {
    use volgraph::value::TfBox;
    let rows = encoding::rasterize_2d(&[TfBox { x: [0.25, 0.5], g: [0.5, 1.0], rgba: [1.0, 0.5, 0.0, 0.8] }]);
    assert_eq!((rows.len(), rows[0].len()), (64, 256));
    let a = |i: usize, j: usize| rows[j][i][3];
    assert!(close(a(100, 40), 0.8, 1e-6) && close(a(100, 63), 0.8, 1e-6) && close(a(100, 32), 0.8, 1e-6));
    assert!(close(a(100, 31), 0.4, 1e-4), "row 31 is the half-covered edge row: {}", a(100, 31));
    assert_eq!(a(100, 30), 0.0, "row 30 lies below the box");
    assert_eq!(a(100, 0), 0.0);
    assert!(close(a(63, 40), 0.2, 1e-4), "texel 63 is a quarter covered: {}", a(63, 40));
    assert!(close(a(64, 40), 0.8, 1e-6));
    assert_eq!(a(62, 40), 0.0);
    // x = 0.5 is texel 127.5: texel 127 inside, 128 half (0.5 − 0.50196)·255 + 1 = 0.5.
    assert!(close(a(127, 40), 0.8, 1e-6) && close(a(128, 40), 0.4, 1e-4) && a(129, 40) == 0.0);
    assert_eq!(rows[40][100][..3], [1.0, 0.5, 0.0]);
}

/// A 2D table end to end: a linear ramp has one gradient magnitude
/// everywhere, so a box over a band of magnitudes shows the ramp when its
/// magnitude lies in the band and nothing when it does not (GPU and oracle).
#[test]
fn a_two_d_table_selects_by_gradient_magnitude() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    // value = slope · (x + 16) mm: |∇| = slope per mm; gradient_max 1 maps it to g = slope. The box
    // covers g ∈ [0.2, 0.4] with a one-row (1/63) edge: 0.6 and 0.05 lie beyond both edges.
    for (slope, shown) in [(0.3f64, true), (0.6, false), (0.22, true), (0.05, false)] {
        let mut p = Phantom::centred([33, 33, 33], [1.0; 3]);
        p.fill(|w, _| (slope * (w.x + 16.0)) as f32);
        // One file per slope: the renderer caches volumes by path.
        let file = format!("ramp{slope}.nii");
        p.write_nifti(&dir.path().join(&file)).unwrap();
        let g = G::new(24, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], "")
            .node(1, "volume", "", &format!("file = \"{file}\""))
            .node(
                2,
                "classify.lut2d",
                "in = 1",
                "tf = [[0.0, 1.0, 0.2, 0.4, 0.2, 0.9, 0.3, 1.0]], window_center = 0.5, window_width = 1.0, gradient_max = 1.0",
            )
            .node(3, "combine.linear", "in = [2]", "")
            .node(4, "composite.mip", "in = 3", "");
        let g = graph_in(dir.path(), "g.toml", &g.text);
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        for (what, img) in [("GPU", &gpu), ("oracle", &cpu)] {
            let green = img.get_pixel(12, 12).0[1];
            if shown {
                assert!(green > 200, "{what}: slope {slope} lies in the box's band but the pixel is {:?}", img.get_pixel(12, 12).0);
            } else {
                assert!(green < 3, "{what}: slope {slope} lies outside the band but shows {:?}", img.get_pixel(12, 12).0);
            }
        }
    }
}

/// 1D tables against their points: texel i sits at x = i/255, linear between
/// control points, flat beyond the ends; every built-in colour map equals
/// its file's points at each point and halfway between neighbours.
#[test]
fn one_d_tables_match_their_points() {
    use volgraph::value::tf::{TfPoint, rasterize};
    let pts = [
        TfPoint { x: 0.0, rgba: [0.0; 4] },
        TfPoint { x: 0.5, rgba: [1.0, 0.0, 0.0, 0.5] },
        TfPoint { x: 1.0, rgba: [1.0, 1.0, 1.0, 1.0] },
    ];
    let row = rasterize(&pts, 256);
    // Texel 64: x = 64/255 = 0.25098, halfway-ish: 0.50196 of the way to the middle point.
    let f = 64.0f32 / 255.0 / 0.5;
    assert!(close(row[64][0], f, 1e-6) && close(row[64][3], 0.5 * f, 1e-6) && row[64][1] == 0.0);
    assert_eq!(row[0], [0.0; 4]);
    assert_eq!(row[255], [1.0; 4]);
    // Texel 191: x = 0.74902, 0.49804 of the way from the middle to the end.
    let f = (191.0f32 / 255.0 - 0.5) / 0.5;
    assert!(close(row[191][1], f, 1e-6) && close(row[191][3], 0.5 + 0.5 * f, 1e-6));

    let reg = registry();
    for cm in reg.colormaps() {
        // The file's own points, read here with the toml crate.
        let text = std::fs::read_to_string(root().join(&cm.path)).unwrap();
        let doc: toml::Table = text.parse().unwrap();
        let points: Vec<Vec<f64>> = doc["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p.as_array().unwrap().iter().map(|x| x.as_float().or(x.as_integer().map(|i| i as f64)).unwrap()).collect())
            .collect();
        let eval = |x: f32| volgraph::value::tf::eval_tf(&cm.points, x);
        for w in points.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            for c in 0..4 {
                assert!(close(eval(a[0] as f32)[c], a[c + 1] as f32, 1e-6), "{}: at its point x = {}", cm.name, a[0]);
                if b[0] > a[0] {
                    let mid = eval(((a[0] + b[0]) / 2.0) as f32)[c];
                    assert!(
                        close(mid, ((a[c + 1] + b[c + 1]) / 2.0) as f32, 1e-5),
                        "{}: halfway between x = {} and {}",
                        cm.name,
                        a[0],
                        b[0]
                    );
                }
            }
        }
    }
}

/// (member name, offset) of a prelude struct, and its size, as naga lays it out.
fn prelude_layout(name: &str) -> (Vec<(String, u32)>, u32) {
    let text = format!("const NV: u32 = 1u;\n{}{}\n", volgraph::registry::contract::globals(1), volgraph::registry::contract::PRELUDE);
    let module = naga::front::wgsl::parse_str(&text).unwrap();
    let (_, ty) = module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).unwrap();
    let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!() };
    (members.iter().map(|m| (m.name.clone().unwrap(), m.offset)).collect(), *span)
}

/// An object table against its definitions: the label → object map in the
/// atlas (label L at row L / 256, texel L % 256, the object index in red),
/// each component's 1D row equal to its colour map, and the uniform's bytes
/// where naga's layout of the prelude's `ObjectTable` puts each field.
#[test]
fn object_tables_follow_their_definitions() {
    use volgraph::value::objects::{LABEL_ROWS, ObjectTable, TABLE_BYTES};
    let text = r#"v = [
        { name = "a", labels = [1, [10, 12]], volume = 0, tf = "hot", mode = "shaded", window_center = 0.25, window_width = 0.5 },
        { name = "b", labels = [40000], tf = "winter", mode = "mip", opacity = 0.75, clip_min = [-1.0, -2.0, -3.0] },
    ]"#;
    let t: toml::Table = text.parse().unwrap();
    let table = ObjectTable::parse(&volgraph::value::Value::from_toml(&t["v"]).unwrap()).unwrap();
    let reg = registry();
    let rows = encoding::object_atlas_rows(&table, |s| reg.resolve_tf(s)).unwrap();
    let object_of = |label: usize| rows[label / 256][label % 256][0];
    assert_eq!((object_of(1), object_of(10), object_of(12), object_of(40000)), (1.0, 1.0, 1.0, 2.0));
    assert_eq!((object_of(0), object_of(2), object_of(13), object_of(39999), object_of(65535)), (0.0, 0.0, 0.0, 0.0, 0.0));
    assert_eq!(40000 / 256, 156);
    let hot = volgraph::value::tf::rasterize(&reg.resolve_tf(&volgraph::value::TfSource::Named("hot".into())).unwrap(), 256);
    let winter = volgraph::value::tf::rasterize(&reg.resolve_tf(&volgraph::value::TfSource::Named("winter".into())).unwrap(), 256);
    // Components in object order, the background's (object 0, "gray" by default) first.
    let gray = volgraph::value::tf::rasterize(&reg.resolve_tf(&volgraph::value::TfSource::Named("gray".into())).unwrap(), 256);
    assert!(rows[LABEL_ROWS] == gray, "the background's table is the row after the label map");
    assert!(rows[LABEL_ROWS + 1] == hot, "object 1's table is the next row");
    assert!(rows[LABEL_ROWS + 2] == winter, "object 2's table follows");

    let bytes = encoding::object_table_bytes(&table);
    assert_eq!(bytes.len() as u64, TABLE_BYTES);
    let (table_members, span) = prelude_layout("ObjectTable");
    assert_eq!(span as u64, TABLE_BYTES, "TABLE_BYTES is naga's size of struct ObjectTable");
    let at = |name: &str| table_members.iter().find(|(n, _)| n == name).unwrap().1 as usize;
    let (record, record_size) = prelude_layout("ObjectRecord");
    let (component, _) = prelude_layout("ComponentRecord");
    let field = |members: &[(String, u32)], name: &str| members.iter().find(|(n, _)| n == name).unwrap().1 as usize;
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    assert_eq!((u32_at(at("count")), u32_at(at("count") + 4)), (3, 3), "3 objects and their 3 components (background included)");
    // Object 2 ("b"): mode MIP (2), first component 2, one component, visible; opacity 0.75; clip_min.
    let obj2 = at("objects") + 2 * record_size as usize;
    let info = obj2 + field(&record, "info");
    assert_eq!([u32_at(info), u32_at(info + 4), u32_at(info + 8), u32_at(info + 12)], [2, 2, 1, 1]);
    assert_eq!(f32_at(obj2 + field(&record, "clip_max") + 12), 0.75);
    assert_eq!([f32_at(obj2 + field(&record, "clip_min")), f32_at(obj2 + field(&record, "clip_min") + 8)], [-1.0, -3.0]);
    // Component 1 (object "a"): volume 0, atlas row LABEL_ROWS + 1 (relative to the resource), 1D; window 0.25 / 0.5.
    let (_, component_size) = prelude_layout("ComponentRecord");
    let c1 = at("components") + component_size as usize;
    let t1 = c1 + field(&component, "tf");
    assert_eq!([u32_at(t1), u32_at(t1 + 4), u32_at(t1 + 8)], [0, LABEL_ROWS as u32 + 1, 0]);
    let w0 = c1 + field(&component, "window");
    assert_eq!([f32_at(w0), f32_at(w0 + 4)], [0.25, 0.5]);
}

/// Every parameter a node leaves out takes its manifest's `default`, read
/// here straight from the manifest files.
#[test]
fn parameter_defaults_follow_the_manifests() {
    use volgraph::graph::{Node, NodeSpans, SceneGraph};
    use volgraph::value::{Typed, Value};
    let reg = registry();
    let mut checked = 0;
    for kind in reg.kinds() {
        let text = std::fs::read_to_string(root().join(&kind.manifest_path)).unwrap();
        let doc: toml::Table = text.parse().unwrap();
        let Some(params) = doc.get("params").and_then(|p| p.as_table()) else { continue };
        let mut g = SceneGraph::new(root().join("graphs/x.toml"));
        let mut given = std::collections::BTreeMap::new();
        for (name, spec) in params {
            if spec.get("default").is_none() {
                given.insert(name.clone(), Value::Str("../data/nibabel/standard.nii.gz".into()));
            }
        }
        g.add_node(Node { id: 1, kind: kind.name.clone(), label: None, params: given, spans: NodeSpans::default() }).unwrap();
        let got = encoding::node_params(&g, &reg, 1).unwrap_or_else(|d| panic!("{}: {d}", kind.name));
        for (name, spec) in params {
            let Some(default) = spec.get("default") else { continue };
            let ty = spec["type"].as_str().unwrap();
            let num = |v: &toml::Value| v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap() as f32;
            let want = match ty {
                "f32" => Typed::Floats(vec![num(default)]),
                "vec2f" | "vec3f" | "vec4f" => Typed::Floats(default.as_array().unwrap().iter().map(num).collect()),
                "mat4x4f" => {
                    // Written row by row in the file; the uniform holds it column by column.
                    let m: Vec<f32> = default.as_array().unwrap().iter().map(num).collect();
                    Typed::Floats((0..16).map(|k| m[(k % 4) * 4 + k / 4]).collect())
                }
                "u32" => Typed::U32(default.as_integer().unwrap() as u32),
                "i32" => Typed::I32(default.as_integer().unwrap() as i32),
                "bool" => Typed::U32(default.as_bool().unwrap() as u32),
                "enum" => {
                    let choices: Vec<&str> = spec["choices"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
                    Typed::U32(choices.iter().position(|c| *c == default.as_str().unwrap()).unwrap() as u32)
                }
                _ => continue, // tables, polygons, object lists, strings: checked by their own tests
            };
            assert_eq!(got.get(name), Some(&want), "{}.{name}: the default is not the manifest's {default}", kind.name);
            checked += 1;
        }
    }
    assert!(checked > 120, "only {checked} defaults checked");
}

/// The oracle on its own, against closed forms (no GPU): an orthographic ray
/// through an 8 mm constant slab at 0.5 mm steps composites 16 samples of
/// corrected opacity 1 − (1 − α)^(step / unit), so its opacity is
/// 1 − (1 − α)^(16 · 0.5); a MIP of a solid ball shows exactly its disc.
#[test]
fn the_oracle_composites_a_slab_and_projects_a_ball_as_closed_forms_say() {
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut slab = Phantom::centred([8, 8, 8], [1.0; 3]);
    slab.fill(|_, _| 1.0);
    slab.write_nifti(&dir.path().join("slab.nii")).unwrap();
    let mut ball = Phantom::centred([33, 33, 33], [1.0; 3]);
    ball.fill(|w, _| if w.length() < 10.0 { 1.0 } else { 0.0 });
    ball.write_nifti(&dir.path().join("ball.nii")).unwrap();
    let cpu = |g: &volgraph::graph::SceneGraph| {
        let c = volgraph::compile::compile(g, &reg).unwrap();
        let vols: Vec<volgraph::volume::Volume> =
            c.plan.volumes.iter().map(|s| volgraph::volume::load(&g.resolve_path(&s.file)).unwrap()).collect();
        let refs: Vec<&volgraph::volume::Volume> = vols.iter().collect();
        volgraph::reference::render(g, &reg, &c.plan, &refs, g.scene.size).unwrap()
    };
    for alpha in [0.1f32, 0.3, 0.6] {
        let g = G::new(16, "orthographic", [0.0, 0.0, 50.0], [0.0, 1.0, 0.0], "opacity_unit = 1.0\nbackground = [0.0, 0.0, 0.0, 0.0]")
            .node(1, "volume", "", "file = \"slab.nii\"")
            .node(
                2,
                "classify.lut1d",
                "in = 1",
                &format!("tf = [[0.0, 1.0, 1.0, 1.0, {alpha}], [1.0, 1.0, 1.0, 1.0, {alpha}]], window_center = 0.5, window_width = 1.0"),
            )
            .node(3, "combine.linear", "in = [2]", "")
            .node(4, "composite.front_to_back", "in = 3", "ert = 1.0");
        let g = graph_in(dir.path(), "slab.toml", &g.text.replace("background = [0.0, 0.0, 0.0, 1.0]\n", ""));
        let px = cpu(&g);
        let want = 1.0 - (1.0 - alpha).powf(8.0);
        // The pixels over the slab (world |x|, |y| < 3.5: ortho height 32 over 16 px = 2 mm per pixel).
        for (x, y) in [(7, 7), (8, 8), (6, 9)] {
            let a = px[y * 16 + x].w;
            assert!(close(a, want, 1e-4), "α = {alpha}: pixel ({x}, {y}) has opacity {a}, the closed form {want}");
        }
        assert_eq!(px[0].w, 0.0, "outside the slab nothing composites");
    }
    let g = G::new(32, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], "")
        .node(1, "volume", "", "file = \"ball.nii\"")
        .node(2, "classify.lut1d", "in = 1", "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0, 1.0]], window_center = 0.5, window_width = 1.0")
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "composite.mip", "in = 3", "");
    let g = graph_in(dir.path(), "ball.toml", &g.text);
    let px = cpu(&g);
    for row in 0..32usize {
        for col in 0..32usize {
            let (x, y) = (col as f32 - 15.5, 15.5 - row as f32);
            let rho = (x * x + y * y).sqrt();
            let lit = px[row * 32 + col].x > 0.5;
            if rho > 10.5 {
                assert!(!lit, "ball MIP pixel ({col}, {row}) at {rho:.2} mm from the axis is lit");
            } else if rho < 9.0 {
                assert!(lit, "ball MIP pixel ({col}, {row}) at {rho:.2} mm from the axis is dark");
            }
        }
    }
}

/// Phong on a plane, in the oracle alone: a linear ramp along z made opaque
/// above 0 is a plane with normal ±z; seen orthographically at angle θ from
/// it, a headlight gives c · (ka + kd cos θ) + ks cos^n θ (h = l = v).
#[test]
fn the_oracle_shades_a_plane_as_blinn_phong_says() {
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let mut ramp = Phantom::centred([41, 41, 41], [1.0; 3]);
    ramp.fill(|w, _| w.z as f32);
    ramp.write_nifti(&dir.path().join("ramp.nii")).unwrap();
    let (ka, kd, ks, n) = (0.15f32, 0.7f32, 0.25f32, 8.0f32);
    let c = [0.8f32, 0.5, 0.3];
    for theta in [0.0f32, 25.0, 50.0] {
        let t = theta.to_radians();
        let eye = [0.0, -60.0 * t.sin(), 60.0 * t.cos()];
        let g = G::new(16, "orthographic", eye, [0.0, 1.0, 0.0], "")
            .node(1, "volume", "", "file = \"ramp.nii\"")
            .node(2, "classify.lut1d", "in = 1", &format!("tf = [[0.0, {0}, {1}, {2}, 0.0], [0.5, {0}, {1}, {2}, 0.0], [0.5001, {0}, {1}, {2}, 1.0], [1.0, {0}, {1}, {2}, 1.0]], window_center = 0.0, window_width = 20.0", c[0], c[1], c[2]))
            .node(3, "shade.phong", "in = 2", &format!("ambient = {ka}, diffuse = {kd}, specular = {ks}, shininess = {n}"))
            .node(4, "combine.linear", "in = [3]", "")
            .node(5, "composite.front_to_back", "in = 4", "");
        let g = graph_in(dir.path(), "plane.toml", &g.text);
        let cc = volgraph::compile::compile(&g, &reg).unwrap();
        let vol = volgraph::volume::load(&dir.path().join("ramp.nii")).unwrap();
        let px = volgraph::reference::render(&g, &reg, &cc.plan, &[&vol], g.scene.size).unwrap();
        let cos = t.cos();
        for ch in 0..3 {
            let want = (c[ch] * (ka + kd * cos) + ks * cos.powf(n)).min(1.0);
            let got = px[8 * 16 + 8][ch];
            assert!(close(got, want, 1.0 / 255.0), "θ = {theta}°: channel {ch} is {got}, Blinn-Phong says {want}");
        }
    }
}

/// `scene.jitter`: each pixel's samples sit at a + (k + j)·step with j the
/// pixel's hash. A ramp seen head-on with a first-hit composite shows, per
/// pixel, the value of its first sample past 0 — a function of j — so the
/// GPU and the oracle agree pixel by pixel only if their hashes do; the
/// offsets spread over the whole step, and with jitter off every pixel is
/// the same.
#[test]
fn jitter_offsets_match_the_oracle_pixel_by_pixel() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    // value = −z (mm) on a 1 mm grid; opaque from 0 on; red = the first opaque
    // sample's value over one step (0.5 mm), i.e. where in the step it fell.
    let mut p = Phantom::centred([33, 33, 33], [1.0; 3]);
    p.fill(|w, _| -w.z as f32);
    p.write_nifti(&dir.path().join("ramp.nii")).unwrap();
    let graph = |jitter: bool| {
        let g = G::new(32, "orthographic", [0.0, 0.0, 60.0], [0.0, 1.0, 0.0], &format!("jitter = {jitter}"))
            .node(1, "volume", "", "file = \"ramp.nii\"")
            .node(2, "classify.lut1d", "in = 1", "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.002, 0.002, 0.0, 0.0, 1.0], [1.0, 1.0, 0.0, 0.0, 1.0]], window_center = 0.25, window_width = 0.5")
            .node(3, "combine.linear", "in = [2]", "")
            .node(4, "composite.first_hit", "in = 3", "threshold = 0.5");
        graph_in(dir.path(), &format!("jitter{jitter}.toml"), &g.text)
    };
    let (gpu, cpu) = gpu_and_reference(&mut r, &graph(true), &reg);
    keep(&gpu, "jitter_ramp_gpu.png");
    let d = max_diff(&gpu, &cpu);
    assert!(d <= 2, "jittered first hits: GPU and oracle differ by {d}/255 (their pixel hashes disagree)");
    let reds: Vec<u8> = gpu.pixels().map(|p| p.0[0]).collect();
    let (lo, hi) = (*reds.iter().min().unwrap(), *reds.iter().max().unwrap());
    let distinct = reds.iter().collect::<std::collections::BTreeSet<_>>().len();
    assert!(lo < 40 && hi > 215 && distinct > 100, "jitter should spread first hits over the step: red {lo}…{hi}, {distinct} levels");
    let (flat, _) = gpu_and_reference(&mut r, &graph(false), &reg);
    let first = flat.get_pixel(0, 0).0[0];
    assert!(flat.pixels().all(|p| p.0[0] == first), "without jitter every ray samples the same offsets");
}

/// Jittered rendering against the oracle on smooth data (a shaded blob and a
/// tube, perspective): within 2/255 everywhere.
#[test]
fn jittered_renders_match_the_oracle() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    blob_and_tube(dir.path());
    for (name, eye) in [("oblique", PERSP), ("side", [-50.0, 10.0, 5.0])] {
        let g = G::new(40, "perspective", eye, UPZ, "jitter = true")
            .node(1, "volume", "", "file = \"blob.nii\"")
            .node(2, "volume", "", "file = \"tube.nii\"")
            .node(3, "classify.lut1d", "in = 1", "tf = \"hot\", window_center = 0.4, window_width = 0.8, opacity = 0.6")
            .node(4, "shade.phong", "in = 3", "")
            .node(5, "classify.lut1d", "in = 2", "tf = \"winter\", window_center = 0.5, window_width = 0.5")
            .node(6, "combine.linear", "in = [4, 5]", "")
            .node(7, "composite.front_to_back", "in = 6", "");
        let g = graph_in(dir.path(), "g.toml", &g.text);
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        keep(&gpu, &format!("jitter_{name}_gpu.png"));
        let d = max_diff(&gpu, &cpu);
        assert!(d <= 2, "{name}: jittered GPU and oracle differ by {d}/255");
    }
}
