//! The entry points of the coverage-guided fuzz targets in `fuzz/` and of
//! their regression tests (`tests/integration/fuzz_regressions.rs`), in one
//! place so that a crash found by libFuzzer replays under `cargo test` through
//! exactly the code the fuzzer ran.
//!
//! Each entry takes the fuzzer's bytes and returns an [`Outcome`] (how far
//! the input got, for the targets' statistics). A broken promise — a panic
//! anywhere below, a diagnostic that names another file, a shader naga
//! refuses for a graph `check` accepted, a save that does not load back as
//! the same graph — panics here, which is what libFuzzer reports as a crash.
//! Hangs and allocations are bounded by libFuzzer's `-timeout` and
//! `-rss_limit_mb` (see `fuzz/run.sh`).
//!
//! The volume targets write their bytes to files in a private temporary
//! folder (the loaders read paths, as the CLI does), cleared on every call.

use crate::check::{self, Options};
use crate::compile;
use crate::diag::{Code, Diagnostics};
use crate::graph::{apply_sets, file as graph_file};
use crate::registry::Registry;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::LazyLock;

/// How far an input got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Outcome {
    /// Refused before parsing (not UTF-8, too short to select anything).
    Unreadable,
    /// Refused with diagnostics or a typed error.
    Refused,
    /// Accepted by every stage the target runs.
    Accepted,
}

/// Separates the files of one input for the targets that read several files
/// (a detached NRRD header and its data, the slices of a DICOM series, a
/// node manifest and its body). Seed corpora are built with it (`fuzz/run.sh seed`).
pub const FILE_SEPARATOR: &[u8] = b"\n--volgraph-fuzz-file--\n";

/// Splits an input at [`FILE_SEPARATOR`].
pub fn split_files(data: &[u8]) -> Vec<&[u8]> {
    let mut parts = Vec::new();
    let mut rest = data;
    while let Some(at) = rest.windows(FILE_SEPARATOR.len()).position(|w| w == FILE_SEPARATOR) {
        parts.push(&rest[..at]);
        rest = &rest[at + FILE_SEPARATOR.len()..];
    }
    parts.push(rest);
    parts
}

static REGISTRY: LazyLock<Registry> =
    LazyLock::new(|| Registry::builtin().unwrap_or_else(|d| panic!("the built-in registry must load:\n{}", d.render(&[]))));

/// Loads what every input shares (the built-in registry, its bodies checked
/// by naga) before the first input, so that libFuzzer's per-input timeout
/// measures the input alone.
pub fn init() {
    LazyLock::force(&REGISTRY);
}

/// Where fuzzed graphs claim to live (only for diagnostics: the targets run
/// `check` and `compile` without data).
fn graph_path() -> PathBuf {
    PathBuf::from("fuzz/graph.toml")
}

fn no_data() -> Options {
    Options { no_data: true, ..Options::default() }
}

/// Every diagnostic names `file`, has a message, and none says the compiler
/// produced a shader naga refuses: with built-in kinds only, a graph that
/// passed `check` must give valid WGSL.
fn assert_diagnostics_sound(d: &Diagnostics, file: &Path, text: &str) {
    assert!(!d.is_empty(), "an error with no diagnostics");
    let shown = d.render(&[(file.to_path_buf(), text.to_string())]);
    for x in d.iter() {
        assert_eq!(x.file, file, "diagnostic {x} names another file");
        assert!(!x.message.is_empty(), "diagnostic {:?} has no message", x.code);
        assert!(
            !matches!(x.code, Code::ShaderRejected | Code::LayoutMismatch),
            "the compiler emitted a shader naga refuses for an accepted graph:\n{shown}\n{text}"
        );
        assert!(shown.contains(x.code.as_str()), "rendering lost {}:\n{shown}", x.code);
    }
}

/// Graph file text → `check` → `compile` (no data), then the compiled graph
/// saved and loaded again compiles to the same WGSL.
pub fn graph(data: &[u8]) -> Outcome {
    let path = graph_path();
    match parse_graph(&path, data) {
        Ok((g, text)) => compile_graph(&g, &path, text),
        Err(refused) => refused,
    }
}

/// `data` as graph-file text at `path`, or how far it got (a refusal's
/// diagnostics checked on the way).
fn parse_graph<'a>(path: &Path, data: &'a [u8]) -> Result<(crate::graph::SceneGraph, &'a str), Outcome> {
    let text = std::str::from_utf8(data).map_err(|_| Outcome::Unreadable)?;
    match graph_file::parse(path, text) {
        Ok(g) => Ok((g, text)),
        Err(d) => {
            assert_diagnostics_sound(&d, path, text);
            Err(Outcome::Refused)
        }
    }
}

