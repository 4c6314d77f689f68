//! The coverage-guided fuzz targets (`fuzz/`, run by `fuzz/run.sh` on the
//! nightly toolchain) seen from the stable test suite:
//!
//! - every input a fuzz run found and that was fixed is kept under
//!   `fuzz/regressions/TARGET/` and replayed here through the same entry
//!   point of [`volgraph::fuzzing`] the fuzzer ran (a panic there fails);
//! - the entry points reach the end of their pipelines on the committed
//!   files (a harness that refused everything would fuzz nothing);
//! - the committed dictionaries name every built-in kind, parameter and
//!   manifest key (`VOLGRAPH_BLESS=1` rewrites them).

use crate::common::{registry, root};
use std::path::{Path, PathBuf};
use volgraph::fuzzing::{self, FILE_SEPARATOR, Outcome, VolumeFormat};

fn replay(target: &str, data: &[u8]) -> Outcome {
    match target {
        "graph" => fuzzing::graph(data),
        "case_roundtrip" => fuzzing::case_roundtrip(data),
        "param_value" => fuzzing::param_value(&bases(), data),
        "node_folder" => fuzzing::node_folder(data),
        "nifti" => fuzzing::volume(VolumeFormat::Nifti, data),
        "nrrd" => fuzzing::volume(VolumeFormat::Nrrd, data),
        "dicom" => fuzzing::volume(VolumeFormat::Dicom, data),
        _ => panic!("fuzz/regressions/{target}: no such fuzz target"),
    }
}

/// The base graphs of `param_value`, as its fuzz target embeds them: every
/// `graphs/*.toml`, by file name.
fn bases() -> Vec<(&'static str, &'static str)> {
    let mut files: Vec<_> = std::fs::read_dir(root().join("graphs")).unwrap().map(|e| e.unwrap().path()).collect();
    files.retain(|p| p.extension().is_some_and(|e| e == "toml"));
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let name: &'static str = Box::leak(p.file_name().unwrap().to_string_lossy().into_owned().into_boxed_str());
            let text: &'static str = Box::leak(std::fs::read_to_string(&p).unwrap().into_boxed_str());
            (name, text)
        })
        .collect()
}

#[test]
fn every_kept_fuzz_finding_replays_without_a_crash() {
    let dir = root().join("fuzz/regressions");
    let mut replayed = 0;
    for target in std::fs::read_dir(&dir).unwrap() {
        let target = target.unwrap().path();
        let name = target.file_name().unwrap().to_string_lossy().into_owned();
        let mut inputs: Vec<_> = std::fs::read_dir(&target).unwrap().map(|e| e.unwrap().path()).collect();
        inputs.sort();
        for input in inputs {
            let data = std::fs::read(&input).unwrap();
            let outcome = std::panic::catch_unwind(|| replay(&name, &data));
            assert!(outcome.is_ok(), "{} crashes its fuzz target again", input.display());
            replayed += 1;
        }
    }
    assert!(replayed > 0, "no findings under {}", dir.display());
}

