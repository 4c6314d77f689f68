//! `volgraph::fuzzing::param_value` under libFuzzer, editing the committed graphs.
#![no_main]

const BASES: &[(&str, &str)] = &[
    ("avm_case.toml", include_str!("../../graphs/avm_case.toml")),
    ("bench_4vol.toml", include_str!("../../graphs/bench_4vol.toml")),
    ("clipped_skull_peeling.toml", include_str!("../../graphs/clipped_skull_peeling.toml")),
    ("curvilinear_crop.toml", include_str!("../../graphs/curvilinear_crop.toml")),
    ("cvr_mr.toml", include_str!("../../graphs/cvr_mr.toml")),
    ("demo.toml", include_str!("../../graphs/demo.toml")),
    ("dsa_over_mr.toml", include_str!("../../graphs/dsa_over_mr.toml")),
    ("idvr_cutaway.toml", include_str!("../../graphs/idvr_cutaway.toml")),
    ("lens.toml", include_str!("../../graphs/lens.toml")),
    ("manssour_cutting.toml", include_str!("../../graphs/manssour_cutting.toml")),
    ("manssour_sphere_cube.toml", include_str!("../../graphs/manssour_sphere_cube.toml")),
    ("opacity_peeling.toml", include_str!("../../graphs/opacity_peeling.toml")),
    ("overview_section.toml", include_str!("../../graphs/overview_section.toml")),
    ("pet_on_mr.toml", include_str!("../../graphs/pet_on_mr.toml")),
    ("probe.toml", include_str!("../../graphs/probe.toml")),
    ("segmented_multivolume.toml", include_str!("../../graphs/segmented_multivolume.toml")),
    ("skull_mask_view_independent.toml", include_str!("../../graphs/skull_mask_view_independent.toml")),
    ("skull_peeling.toml", include_str!("../../graphs/skull_peeling.toml")),
    ("skull_peeling_ct.toml", include_str!("../../graphs/skull_peeling_ct.toml")),
    ("smooth_boundaries.toml", include_str!("../../graphs/smooth_boundaries.toml")),
    ("time_series.toml", include_str!("../../graphs/time_series.toml")),
];

libfuzzer_sys::fuzz_target!(init: volgraph::fuzzing::init(), |data: &[u8]| {
    volgraph::fuzzing::param_value(BASES, data);
});
