//! volgraph's integration tests, as one test binary: each module is one area
//! (compiler snapshots, GPU images against the CPU reference, viewer, CLI…).
//! One binary instead of one per file links wgpu, naga and egui once, which
//! keeps CI's build time and disk use down. The loader tests
//! (`tests/volume_io.rs`) stay a binary of their own: they install a counting
//! global allocator.

mod common;

mod architecture;

mod autotf;
mod avm_nodes;
mod batch;
mod bench_against;
mod camera;
mod cli;
mod clipped_peeling;
mod compile;
mod crop;
mod cutting;
mod faults;
mod fuzz;
mod fuzz_regressions;
mod graphs_render;
mod ground_truth;
mod limits;
mod nodes;
mod objects;
mod peeling;
mod pick;
mod render_gpu;
mod skipping;
mod skull_mask;
mod time_series;
mod viewer;
mod viewer_cli;
