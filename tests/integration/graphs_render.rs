//! Every graph in graphs/ renders on the GPU (small, coarse) and matches the
//! CPU reference within 2/255 (bar rare outliers, see below), and picking a
//! pixel that shows something picks a point; the images land in
//! target/test-images/.

use crate::common;
use common::*;
use volgraph::graph::file as graph_file;

#[test]
fn every_graph_renders_and_matches_the_reference() {
    let Some(mut r) = renderer() else { return };
    let reg = registry();
    let mut paths: Vec<_> = std::fs::read_dir(root().join("graphs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    let mut failures = Vec::new();
    for path in paths {
        let mut g = graph_file::load(path.strip_prefix(root()).unwrap()).unwrap();
        // Real data fetched on demand lives in the git-ignored data-extra/.
        if let Some(f) = absent_extra_data(&g) {
            cannot_run(format!("{}: {} is absent (scripts/fetch-real-ct.sh fetches it)", path.display(), f.display()));
            continue;
        }
        // Small and coarse: the reference runs on the CPU.
        g.scene.size = [40, 40];
        g.scene.step = 1.0;
        let (gpu, cpu) = gpu_and_reference(&mut r, &g, &reg);
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        keep(&gpu, &format!("graph_{name}_gpu.png"));
        let d = max_diff(&gpu, &cpu);
        let bg = gpu.get_pixel(0, 0).0;
        let drawn = gpu.pixels().filter(|p| p.0 != bg).count();
        // On real data a handful of samples sit exactly where a gradient
        // turns from zero to non-zero (uint8 voxels): there the GPU's fused
        // multiply-adds and the CPU's separate ones can pick different
        // shading. The phantom tests hold every pixel to 2/255; here at most
        // 0.5 % of the pixels may exceed it, and none by more than 8/255.
        if d > 2 {
            let bad: Vec<(u32, u32)> = (0..40u32)
                .flat_map(|y| (0..40u32).map(move |x| (x, y)))
                .filter(|(x, y)| gpu.get_pixel(*x, *y).0.iter().zip(cpu.get_pixel(*x, *y).0).any(|(a, b)| a.abs_diff(b) > 2))
                .collect();
            if d > 8 || bad.len() * 200 > 40 * 40 {
                failures.push(format!(
                    "{name}: GPU and reference differ by {d}/255 at {} pixels {:?}",
                    bad.len(),
                    &bad[..bad.len().min(6)]
                ));
            } else {
                eprintln!("{name}: {} outlier pixel(s), at most {d}/255", bad.len());
            }
        }
        if drawn < 40 * 40 / 10 {
            failures.push(format!("{name}: only {drawn} pixels differ from the corner"));
        }
        // Picking casts the same rays: a pixel that shows something picks a point.
        let p = r.prepare(&g, &reg).unwrap();
        let vols: Vec<&volgraph::volume::Volume> = p.volumes.iter().map(|v| v.as_ref()).collect();
        let corner = cpu.get_pixel(0, 0).0;
        for px in [[20, 20], [14, 20], [26, 20], [20, 14], [20, 26]] {
            let shows = cpu.get_pixel(px[0], px[1]).0.iter().zip(corner).any(|(a, b)| a.abs_diff(b) > 3);
            match volgraph::reference::pick(&g, &reg, p.plan(), &vols, [40, 40], px) {
                Err(e) => failures.push(format!("{name}: pick at {px:?}: {e}")),
                Ok(None) if shows => {
                    failures.push(format!("{name}: pixel {px:?} shows {:?} but picks nothing", cpu.get_pixel(px[0], px[1])))
                }
                Ok(_) => {}
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
