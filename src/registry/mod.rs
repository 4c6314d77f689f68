//! The registry of node kinds, modality presets and colour maps.
//!
//! Node kinds are data: a TOML manifest (kind, stage, doc, params, resources,
//! body file) plus a WGSL body, under `nodes/<stage>/`. The built-in files are
//! embedded at build time; more directories laid out the same way load at run
//! time (`--nodes DIR`, or `VOLGRAPH_NODES=dir1:dir2`). Every body is checked
//! against its stage contract (see [`contract`]) with naga when it is loaded,
//! and a mismatch is an error naming the file.

pub mod contract;
mod manifest;
mod params;
mod ports;
pub mod presets;

use crate::diag::{Code, Diagnostic, Diagnostics};
pub use contract::Stage;
pub use manifest::NodeKind;
pub use params::{POLYGON_MAX, ParamSpec, ParamType, ResourceSpec, ResourceType};
pub use ports::{Derivation, PortSpec, PortType};
pub use presets::{Colormap, Preset, TfPoint};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

include!(concat!(env!("OUT_DIR"), "/builtin_nodes.rs"));

/// The environment variable naming extra node directories (`:`-separated).
pub const NODES_ENV: &str = "VOLGRAPH_NODES";

/// All known node kinds, presets and colour maps, in name order.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    kinds: BTreeMap<String, NodeKind>,
    presets: BTreeMap<String, Preset>,
    colormaps: BTreeMap<String, Colormap>,
}

impl Registry {
    /// The built-in kinds only.
    pub fn builtin() -> Result<Registry, Diagnostics> {
        let mut reg = Registry::default();
        let files: Vec<(PathBuf, String)> = BUILTIN_FILES.iter().map(|(p, t)| (PathBuf::from("nodes").join(p), t.to_string())).collect();
        reg.add_files(&files)?;
        Ok(reg)
    }

    /// Built-in kinds plus every directory in `dirs` and in `VOLGRAPH_NODES`.
    pub fn with_dirs(dirs: &[PathBuf]) -> Result<Registry, Diagnostics> {
        let mut reg = Registry::builtin()?;
        let mut all: Vec<PathBuf> = dirs.to_vec();
        if let Ok(env) = std::env::var(NODES_ENV) {
            all.extend(env.split(':').filter(|s| !s.is_empty()).map(PathBuf::from));
        }
        for dir in all {
            reg.load_dir(&dir)?;
        }
        Ok(reg)
    }

    /// Loads a directory laid out like `nodes/`: kinds under their stage
    /// folders, presets under `modalities/`, colour maps under `colormaps/`.
    pub fn load_dir(&mut self, dir: &Path) -> Result<(), Diagnostics> {
        if !dir.is_dir() {
            return Err(Diagnostics(vec![Diagnostic::new(
                Code::NodeFileUnreadable,
                dir,
                "node directory does not exist or is not a directory",
            )]));
        }
        let mut files = Vec::new();
        collect_files(dir, &mut files, 0)
            .map_err(|e| Diagnostics(vec![Diagnostic::new(Code::NodeFileUnreadable, dir, format!("cannot read node directory: {e}"))]))?;
        files.sort();
        let mut texts = Vec::new();
        let mut diags = Diagnostics::default();
        let max = crate::limits::MAX_NODE_FILE_BYTES;
        for f in files {
            if let Ok(meta) = std::fs::metadata(&f)
                && meta.len() > max
            {
                diags.push(Diagnostic::new(
                    Code::NodeFileUnreadable,
                    &f,
                    format!("file is {} bytes; node files are at most {max} bytes (4 MiB)", meta.len()),
                ));
                continue;
            }
            match std::fs::read(&f) {
                Ok(bytes) => match String::from_utf8(bytes) {
                    Ok(t) => texts.push((f, t)),
                    Err(_) => diags.push(Diagnostic::new(Code::NodeFileNotUtf8, &f, "file is not UTF-8 text")),
                },
                Err(e) => diags.push(Diagnostic::new(Code::NodeFileUnreadable, &f, format!("cannot read file: {e}"))),
            }
        }
        if !diags.is_empty() {
            return Err(diags);
        }
        self.add_files(&texts)
    }