fn compile_graph(g: &crate::graph::SceneGraph, path: &Path, text: &str) -> Outcome {
    let reg = &*REGISTRY;
    if let Err(d) = check::check_with(g, reg, &no_data()) {
        assert_diagnostics_sound(&d, path, text);
        return Outcome::Refused;
    }
    match compile::compile_with(g, reg, &no_data()) {
        Ok(c) => {
            let saved = graph_file::to_string(g);
            let again = graph_file::parse(path, &saved)
                .unwrap_or_else(|d| panic!("a compiled graph's save does not load:\n{}\n{saved}", d.render(&[])));
            let c2 = compile::compile_with(&again, reg, &no_data())
                .unwrap_or_else(|d| panic!("a compiled graph's save does not compile:\n{}\n{saved}", d.render(&[])));
            assert_eq!(c.wgsl, c2.wgsl, "save → load changed the WGSL of\n{saved}");
            Outcome::Accepted
        }
        Err(d) => {
            assert_diagnostics_sound(&d, path, text);
            Outcome::Refused
        }
    }
}

/// The viewer's case files (graph files it opens and saves): whatever
/// parses cleanly is saved, the save loads as an equal graph, and saving
/// that again gives the same text; a case loaded with problems the model
/// cannot hold is refused by `save` — a save never loses or changes what
/// was loaded.
pub fn case_roundtrip(data: &[u8]) -> Outcome {
    let path = graph_path();
    let (g, text) = match parse_graph(&path, data) {
        Ok(parsed) => parsed,
        Err(refused) => return refused,
    };
    if !g.build_problems.is_empty() {
        // What the model could not hold would be lost: the save refuses.
        let target = scratch_dir().join("case.toml");
        assert!(graph_file::save(&g, &target).is_err(), "a case loaded with problems was saved (losing them) from:\n{text}");
        assert!(!target.exists(), "a refused save wrote {}", target.display());
        return Outcome::Refused;
    }
    let saved = graph_file::to_string(&g);
    let again = graph_file::parse(&path, &saved)
        .unwrap_or_else(|d| panic!("a save does not load:\n{}\nsaved:\n{saved}\nfrom:\n{text}", d.render(&[])));
    assert!(again == g, "save → load changed the graph\nsaved:\n{saved}\nfrom:\n{text}");
    assert_eq!(graph_file::to_string(&again), saved, "saving a loaded save changed its text");
    Outcome::Accepted
}

/// One parameter (or scene/camera setting) of a base graph set to fuzzed
/// TOML value text, as `--set` and the viewer's editors set it, then `check`
/// and `compile`. The input is `selector byte, value text`; `bases` are the
/// graph files to edit (the fuzz target embeds the committed `graphs/`).
pub fn param_value(bases: &[(&str, &str)], data: &[u8]) -> Outcome {
    let [a, b, c, rest @ ..] = data else { return Outcome::Unreadable };
    let Ok(value) = std::str::from_utf8(rest) else { return Outcome::Unreadable };
    if bases.is_empty() {
        return Outcome::Unreadable;
    }
    let (name, base) = bases[*a as usize % bases.len()];
    let path = PathBuf::from("fuzz").join(name);
    let mut g = graph_file::parse(&path, base).unwrap_or_else(|d| panic!("base graph {name} must parse:\n{}", d.render(&[])));
    // Every (node, parameter of its kind) pair and every setting is a target.
    let mut targets: Vec<String> = Vec::new();
    for n in g.nodes() {
        if let Some(kind) = REGISTRY.kind(&n.kind) {
            targets.extend(kind.params.iter().map(|p| format!("{}.{}", n.id, p.name)));
        }
    }
    targets.extend(SETTINGS.iter().map(|s| s.to_string()));
    let target = &targets[(*b as usize * 256 + *c as usize) % targets.len()];
    if apply_sets(&mut g, &[format!("{target}={value}")]).is_err() {
        return Outcome::Refused;
    }
    compile_graph(&g, &path, base)
}

