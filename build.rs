//! Embeds every file under `nodes/` into the binary, so the built-in node
//! kinds, modality presets and colour maps need no files at run time.
use std::fs;
use std::path::{Path, PathBuf};

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect(&path, out);
        } else if matches!(path.extension().and_then(|e| e.to_str()), Some("toml" | "wgsl")) {
            out.push(path);
        }
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let nodes = root.join("nodes");
    println!("cargo:rerun-if-changed=nodes");
    let mut files = Vec::new();
    collect(&nodes, &mut files);
    files.sort();
    let mut src = String::from(
        "/// Every file under `nodes/`: (path relative to `nodes/`, contents).\npub static BUILTIN_FILES: &[(&str, &str)] = &[\n",
    );
    for f in &files {
        println!("cargo:rerun-if-changed={}", f.display());
        let rel = f.strip_prefix(&nodes).expect("under nodes/").to_string_lossy().replace('\\', "/");
        src.push_str(&format!("    ({rel:?}, include_str!({:?})),\n", f.display().to_string()));
    }
    src.push_str("];\n");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("builtin_nodes.rs");
    fs::write(out, src).expect("write builtin_nodes.rs");
}
