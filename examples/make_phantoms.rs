//! Writes the synthetic volumes under `data/phantoms/` that the issue-4
//! graphs use (run from the repository root: `cargo run --release --example
//! make_phantoms`). Deterministic: the same files every run.
//!
//! - `brain_mask.nii.gz`: grey + white matter probability > 0.5, MNI 1 mm grid.
//! - `arteries.nii.gz`, `veins.nii.gz`: arterial and venous stand-ins (no
//!   angiography ships with the sample data): tubes along the main cerebral
//!   arteries and dural sinuses in MNI space, with an AVM nidus in the right
//!   parietal lobe fed by the right MCA and drained to the sagittal sinus.
//! - `head_ct.nii.gz`, `head_mr.nii.gz`, `head_vessels.nii.gz`: a synthetic head as a registered CT (HU) and MR pair, 2 mm grid, with skull-base pieces, and two vessels, for skull peeling.
//! - `deep_voi.nii.gz`: an ellipsoid label around the left thalamus (the IDVR cutaway's VOI), 2 mm grid.
//! - `pet.nii.gz`: a PET stand-in on a 2 mm grid: smoothed grey matter uptake,
//!   a hypometabolic left temporal lobe and a hot right frontal lesion.
//! - `mni_objects.nii.gz`: an object-ID map on the MNI grid (uint16): grey and white matter, a deep lesion, the arteries as a voxel mask, a depth electrode with label 40000.
//! - `manssour_sphere.nii.gz`, `manssour_cube.nii.gz`: the two 100³ volumes of
//!   Manssour et al. §3.
use glam::DVec3;
use std::path::Path;
use volgraph::phantom::{self, Phantom};