/// The scene and camera settings `--set` accepts.
const SETTINGS: &[&str] = &[
    "scene.size",
    "scene.background",
    "scene.step",
    "scene.step_unit",
    "scene.opacity_unit",
    "scene.light",
    "scene.jitter",
    "scene.skip",
    "scene.stereo",
    "scene.eye_separation",
    "scene.convergence",
    "camera.projection",
    "camera.eye",
    "camera.target",
    "camera.up",
    "camera.fov_y",
    "camera.ortho_height",
    "camera.ortho_width",
    "camera.near",
    "camera.shift",
    "camera.navigation",
    "camera.fly_speed",
];

/// A node folder given in memory: the input's first byte picks what the
/// files are (a node kind with its body, a modality preset, a colour map),
/// the rest is split at [`FILE_SEPARATOR`] into the manifest and the body.
/// They are added to the built-in registry (the body parsed and checked by
/// naga against its stage's contract); every diagnostic must name one of
/// the two files.
pub fn node_folder(data: &[u8]) -> Outcome {
    let [sel, rest @ ..] = data else { return Outcome::Unreadable };
    let section = ["classify", "modalities", "colormaps"][*sel as usize % 3];
    let parts = split_files(rest);
    let Ok(manifest) = std::str::from_utf8(parts[0]) else { return Outcome::Unreadable };
    let body = parts.get(1).map(|b| String::from_utf8_lossy(b).into_owned()).unwrap_or_default();
    let dir = PathBuf::from("fuzz/nodes").join(section);
    let manifest_path = dir.join("fuzzed.toml");
    let body_path = dir.join("body.wgsl");
    let files = vec![(manifest_path.clone(), manifest.to_string()), (body_path.clone(), body)];
    let mut reg = REGISTRY.clone();
    match reg.add_files(&files) {
        Ok(()) => Outcome::Accepted,
        Err(d) => {
            assert!(!d.is_empty(), "an error with no diagnostics");
            for x in d.iter() {
                assert!(x.file == manifest_path || x.file == body_path, "diagnostic {x} names a file it was not given");
                assert!(!x.message.is_empty(), "diagnostic {:?} has no message", x.code);
            }
            Outcome::Refused
        }
    }
}

/// Which loader a volume target feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VolumeFormat {
    /// `.nii` (gzip is sniffed from the bytes, so `.nii.gz` content works too);
    /// with two files, a `.hdr`/`.img` pair.
    Nifti,
    /// `.nrrd`; with two files, a detached `.nhdr` and `detached.raw` (the
    /// name the committed sample's header gives).
    Nrrd,
    /// Each file one slice `sN.dcm` of a series folder.
    Dicom,
}

/// Volume file bytes → [`crate::volume::load`]: a volume or a typed error
/// whose message names the file or folder, never a panic; a loaded volume's
/// voxel count matches its shape.
pub fn volume(format: VolumeFormat, data: &[u8]) -> Outcome {
    let dir = scratch_dir();
    let parts = split_files(data);
    let names: Vec<String> = match format {
        VolumeFormat::Nifti if parts.len() >= 2 => vec!["v.hdr".into(), "v.img".into()],
        VolumeFormat::Nifti => vec!["v.nii".into()],
        VolumeFormat::Nrrd if parts.len() >= 2 => vec!["v.nhdr".into(), "detached.raw".into()],
        VolumeFormat::Nrrd => vec!["v.nrrd".into()],
        VolumeFormat::Dicom => (0..parts.len().min(16)).map(|i| format!("s{i:02}.dcm")).collect(),
    };
    for (name, bytes) in names.iter().zip(&parts) {
        std::fs::write(dir.join(name), bytes).unwrap_or_else(|e| panic!("cannot write the fuzz input to {}: {e}", dir.display()));
    }
    let target = if format == VolumeFormat::Dicom { dir.clone() } else { dir.join(&names[0]) };
    match crate::volume::load(&target) {
        Ok(v) => {
            let dims = v.dims;
            let expect = dims.iter().product::<usize>() * v.frames;
            assert_eq!(v.voxels.len(), expect, "{}: {} voxels for shape {dims:?} × {}", target.display(), v.voxels.len(), v.frames);
            Outcome::Accepted
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with(&dir.display().to_string()), "error does not name the file or folder: {msg}");
            Outcome::Refused
        }
    }
}

/// A folder of this process's own under the system's temporary folder
/// (tmpfs where there is one), emptied on every call.
fn scratch_dir() -> PathBuf {
    static DIR: LazyLock<PathBuf> = LazyLock::new(|| {
        let base = if Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
        base.join(format!("volgraph-fuzz-{}", std::process::id()))
    });
    let dir = &*DIR;
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir.clone()
}

