//! Cutting and focus+context nodes (issue 6): interval nodes against closed
//! forms (the silhouette of the kept region is the projected object; cutting
//! by exclusion leaves two intervals whose samples average as computed here),
//! and every kind — cutting planes and objects, union, CVR, section, probe,
//! lens — against the CPU oracle within 2/255, alone and composed with the
//! AVM-pipeline nodes.

use crate::common;
use common::*;
use volgraph::phantom::Phantom;

const TOP: [f32; 3] = [0.0, 0.0, 60.0];
const UPY: [f32; 3] = [0.0, 1.0, 0.0];
/// Opaque above 0.5: a solid surface wherever the value is 1.
const SOLID: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 0.8, 0.6, 0.4, 1.0], [1.0, 0.8, 0.6, 0.4, 1.0]], window_center = 0.5, window_width = 1.0";
/// Grey level = value, opaque: for averages that read the value back.
const RAMP: &str = "tf = [[0.0, 0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0, 1.0]], window_center = 0.5, window_width = 1.0";

fn phantoms(dir: &std::path::Path) {
    blob_and_tube(dir);
    let mut c = Phantom::centred([32, 32, 32], [1.0; 3]);
    c.fill(|_, _| 1.0);
    c.write_nifti(&dir.join("solid.nii")).unwrap();
    let mut z = Phantom::centred([32, 32, 32], [1.0; 3]);
    z.fill(|w, _| (w.z * w.z / 256.0) as f32);
    z.write_nifti(&dir.join("zsq.nii")).unwrap();
}

fn compare(name: &str, g: &volgraph::graph::SceneGraph) -> Option<image::RgbaImage> {
    let mut r = renderer()?;
    let reg = registry();
    let (gpu, cpu) = gpu_and_reference(&mut r, g, &reg);
    keep(&gpu, &format!("cut_{name}_gpu.png"));
    keep(&cpu, &format!("cut_{name}_cpu.png"));
    let d = max_diff(&gpu, &cpu);
    assert!(d <= 2, "{name}: GPU and CPU reference differ by {d}/255");
    Some(gpu)
}