fn mirror(pts: &[[f64; 3]]) -> Vec<[f64; 3]> {
    pts.iter().map(|p| [-p[0], p[1], p[2]]).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = Path::new("data/phantoms");
    std::fs::create_dir_all(out)?;
    let gm = volgraph::volume::load(Path::new("data/mni_icbm152_gm.nii.gz"))?;
    let wm = volgraph::volume::load(Path::new("data/mni_icbm152_wm.nii.gz"))?;
    // Brain mask on the MNI grid.
    let mut mask = Phantom { dims: gm.dims, affine: gm.affine, values: vec![0.0; gm.voxel_count()] };
    let (g, w) = (gm.frame_f32(0), wm.frame_f32(0));
    for i in 0..mask.values.len() {
        mask.values[i] = if g[i] + w[i] > 127.5 { 1.0 } else { 0.0 };
    }
    mask.write_nifti_u8_gz(&out.join("brain_mask.nii.gz"))?;

    // Vessels on a 1 mm grid around the brain.
    let grid = Phantom::new([151, 186, 136], [1.0; 3], [-75.0, -110.0, -50.0]);
    let ica_r: &[[f64; 3]] = &[[20.0, 0.0, -48.0], [17.0, 3.0, -25.0], [15.0, 5.0, -12.0]];
    let aca_r: &[[f64; 3]] =
        &[[15.0, 5.0, -12.0], [5.0, 15.0, -8.0], [4.0, 32.0, 8.0], [4.0, 25.0, 45.0], [4.0, -10.0, 62.0], [4.0, -40.0, 60.0]];
    let mca_r: &[[f64; 3]] = &[[15.0, 5.0, -12.0], [40.0, 5.0, -5.0], [50.0, -10.0, 10.0], [55.0, -30.0, 30.0]];
    let mca_r2: &[[f64; 3]] = &[[50.0, -10.0, 10.0], [50.0, 12.0, 30.0]];
    let basilar: &[[f64; 3]] = &[[0.0, -10.0, -48.0], [0.0, -14.0, -16.0]];
    let pca_r: &[[f64; 3]] = &[[0.0, -14.0, -16.0], [10.0, -20.0, -12.0], [25.0, -60.0, 0.0], [15.0, -90.0, 5.0]];
    let com_r: &[[f64; 3]] = &[[15.0, 5.0, -12.0], [10.0, -20.0, -12.0]];
    // The AVM: a feeder from the right MCA into a tangle around (38, -25, 28).
    let nidus_c = DVec3::new(38.0, -25.0, 28.0);
    let feeder: &[[f64; 3]] = &[[55.0, -30.0, 30.0], [45.0, -27.0, 29.0]];
    let mut nidus: Vec<Vec<[f64; 3]>> = Vec::new();
    for loop_i in 0..7 {
        let a = loop_i as f64 * 0.9;
        let axis = DVec3::new(a.cos(), a.sin(), (a * 1.7).cos()).normalize();
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        let r = 4.0 + (loop_i % 3) as f64 * 1.5;
        nidus.push(
            (0..=12)
                .map(|k| {
                    (nidus_c
                        + r * ((k as f64 * std::f64::consts::FRAC_PI_6).cos() * u + (k as f64 * std::f64::consts::FRAC_PI_6).sin() * v))
                        .to_array()
                })
                .collect(),
        );
    }
    let (ica_l, aca_l, mca_l, mca_l2, pca_l, com_l) =
        (mirror(ica_r), mirror(aca_r), mirror(mca_r), mirror(mca_r2), mirror(pca_r), mirror(com_r));
    let mut arteries: Vec<(&[[f64; 3]], f64)> = vec![
        (ica_r, 2.5),
        (&ica_l, 2.5),
        (aca_r, 1.5),
        (&aca_l, 1.5),
        (mca_r, 2.0),
        (&mca_l, 2.0),
        (mca_r2, 1.5),
        (&mca_l2, 1.5),
        (basilar, 2.0),
        (pca_r, 1.5),
        (&pca_l, 1.5),
        (com_r, 1.0),
        (&com_l, 1.0),
        (feeder, 1.5),
    ];
    for n in &nidus {
        arteries.push((n, 0.9));
    }
    let artery_tubes = phantom::tubes(&grid, &arteries);
    artery_tubes.write_nifti_u8_gz(&out.join("arteries.nii.gz"))?;
    let sss: &[[f64; 3]] =
        &[[0.0, 62.0, 35.0], [0.0, 35.0, 68.0], [0.0, -20.0, 78.0], [0.0, -70.0, 60.0], [0.0, -100.0, 22.0], [0.0, -104.0, 5.0]];
    let straight: &[[f64; 3]] = &[[0.0, -104.0, 5.0], [0.0, -55.0, 18.0], [0.0, -35.0, 12.0]];
    let transverse_r: &[[f64; 3]] = &[[0.0, -104.0, 5.0], [45.0, -85.0, 0.0], [55.0, -50.0, -20.0], [50.0, -35.0, -48.0]];
    let transverse_l = mirror(transverse_r);
    let drain: &[[f64; 3]] = &[[38.0, -25.0, 33.0], [22.0, -24.0, 62.0], [0.0, -20.0, 78.0]];
    let veins: Vec<(&[[f64; 3]], f64)> = vec![(sss, 3.5), (straight, 2.5), (transverse_r, 3.0), (&transverse_l, 3.0), (drain, 1.8)];
    phantom::tubes(&grid, &veins).write_nifti_u8_gz(&out.join("veins.nii.gz"))?;

    // PET on a 2 mm grid: grey matter sampled at the voxel, averaged over a 3 × 3 × 3 neighbourhood.
    let mut pet = Phantom::new([76, 94, 70], [2.0; 3], [-75.0, -111.0, -50.0]);
    let to_gm = gm.world_to_voxel();
    pet.fill(|wpos, _| {
        let mut sum = 0.0;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let p = wpos + DVec3::new(dx as f64, dy as f64, dz as f64) * 2.0;
                    let v = to_gm * p.extend(1.0);
                    let (i, j, k) = (v.x.round(), v.y.round(), v.z.round());
                    if i >= 0.0
                        && j >= 0.0
                        && k >= 0.0
                        && (i as usize) < gm.dims[0]
                        && (j as usize) < gm.dims[1]
                        && (k as usize) < gm.dims[2]
                    {
                        sum += gm.value(i as usize, j as usize, k as usize, 0) as f64 / 255.0;
                    }
                }
            }
        }
        let mut uptake = sum / 27.0 * 6.0;
        let temporal = (wpos - DVec3::new(-45.0, -20.0, -15.0)).length();
        if temporal < 25.0 {
            uptake *= 0.35 + 0.65 * (temporal / 25.0).powi(2);
        }
        let lesion = (wpos - DVec3::new(30.0, 40.0, 20.0)).length();
        uptake += 9.0 * (-(lesion * lesion) / (2.0 * 36.0)).exp();
        uptake as f32
    });
    pet.write_nifti_u8_gz(&out.join("pet.nii.gz"))?;

    // A deep volume of interest for the IDVR cutaway: an ellipsoid label
    // (value 1) around the left thalamus, on the same 2 mm grid.
    let mut voi = Phantom::new([76, 94, 70], [2.0; 3], [-75.0, -111.0, -50.0]);
    voi.fill(|wpos, _| {
        let q = (wpos - DVec3::new(-12.0, -18.0, 6.0)) / DVec3::new(9.0, 15.0, 9.0);
        if q.length() <= 1.0 { 1.0 } else { 0.0 }
    });
    voi.write_nifti_u8_gz(&out.join("deep_voi.nii.gz"))?;

    // A registered CT (Hounsfield units, float) and MR of one synthetic head
    // for skull peeling, 2 mm voxels, with the skull-base pieces (T2 case);
    // and vessels on the same grid, to intermix with the peeled MR.
    let (ct, mr) = volgraph::phantom::head(96, 2.0, volgraph::phantom::HeadFeatures { skull_base: true, ..Default::default() });
    ct.write_nifti_gz(&out.join("head_ct.nii.gz"))?;
    mr.write_nifti_u8_gz(&out.join("head_mr.nii.gz"))?;
    let head_vessels = phantom::tubes(
        &ct,
        &[
            (&[[-30.0, -40.0, -30.0], [-20.0, 0.0, 0.0], [-25.0, 30.0, 25.0]], 2.5),
            (&[[20.0, -35.0, -20.0], [25.0, 5.0, 10.0], [10.0, 35.0, 30.0]], 2.0),
        ],
    );
    head_vessels.write_nifti_u8_gz(&out.join("head_vessels.nii.gz"))?;

    // An object-ID (label) map on the MNI grid for segmented multi-volume
    // rendering (Beyer §5.4): 1 grey matter, 2 white matter (probability sum
    // > 0.5, the larger wins), 3 a deep lesion (sphere r 9 mm in the right
    // basal ganglia), 4 arteries (the artery phantom > 0.5, a voxel staircase
    // of its smooth tubes), 40000 a depth electrode (a label ≥ 256, as in
    // AAL-style atlases) from the right temporal skin to the lesion; 0 elsewhere. uint16.
    let mut labels = Phantom { dims: gm.dims, affine: gm.affine, values: vec![0.0; gm.voxel_count()] };
    let to_artery = grid.affine.inverse();
    let electrode = (DVec3::new(68.0, -12.0, 16.0), DVec3::new(31.0, -6.0, 9.0));
    labels.fill(|wpos, [i, j, k]| {
        let ix = i + gm.dims[0] * (j + gm.dims[1] * k);
        let a = (to_artery * wpos.extend(1.0)).truncate().round();
        let artery = a.cmpge(DVec3::ZERO).all()
            && a.cmplt(DVec3::new(grid.dims[0] as f64, grid.dims[1] as f64, grid.dims[2] as f64)).all()
            && artery_tubes.values[artery_tubes.index(a.x as usize, a.y as usize, a.z as usize)] > 0.5;
        if phantom::segment_distance(wpos, electrode.0, electrode.1) < 1.5 {
            40000.0
        } else if artery {
            4.0
        } else if (wpos - DVec3::new(24.0, -4.0, 8.0)).length() < 9.0 {
            3.0
        } else if g[ix] + w[ix] > 127.5 {
            if g[ix] >= w[ix] { 1.0 } else { 2.0 }
        } else {
            0.0
        }
    });
    labels.write_nifti_u16_gz(&out.join("mni_objects.nii.gz"))?;

    phantom::layered_sphere(100).write_nifti_u8_gz(&out.join("manssour_sphere.nii.gz"))?;
    phantom::layered_cube(100).write_nifti_u8_gz(&out.join("manssour_cube.nii.gz"))?;
    println!("wrote data/phantoms/*.nii.gz");
    Ok(())
}