#[test]
fn the_fuzz_entry_points_reach_the_end_on_committed_files() {
    let mut graphs: Vec<_> = std::fs::read_dir(root().join("graphs")).unwrap().map(|e| e.unwrap().path()).collect();
    graphs.sort();
    for g in &graphs {
        let text = std::fs::read(g).unwrap();
        assert_eq!(fuzzing::graph(&text), Outcome::Accepted, "{} does not compile through the graph target", g.display());
        assert_eq!(fuzzing::case_roundtrip(&text), Outcome::Accepted, "{}", g.display());
    }
    // A broken graph is refused, not accepted.
    let broken = std::fs::read(root().join("tests/in/broken/cycle.toml")).unwrap();
    assert_eq!(fuzzing::graph(&broken), Outcome::Refused);
    assert_eq!(fuzzing::graph(&[0xff, 0xfe]), Outcome::Unreadable);

    // param_value: the demo's first table's centre set to a number compiles;
    // set to a string, it is refused.
    let b = bases();
    let demo = b.iter().position(|(n, _)| *n == "demo.toml").unwrap() as u8;
    let mut accepted = 0;
    for t in 0..64u8 {
        let mut input = vec![demo, 0, t];
        input.extend_from_slice(b"0.5");
        accepted += (fuzzing::param_value(&b, &input) == Outcome::Accepted) as u32;
    }
    assert!(accepted > 0, "no parameter of the demo takes 0.5");
    let mut input = vec![demo, 0, 0];
    input.extend_from_slice(b"[[[");
    assert_eq!(fuzzing::param_value(&b, &input), Outcome::Refused);

    // node_folder: a built-in kind under a new name loads; a body that is
    // not WGSL is refused.
    let manifest = std::fs::read_to_string(root().join("nodes/classify/lut1d.toml")).unwrap();
    let manifest = manifest
        .replace("kind = \"classify.lut1d\"", "kind = \"classify.fuzzed\"")
        .replace("body = \"lut1d.wgsl\"", "body = \"body.wgsl\"");
    let body = std::fs::read(root().join("nodes/classify/lut1d.wgsl")).unwrap();
    let joined = |body: &[u8]| [&[0u8][..], manifest.as_bytes(), FILE_SEPARATOR, body].concat();
    assert_eq!(fuzzing::node_folder(&joined(&body)), Outcome::Accepted);
    assert_eq!(fuzzing::node_folder(&joined(b"fn nope(")), Outcome::Refused);

    // Volumes: committed files load; their truncations are refused.
    for (format, file) in [
        (VolumeFormat::Nifti, "data/nibabel/anatomical.nii"),
        (VolumeFormat::Nifti, "data/phantoms/deep_voi.nii.gz"),
        (VolumeFormat::Nrrd, "data/nrrd/small.nrrd"),
    ] {
        let data = std::fs::read(root().join(file)).unwrap();
        assert_eq!(fuzzing::volume(format, &data), Outcome::Accepted, "{file}");
        assert_eq!(fuzzing::volume(format, &data[..data.len() / 2]), Outcome::Refused, "half of {file}");
    }
    let detached =
        [std::fs::read(root().join("data/nrrd/detached.nhdr")).unwrap(), std::fs::read(root().join("data/nrrd/detached.raw")).unwrap()]
            .join(FILE_SEPARATOR);
    assert_eq!(fuzzing::volume(VolumeFormat::Nrrd, &detached), Outcome::Accepted);
    let mut slices: Vec<_> = std::fs::read_dir(root().join("data/dicom/ct2")).unwrap().map(|e| e.unwrap().path()).collect();
    slices.sort();
    let series = |files: &[PathBuf]| files.iter().map(|p| std::fs::read(p).unwrap()).collect::<Vec<_>>().join(FILE_SEPARATOR);
    // Slices 2 and 3 of the committed series are neighbours; all four leave a gap.
    assert_eq!(fuzzing::volume(VolumeFormat::Dicom, &series(&slices[1..3])), Outcome::Accepted);
    assert_eq!(fuzzing::volume(VolumeFormat::Dicom, &series(&slices)), Outcome::Refused);
    assert_eq!(fuzzing::volume(VolumeFormat::Dicom, &series(&slices[1..3])[..100]), Outcome::Refused);
}

fn compare_or_bless(path: &Path, generated: &str) {
    if std::env::var_os("VOLGRAPH_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, generated).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} is not what the registry gives; regenerate it with VOLGRAPH_BLESS=1 cargo test --test integration fuzz_regressions",
        path.display()
    );
}

#[test]
fn the_fuzz_dictionaries_name_every_builtin_kind_and_key() {
    let reg = registry();
    let graph = fuzzing::graph_dictionary(&reg);
    let node = fuzzing::node_dictionary(&reg);
    for k in reg.kinds() {
        assert!(graph.contains(&format!("\"{}\"", k.name)), "graph dictionary lacks {}", k.name);
        assert!(node.contains(&format!("\"{}\"", k.name)), "node dictionary lacks {}", k.name);
    }
    for key in ["stage", "body", "range", "default", "empty_space"] {
        assert!(node.contains(&format!("\"{key}\"")), "node dictionary lacks {key}");
    }
    compare_or_bless(&root().join("fuzz/dict/graph.dict"), &graph);
    compare_or_bless(&root().join("fuzz/dict/node.dict"), &node);
}