/// The two-volume scene (blob and tube) with `cut` nodes (ids 40..) on the composite.
fn two_volumes(cut: &[(u32, &str, &str, &str)], intervals: &str, sections: &str) -> G {
    let mut g = G::new(40, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(2, "volume", "", "file = \"tube.nii\"")
        .node(3, "classify.lut1d", "in = 1", "tf = \"hot\", window_center = 0.4, window_width = 0.8, opacity = 0.6")
        .node(4, "shade.phong", "in = 3", "")
        .node(5, "classify.lut1d", "in = 2", "tf = \"winter\", window_center = 0.5, window_width = 0.5")
        .node(6, "combine.linear", "in = [4, 5]", "");
    for (id, kind, inputs, params) in cut {
        g = g.node(*id, kind, inputs, params);
    }
    let mut inputs = String::from("in = 6");
    if !intervals.is_empty() {
        inputs.push_str(&format!(", intervals = [{intervals}]"));
    }
    if !sections.is_empty() {
        inputs.push_str(&format!(", sections = [{sections}]"));
    }
    g.node(9, "composite.front_to_back", &inputs, "")
}

#[test]
fn every_interval_kind_matches_the_reference_and_shows_its_cut() {
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    /// (name, cutting nodes, the composite's intervals, the object cut and
    /// whether the cut keeps its inside; None for unbounded cuts: planes, CVR).
    type Case<'a> = (&'a str, Vec<(u32, &'a str, &'a str, &'a str)>, &'a str, Option<(Object, bool)>);
    let wedge = vec![[1.0, 1.0, 0.0, 6.0], [-1.0, 1.0, 0.0, 6.0], [0.0, -1.0, 0.0, 9.0], [0.0, 0.0, 1.0, 8.0], [0.0, 0.0, -1.0, 10.0]];
    let cases: Vec<Case> = vec![
        (
            "plane_front",
            vec![(40, "interval.plane", "", "point = [0.0, 0.0, 2.0], normal = [0.3, -0.4, 1.0], mode = \"front\"")],
            "40",
            None,
        ),
        ("plane_back", vec![(40, "interval.plane", "", "point = [2.0, 0.0, 0.0], normal = [1.0, -1.0, 0.2], mode = \"back\"")], "40", None),
        (
            "plane_both",
            vec![(40, "interval.plane", "", "point = [0.0, 0.0, 4.0], normal = [0.0, 0.0, 1.0], mode = \"both\", thickness = 7.0")],
            "40",
            None,
        ),
        (
            "box_in",
            vec![(40, "interval.box", "", "center = [2.0, 0.0, 1.0], size = [14.0, 20.0, 16.0], rotate = [0.0, 20.0, 30.0]")],
            "40",
            Some((Object::Cuboid { c: [2.0, 0.0, 1.0], size: [14.0, 20.0, 16.0], rotate: [0.0, 20.0, 30.0] }, true)),
        ),
        (
            "box_out",
            vec![(40, "interval.box", "", "center = [4.0, -4.0, 4.0], size = [12.0, 12.0, 12.0], mode = \"exclusion\"")],
            "40",
            Some((Object::Cuboid { c: [4.0, -4.0, 4.0], size: [12.0; 3], rotate: [0.0; 3] }, false)),
        ),
        (
            "sphere_in",
            vec![(40, "interval.sphere", "", "center = [1.0, 2.0, 0.0], radius = 9.0")],
            "40",
            Some((Object::Sphere { c: [1.0, 2.0, 0.0], r: 9.0 }, true)),
        ),
        (
            "sphere_out",
            vec![(40, "interval.sphere", "", "center = [3.0, -3.0, 3.0], radius = 8.0, mode = \"exclusion\"")],
            "40",
            Some((Object::Sphere { c: [3.0, -3.0, 3.0], r: 8.0 }, false)),
        ),
        (
            "convex_wedge",
            vec![(
                40,
                "interval.convex",
                "",
                "plane0 = [1.0, 1.0, 0.0, 6.0], plane1 = [-1.0, 1.0, 0.0, 6.0], plane2 = [0.0, -1.0, 0.0, 9.0], plane3 = [0.0, 0.0, 1.0, 8.0], plane4 = [0.0, 0.0, -1.0, 10.0], mode = \"exclusion\"",
            )],
            "40",
            Some((Object::Convex(wedge), false)),
        ),
        (
            "union",
            vec![
                (41, "interval.sphere", "", "center = [-5.0, 0.0, 0.0], radius = 6.0"),
                (42, "interval.box", "", "center = [6.0, 0.0, 0.0], size = [8.0, 30.0, 30.0]"),
                (40, "interval.union", "a = 41, b = 42", ""),
            ],
            "40",
            Some((
                Object::Union(vec![
                    Object::Sphere { c: [-5.0, 0.0, 0.0], r: 6.0 },
                    Object::Cuboid { c: [6.0, 0.0, 0.0], size: [8.0, 30.0, 30.0], rotate: [0.0; 3] },
                ]),
                true,
            )),
        ),
        (
            // Only the blob is cut; the tube stays whole.
            "apply_to_blob_only",
            vec![(40, "interval.sphere", "apply_to = [1]", "center = [3.0, -3.0, 3.0], radius = 10.0, mode = \"exclusion\"")],
            "40",
            Some((Object::Sphere { c: [3.0, -3.0, 3.0], r: 10.0 }, false)),
        ),
        (
            // Two nodes intersect: a slab, then a sphere removed from the tube only.
            "two_nodes",
            vec![
                (40, "interval.plane", "", "point = [0.0, 0.0, -6.0], normal = [0.0, 0.0, 1.0], mode = \"back\""),
                (41, "interval.sphere", "apply_to = [2]", "center = [3.0, -2.0, 0.0], radius = 6.0, mode = \"exclusion\""),
            ],
            "40, 41",
            None,
        ),
        // CVR: the blob's 0.45 surface starts a 6 mm band 1 mm deep, cutting the tube.
        ("cvr", vec![(40, "interval.cvr", "band = 1, apply_to = [2]", "value = 0.45, d1 = 1.0, d2 = 6.0")], "40", None),
    ];
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let uncut_graph = graph_in(dir.path(), "uncut.toml", &two_volumes(&[], "", "").text);
    let p = r.prepare(&uncut_graph, &reg).unwrap();
    let uncut = r.render_image(&p, &uncut_graph, [40, 40]).unwrap();
    let pin = Pinhole::of(&uncut_graph, [40, 40]);
    for (name, nodes, intervals, object) in cases {
        let g = graph_in(dir.path(), "g.toml", &two_volumes(&nodes, intervals, "").text);
        let Some(img) = compare(name, &g) else { return };
        let lit = img.pixels().filter(|p| p.0[0] > 8 || p.0[1] > 8 || p.0[2] > 8).count();
        assert!(lit > 40, "{name}: the image is nearly blank ({lit} lit pixels)");
        // The cut shows: pixels changed against the uncut scene; removing by
        // exclusion changes only pixels whose ray meets the object…
        let removed = object.as_ref().and_then(|(o, keeps_inside)| (!keeps_inside).then_some(o));
        let changed = changed_by_cut(name, &img, &uncut, &pin, removed);
        // …and keeping by inclusion leaves nothing where the ray misses it.
        if let Some((object, true)) = &object {
            for (x, y, px) in img.enumerate_pixels() {
                if !object.hit(pin.eye, pin.dir([x as f64 + 0.5, y as f64 + 0.5]), 1.0) {
                    assert!(
                        px.0[..3].iter().all(|c| *c <= 2),
                        "{name}: pixel ({x}, {y}) lies outside the kept object but shows {:?}",
                        px.0
                    );
                }
            }
        }
        assert!(changed >= 20, "{name}: only {changed} pixels differ from the uncut scene: the cut does (nearly) nothing");
    }
}

/// Pixel centres of the 32² orthographic top view: world (x, y), 1 px = 1 mm.
fn centre(col: u32, row: u32) -> (f32, f32) {
    (col as f32 - 15.5, 15.5 - row as f32)
}

#[test]
fn inclusion_silhouettes_are_the_projected_objects() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    let solid = |cut: &str, params: &str| {
        G::new(32, "orthographic", TOP, UPY, "")
            .node(1, "volume", "", "file = \"solid.nii\"")
            .node(2, "classify.lut1d", "in = 1", SOLID)
            .node(3, "combine.linear", "in = [2]", "")
            .node(4, cut, "", params)
            .node(5, "composite.front_to_back", "in = 3, intervals = [4]", "")
    };
    // Box [-3, 9] × [-6, 2] (× the whole depth): lit exactly inside its projection.
    let g = graph_in(dir.path(), "box.toml", &solid("interval.box", "center = [3.0, -2.0, 0.0], size = [12.0, 8.0, 60.0]").text);
    let p = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&p, &g, [32, 32]).unwrap();
    keep(&img, "cut_silhouette_box.png");
    let mut checked = 0;
    for row in 0..32 {
        for col in 0..32 {
            let (x, y) = centre(col, row);
            let edge = ((x + 3.0).abs() < 1.0 || (x - 9.0).abs() < 1.0) && (-7.0..3.0).contains(&y)
                || ((y + 6.0).abs() < 1.0 || (y - 2.0).abs() < 1.0) && (-4.0..10.0).contains(&x);
            if edge {
                continue;
            }
            let inside = (-3.0..9.0).contains(&x) && (-6.0..2.0).contains(&y);
            let lit = img.get_pixel(col, row).0[0] > 100;
            assert_eq!(lit, inside, "box silhouette at pixel ({col}, {row}) = world ({x}, {y})");
            checked += 1;
        }
    }
    assert!(checked > 800);
    // Sphere of radius 10 at (2, 1, 0): lit exactly where the pixel centre is within 10 mm of (2, 1).
    let g = graph_in(dir.path(), "sphere.toml", &solid("interval.sphere", "center = [2.0, 1.0, 0.0], radius = 10.0").text);
    let p = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&p, &g, [32, 32]).unwrap();
    keep(&img, "cut_silhouette_sphere.png");
    for row in 0..32 {
        for col in 0..32 {
            let (x, y) = centre(col, row);
            let rho = ((x - 2.0).powi(2) + (y - 1.0).powi(2)).sqrt();
            if (rho - 10.0).abs() < 1.0 {
                continue;
            }
            let lit = img.get_pixel(col, row).0[0] > 100;
            assert_eq!(lit, rho < 10.0, "sphere silhouette at pixel ({col}, {row}), rho = {rho}");
        }
    }
}