    /// Adds manifests, presets and colour maps from (path, text) pairs; `.wgsl`
    /// files are looked up by the manifests that name them.
    pub fn add_files(&mut self, files: &[(PathBuf, String)]) -> Result<(), Diagnostics> {
        let mut diags = Diagnostics::default();
        let bodies: BTreeMap<&Path, &str> =
            files.iter().filter(|(p, _)| has_ext(p, "wgsl")).map(|(p, t)| (p.as_path(), t.as_str())).collect();
        let mut new_kinds = Vec::new();
        for (path, text) in files.iter().filter(|(p, _)| has_ext(p, "toml")) {
            let section = path.parent().and_then(|p| p.file_name()).and_then(|n| n.to_str()).unwrap_or("");
            match section {
                "modalities" => match presets::parse_preset(path, text) {
                    Ok(p) => insert_unique(&mut self.presets, p.name.clone(), p, path, "modality preset", &mut diags),
                    Err(d) => diags.push(d),
                },
                "colormaps" => match presets::parse_colormap(path, text) {
                    Ok(c) => insert_unique(&mut self.colormaps, c.name.clone(), c, path, "colour map", &mut diags),
                    Err(d) => diags.push(d),
                },
                _ => match manifest::parse_manifest(path, text, &bodies) {
                    Ok(k) => new_kinds.push(k),
                    Err(ds) => diags.0.extend(ds.0),
                },
            }
        }
        for kind in new_kinds {
            if let Err(ds) = contract::check_body(&kind) {
                diags.0.extend(ds.0);
                continue;
            }
            let path = kind.manifest_path.clone();
            insert_unique(&mut self.kinds, kind.name.clone(), kind, &path, "node kind", &mut diags);
        }
        // Presets name colour maps and the TFs they use must resolve.
        for p in self.presets.values() {
            if let presets::TfSource::Named(name) = &p.tf
                && !self.colormaps.contains_key(name)
            {
                diags.push(Diagnostic::new(
                    Code::PresetColormapMissing,
                    &p.path,
                    format!("modality preset `{}` names colour map `{name}`, which does not exist", p.name),
                ));
            }
        }
        if diags.is_empty() { Ok(()) } else { Err(diags) }
    }

    pub fn kind(&self, name: &str) -> Option<&NodeKind> {
        self.kinds.get(name)
    }
    pub fn kinds(&self) -> impl Iterator<Item = &NodeKind> {
        self.kinds.values()
    }
    pub fn preset(&self, name: &str) -> Option<&Preset> {
        self.presets.get(name)
    }
    pub fn presets(&self) -> impl Iterator<Item = &Preset> {
        self.presets.values()
    }
    pub fn colormap(&self, name: &str) -> Option<&Colormap> {
        self.colormaps.get(name)
    }
    pub fn colormaps(&self) -> impl Iterator<Item = &Colormap> {
        self.colormaps.values()
    }

    /// Resolves a transfer-function parameter value (a colour-map name, a
    /// preset name, or explicit points) to control points.
    pub fn resolve_tf(&self, tf: &presets::TfSource) -> Option<Vec<TfPoint>> {
        match tf {
            presets::TfSource::Points(p) => Some(p.clone()),
            presets::TfSource::Named(name) => {
                self.colormaps.get(name).map(|c| c.points.clone()).or_else(|| self.presets.get(name).and_then(|p| self.resolve_tf(&p.tf)))
            }
        }
    }
}

fn insert_unique<T>(map: &mut BTreeMap<String, T>, name: String, value: T, path: &Path, what: &str, diags: &mut Diagnostics) {
    match map.entry(name) {
        std::collections::btree_map::Entry::Occupied(e) => {
            diags.push(Diagnostic::new(Code::DefinedTwice, path, format!("{what} `{}` is defined twice", e.key())));
        }
        std::collections::btree_map::Entry::Vacant(e) => {
            e.insert(value);
        }
    }
}

fn has_ext(p: &Path, ext: &str) -> bool {
    p.extension().and_then(|e| e.to_str()) == Some(ext)
}

/// The `.toml` and `.wgsl` files under `dir`, at most
/// [`crate::limits::MAX_NODE_DIR_DEPTH`] folders deep (a link that loops
/// back would otherwise recurse without end).
fn collect_files(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) -> std::io::Result<()> {
    if depth > crate::limits::MAX_NODE_DIR_DEPTH {
        return Err(std::io::Error::other(format!(
            "{} is nested more than {} folders deep (a link that loops back?)",
            dir.display(),
            crate::limits::MAX_NODE_DIR_DEPTH
        )));
    }
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            collect_files(&path, out, depth + 1)?;
        } else if has_ext(&path, "toml") || has_ext(&path, "wgsl") {
            out.push(path);
        }
    }
    Ok(())
}