/// The libFuzzer dictionary of the graph targets (`fuzz/dict/graph.dict`):
/// the graph file's own keys and settings, and every built-in kind, parameter,
/// enum choice, port, preset and colour-map name, sorted. A test holds the
/// committed file equal to this, so a new kind reaches the fuzzer.
pub fn graph_dictionary(reg: &Registry) -> String {
    let mut words: BTreeSet<String> = [
        "[scene]",
        "[camera]",
        "[[node]]",
        "[node.params]",
        "[node.inputs]",
        "id",
        "kind",
        "label",
        "inputs",
        "params",
        "${",
        "}",
        "true",
        "false",
        "nan",
        "inf",
        "\"\"\"",
        "'''",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for s in SETTINGS {
        let (table, key) = s.split_once('.').unwrap_or(("", s));
        words.insert(table.to_string());
        words.insert(key.to_string());
    }
    for k in reg.kinds() {
        words.insert(k.name.clone());
        for p in &k.params {
            words.insert(p.name.clone());
            if let crate::registry::ParamType::Enum(choices) = &p.ty {
                words.extend(choices.iter().cloned());
            }
        }
        words.extend(k.inputs.iter().map(|i| i.name.clone()));
    }
    words.extend(reg.presets().map(|p| p.name.clone()));
    words.extend(reg.colormaps().map(|c| c.name.clone()));
    dictionary_text("graph files", &words)
}

/// The dictionary of the `node_folder` target (`fuzz/dict/node.dict`):
/// every key and short string the built-in manifests, presets and colour
/// maps use, the kind names, and the function names bodies define or call
/// (naga checks a body against its stage's entry point and the prelude, so
/// the fuzzer needs their spelling).
pub fn node_dictionary(reg: &Registry) -> String {
    let mut words = BTreeSet::new();
    for (path, text) in crate::registry::BUILTIN_FILES {
        if path.ends_with(".toml") {
            if let Ok(t) = text.parse::<toml::Table>() {
                collect_keys(&t, &mut words);
            }
        } else {
            for w in text.split("fn ").skip(1) {
                let name: String = w.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
                if !name.is_empty() {
                    words.insert(name);
                }
            }
        }
    }
    words.extend(reg.kinds().map(|k| k.name.clone()));
    words.extend(["fn ", "->", "vec4f", "vec3f", "f32", "u32", "let ", "var ", "return ", "{", "}"].iter().map(|s| s.to_string()));
    dictionary_text("node manifests and bodies", &words)
}

fn collect_keys(t: &toml::Table, out: &mut BTreeSet<String>) {
    for (k, v) in t {
        out.insert(k.clone());
        match v {
            toml::Value::Table(inner) => collect_keys(inner, out),
            toml::Value::Array(items) => {
                for item in items {
                    if let toml::Value::Table(inner) = item {
                        collect_keys(inner, out);
                    }
                }
            }
            toml::Value::String(s) if s.len() <= 32 && !s.contains(' ') => {
                out.insert(s.clone());
            }
            _ => {}
        }
    }
}

/// libFuzzer's dictionary syntax: one quoted entry per line, `\` and `"`
/// escaped, bytes outside printable ASCII as `\xNN`.
fn dictionary_text(what: &str, words: &BTreeSet<String>) -> String {
    let mut s = format!("# libFuzzer dictionary of {what}. Regenerate: VOLGRAPH_BLESS=1 cargo test --test integration fuzz_regressions\n");
    // libFuzzer refuses empty entries.
    for w in words.iter().filter(|w| !w.is_empty()) {
        s.push('"');
        for b in w.bytes() {
            match b {
                b'"' | b'\\' => {
                    s.push('\\');
                    s.push(b as char);
                }
                0x20..=0x7e => s.push(b as char),
                _ => s.push_str(&format!("\\x{b:02X}")),
            }
        }
        s.push_str("\"\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_files_splits_at_every_separator_and_keeps_the_rest() {
        let mut data = b"one".to_vec();
        data.extend_from_slice(FILE_SEPARATOR);
        data.extend_from_slice(FILE_SEPARATOR);
        data.extend_from_slice(b"three");
        assert_eq!(split_files(&data), vec![&b"one"[..], &b""[..], &b"three"[..]]);
        assert_eq!(split_files(b"whole"), vec![&b"whole"[..]]);
    }
}