/// Exclusion of a sphere from a volume whose value is z²/256, seen from above
/// with an averaging composite: through the sphere the ray keeps two pieces,
/// [entry, sphere in] and [sphere out, exit], and the pixel is the mean of
/// z²/256 over the samples at a + (k + ½)·step of each piece.
#[test]
fn exclusion_leaves_two_intervals_whose_samples_average_as_computed() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    let text = G::new(32, "orthographic", TOP, UPY, "")
        .node(1, "volume", "", "file = \"zsq.nii\"")
        .node(2, "classify.lut1d", "in = 1", RAMP)
        .node(3, "combine.linear", "in = [2]", "")
        .node(4, "interval.sphere", "", "center = [0.0, 0.0, 0.0], radius = 11.0, mode = \"exclusion\"")
        .node(5, "composite.average", "in = 3, intervals = [4]", "")
        .text;
    let g = graph_in(dir.path(), "zsq.toml", &text);
    let p = r.prepare(&g, &reg).unwrap();
    let img = r.render_image(&p, &g, [32, 32]).unwrap();
    keep(&img, "cut_exclusion_average.png");
    let step = 0.5f32;
    let eye_z = 60.0f32;
    // The ray runs down from z = 60: t = 60 - z. The box spans z in [-16, 16].
    let samples = |a: f32, b: f32| -> Vec<f32> {
        let mut v = Vec::new();
        let mut k = 0;
        loop {
            let t = a + (k as f32 + 0.5) * step;
            if t > b {
                break;
            }
            v.push(eye_z - t);
            k += 1;
        }
        v
    };
    let mut two_piece_pixels = 0;
    for row in 2..30 {
        for col in 2..30 {
            let (x, y) = centre(col, row);
            let rho2 = x * x + y * y;
            let (t0, t1) = (eye_z - 16.0, eye_z + 16.0);
            if (110.0..132.0).contains(&rho2) {
                continue; // grazing the sphere: a sample may fall either side of it by rounding
            }
            let zs = if rho2 < 121.0 {
                let h = (121.0 - rho2).sqrt();
                two_piece_pixels += 1;
                let mut zs = samples(t0, eye_z - h);
                zs.extend(samples(eye_z + h, t1));
                zs
            } else {
                samples(t0, t1)
            };
            // Voxel centres end at ±15.5: beyond them the value is clamped to the edge voxel's.
            let value = |z: f32| {
                let zc = z.clamp(-15.5, 15.5);
                zc * zc / 256.0
            };
            let mean = zs.iter().map(|z| value(*z)).sum::<f32>() / zs.len() as f32;
            let expect = (mean * 255.0).round() as i32;
            let got = img.get_pixel(col, row).0[0] as i32;
            assert!((got - expect).abs() <= 2, "pixel ({col}, {row}) rho² {rho2}: average {got}, expected {expect}");
        }
    }
    assert!(two_piece_pixels > 300, "{two_piece_pixels} pixels crossed the sphere");
}

#[test]
fn section_probe_and_lens_match_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    // Overview design: semi-transparent blob with an opaque section of the tube's volume.
    let g = two_volumes(
        &[(
            40,
            "section.plane",
            "volume = 1",
            "point = [0.0, 0.0, -2.0], normal = [0.2, 0.1, 1.0], window_center = 0.5, window_width = 1.0",
        )],
        "",
        "40",
    );
    let g = graph_in(dir.path(), "section.toml", &g.text);
    compare("section", &g);
    // The probe on the blob, a clip plane on the tube: two techniques on two volumes at once.
    let text = G::new(40, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(2, "volume", "", "file = \"tube.nii\"")
        .node(3, "classify.lut1d", "in = 1", "tf = \"gray\", window_center = 0.4, window_width = 0.8, opacity = 0.5")
        .node(
            4,
            "modulate.probe",
            "in = 3",
            "center = [2.0, -3.0, 2.0], radius = 7.0, tf = \"hot\", window_center = 0.5, window_width = 0.6, context_opacity = 0.4",
        )
        .node(5, "shade.phong", "in = 4", "")
        .node(20, "control.plane", "", "normal = [0.0, 0.0, 1.0], point = [0.0, 0.0, 3.0]")
        .node(6, "clip.plane", "in = 2, plane = 20", "")
        .node(7, "classify.lut1d", "in = 6", "tf = \"winter\", window_center = 0.5, window_width = 0.5")
        .node(8, "combine.linear", "in = [5, 7]", "")
        .node(9, "composite.front_to_back", "in = 8", "")
        .text;
    compare("probe_and_clip", &graph_in(dir.path(), "probe.toml", &text));
    // The lens over the blob.
    let g = two_volumes(
        &[(
            40,
            "ray.lens",
            "volume = 1",
            "center = [0.0, 0.0, 0.0], radius = 8.0, magnification = 2.5, focal_distance = 40.0, tf = \"hot\", window_center = 0.5, window_width = 0.6, threshold = 0.2",
        )],
        "",
        "",
    );
    let text = g.text.replace("inputs = { in = 6 }\n", "inputs = { in = 6, ray = 40 }\n");
    compare("lens", &graph_in(dir.path(), "lens.toml", &text));
}

/// Moving a cutting sphere, and moving the probe, are uniform writes: no
/// pipeline is built, the image changes, and it is exactly what a fresh
/// prepare of the edited graph draws. The probe's edit changes only pixels
/// whose ray passes through its old or its new sphere (rim included), and
/// the new place lights up.
#[test]
fn moving_a_cutting_object_or_the_probe_builds_no_pipeline() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    let vec3 = |x: f64, y: f64, z: f64| volgraph::value::Value::List([x, y, z].into_iter().map(volgraph::value::Value::Float).collect());
    let mut g = graph_in(
        dir.path(),
        "g.toml",
        &two_volumes(&[(40, "interval.sphere", "", "center = [3.0, -3.0, 3.0], radius = 8.0, mode = \"exclusion\"")], "40", "").text,
    );
    let mut p = r.prepare(&g, &reg).unwrap();
    let before = r.render_image(&p, &g, [32, 32]).unwrap();
    let builds = r.pipeline_builds();
    g.node_mut(40).unwrap().params.insert("center".into(), vec3(-3.0, 2.0, 0.0));
    g.node_mut(40).unwrap().params.insert("mode".into(), volgraph::value::Value::Str("inclusion".into()));
    r.update(&mut p, &g, &reg).unwrap();
    let after = r.render_image(&p, &g, [32, 32]).unwrap();
    assert_eq!(r.pipeline_builds(), builds, "moving the sphere built a pipeline");
    assert!(max_diff(&before, &after) > 40, "moving the sphere changed nothing");
    assert_edit_matches_fresh_prepare(&mut r, &g, &reg, &after, &before, "moving the sphere and switching it to inclusion");

    // The probe on the blob (radius 7, rim 2 mm wide).
    let (radius, edge) = (7.0f32, 2.0f32);
    let text = G::new(40, "perspective", PERSP, UPZ, "")
        .node(1, "volume", "", "file = \"blob.nii\"")
        .node(2, "volume", "", "file = \"tube.nii\"")
        .node(3, "classify.lut1d", "in = 1", "tf = \"gray\", window_center = 0.4, window_width = 0.8, opacity = 0.5")
        .node(
            4,
            "modulate.probe",
            "in = 3",
            &format!("center = [-4.0, 3.0, 2.0], radius = {radius:?}, edge = {edge:?}, tf = \"hot\", window_center = 0.5, window_width = 0.6, context_opacity = 0.4"),
        )
        .node(5, "shade.phong", "in = 4", "")
        .node(7, "classify.lut1d", "in = 2", "tf = \"winter\", window_center = 0.5, window_width = 0.5")
        .node(8, "combine.linear", "in = [5, 7]", "")
        .node(9, "composite.front_to_back", "in = 8", "")
        .text;
    let mut g = graph_in(dir.path(), "probe.toml", &text);
    let mut p = r.prepare(&g, &reg).unwrap();
    let before = r.render_image(&p, &g, [32, 32]).unwrap();
    keep(&before, "cut_probe_before.png");
    let builds = r.pipeline_builds();
    let (old, new) = (glam::Vec3::new(-4.0, 3.0, 2.0), glam::Vec3::new(5.0, -4.0, 1.0));
    g.node_mut(4).unwrap().params.insert("center".into(), vec3(new.x as f64, new.y as f64, new.z as f64));
    r.update(&mut p, &g, &reg).unwrap();
    let after = r.render_image(&p, &g, [32, 32]).unwrap();
    keep(&after, "cut_probe_after.png");
    assert_eq!(r.pipeline_builds(), builds, "moving the probe built a pipeline");
    let fresh = r.prepare(&g, &reg).unwrap();
    assert_eq!(max_diff(&after, &r.render_image(&fresh, &g, [32, 32]).unwrap()), 0, "after moving the probe: not the edited graph's image");
    // Where each pixel's ray passes the probe's old and new centres.
    let f = volgraph::encoding::frame_data(&g, p.plan(), &[], [32, 32]);
    let reach = radius + 0.5 * edge + 0.05;
    let (mut changed, mut lit_up) = (0, 0);
    for y in 0..32u32 {
        for x in 0..32u32 {
            let (o, d) = volgraph::encoding::camera_ray(&f, glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            let miss = |c: glam::Vec3| {
                let v = c - o;
                (v - v.dot(d) * d).length()
            };
            let (near_old, near_new) = (miss(old) < reach, miss(new) < reach);
            let diff = before.get_pixel(x, y).0.iter().zip(after.get_pixel(x, y).0).map(|(a, b)| a.abs_diff(b)).max().unwrap();
            if diff > 0 {
                changed += 1;
                assert!(near_old || near_new, "pixel ({x}, {y}) changed by {diff}/255, but its ray misses both probe spheres");
            }
            if near_new && !near_old && diff > 20 {
                lit_up += 1;
            }
        }
    }
    assert!(changed > 40, "moving the probe changed only {changed} pixels");
    assert!(lit_up > 20, "only {lit_up} pixels changed where the probe now is (and was not)");
}

/// IDVR frustum cutaway (two passes): an opaque solid hides a small sphere
/// (the VOI); the cutout, applied to the solid only, opens a view onto it.
#[test]
fn idvr_frustum_opens_a_view_onto_the_voi_and_matches_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    phantoms(dir.path());
    let mut v = Phantom::centred([32, 32, 32], [1.0; 3]);
    v.fill(|w, _| if (w - glam::DVec3::new(3.0, -2.0, -2.0)).length() < 5.0 { 1.0 } else { 0.0 });
    v.write_nifti(&dir.path().join("voi.nii")).unwrap();
    let graph = |cut: bool, stride: u32| {
        let g = G::new(32, "orthographic", TOP, UPY, "")
            .node(1, "volume", "", "file = \"solid.nii\"")
            .node(2, "classify.lut1d", "in = 1", "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 0.9, 0.5, 0.2, 0.08], [1.0, 0.9, 0.5, 0.2, 0.08]], window_center = 0.5, window_width = 1.0")
            .node(3, "volume", "", "file = \"voi.nii\", interpolation = \"nearest\"")
            .node(4, "classify.lut1d", "in = 3", "tf = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [0.51, 0.1, 0.4, 1.0, 1.0], [1.0, 0.1, 0.4, 1.0, 1.0]], window_center = 0.5, window_width = 1.0")
            .node(5, "combine.linear", "in = [2, 4]", "")
            .node(6, "interval.idvr_frustum", "voi = 3, apply_to = [1]", &format!("d = 8, r2 = 5.0, stride = {stride}"));
        if cut {
            g.node(7, "composite.front_to_back", "in = 5, intervals = [6]", "")
        } else {
            g.node(7, "composite.front_to_back", "in = 5", "")
        }
    };
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let g_cut = graph_in(dir.path(), "cut.toml", &graph(true, 1).text);
    let (gpu, cpu) = gpu_and_reference(&mut r, &g_cut, &reg);
    keep(&gpu, "cut_idvr_gpu.png");
    keep(&cpu, "cut_idvr_cpu.png");
    assert!(max_diff(&gpu, &cpu) <= 2, "IDVR: GPU and reference differ by {}/255", max_diff(&gpu, &cpu));
    let g_plain = graph_in(dir.path(), "plain.toml", &graph(false, 1).text);
    let p = r.prepare(&g_plain, &reg).unwrap();
    let plain = r.render_image(&p, &g_plain, [32, 32]).unwrap();
    keep(&plain, "cut_idvr_uncut.png");
    // Above the VOI's centre (world (3, -2) = pixel (18, 17)): hidden by the solid without the cut, blue with it.
    let blue = |img: &image::RgbaImage, c: u32, r: u32| {
        let p = img.get_pixel(c, r).0;
        p[2] as i32 - p[0] as i32
    };
    assert!(blue(&plain, 18, 17) < 0, "without the cutout the solid hides the VOI: {:?}", plain.get_pixel(18, 17));
    assert!(blue(&gpu, 18, 17) > 100, "the cutout shows the VOI: {:?}", gpu.get_pixel(18, 17));
    // Far from the VOI (beyond d + r1 pixels) nothing changes.
    assert_eq!(gpu.get_pixel(1, 1), plain.get_pixel(1, 1));
    assert_eq!(gpu.get_pixel(30, 30), plain.get_pixel(30, 30));
    // The stride changes the search, not the overall picture; it still matches the reference.
    let g3 = graph_in(dir.path(), "stride3.toml", &graph(true, 3).text);
    let (gpu3, cpu3) = gpu_and_reference(&mut r, &g3, &reg);
    assert!(max_diff(&gpu3, &cpu3) <= 2, "IDVR stride 3 differs from the reference");
    assert!(blue(&gpu3, 18, 17) > 100);
}
