//! The project's structure, checked: the diagnostic codes and their
//! documentation agree.

use volgraph::diag::Code;

/// `docs/diagnostics.md` lists exactly the codes of [`Code`], in order, each
/// with the variant's one-line meaning.
#[test]
fn diagnostic_codes_equal_their_documentation() {
    let md = std::fs::read_to_string(crate::common::root().join("docs/diagnostics.md")).expect("docs/diagnostics.md");
    let documented: Vec<(String, String)> = md
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.strip_prefix('|')?.strip_suffix('|')?.split(" | ").map(str::trim).collect();
            let code = cells.first()?;
            let is_code = code.len() == 4 && code.as_bytes()[0].is_ascii_uppercase() && code[1..].bytes().all(|b| b.is_ascii_digit());
            (is_code && cells.len() == 2).then(|| (code.to_string(), cells[1].to_string()))
        })
        .collect();
    let declared: Vec<(String, String)> = Code::ALL.iter().map(|c| (c.as_str().to_string(), c.meaning().to_string())).collect();
    for (d, c) in documented.iter().zip(&declared) {
        assert_eq!(d, c, "docs/diagnostics.md and diag::Code disagree");
    }
    assert_eq!(documented.len(), declared.len(), "docs/diagnostics.md lists {} codes, diag::Code has {}", documented.len(), declared.len());
    let mut texts: Vec<&str> = Code::ALL.iter().map(|c| c.as_str()).collect();
    texts.sort();
    texts.dedup();
    assert_eq!(texts.len(), Code::ALL.len(), "two variants share a code");
}

/// The layers of `src/`, bottom first: a module may use only modules of
/// lower layers (and itself). `render` and `reference` share a layer and
/// must not use each other: the oracle sees the encoding, never the GPU code.
const LAYERS: &[&[&str]] = &[
    &["diag", "limits"],
    &["volume", "phantom"],
    &["value"],
    &["registry"],
    &["graph"],
    &["check", "quicklook", "autotf"],
    &["compile"],
    &["encoding"],
    &["crop", "mask"],
    &["reference", "render"],
    &["bench", "batch", "fuzzing"],
    &["viewer"],
    &["cli"],
];

/// The top-level module a source file belongs to (`src/render/mod.rs` → `render`).
fn module_of(path: &std::path::Path, src: &std::path::Path) -> String {
    let rel = path.strip_prefix(src).expect("under src");
    let first = rel.components().next().expect("a component").as_os_str().to_string_lossy().into_owned();
    first.trim_end_matches(".rs").to_string()
}

/// Every `crate::<module>` a file's code (not its comments) names, grouped
/// imports (`use crate::{a, b::c}`) included.
fn crate_uses(text: &str) -> std::collections::BTreeSet<String> {
    let code: String = text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n");
    let ident = |s: &str| -> String { s.trim_start().chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect() };
    let mut out = std::collections::BTreeSet::new();
    let mut rest = code.as_str();
    while let Some(i) = rest.find("crate::") {
        let after = &rest[i + "crate::".len()..];
        if let Some(group) = after.strip_prefix('{') {
            // Top-level names of the group, up to its closing brace.
            let (mut depth, mut start) = (0usize, 0usize);
            for (k, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        out.insert(ident(&group[start..k]));
                        break;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.insert(ident(&group[start..k]));
                        start = k + 1;
                    }
                    _ => {}
                }
            }
        } else {
            out.insert(ident(after));
        }
        rest = after;
    }
    out.remove("");
    out
}

#[test]
fn crate_uses_reads_plain_and_grouped_imports() {
    let uses = crate_uses(
        "use crate::graph::SceneGraph;\nuse crate::{\n    encoding::{self, frame},\n    render,\n};\n// crate::viewer in a comment\nlet x = crate::value::Typed::U32(1);",
    );
    assert_eq!(uses.into_iter().collect::<Vec<_>>(), ["encoding", "graph", "render", "value"]);
}

fn rs_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).expect("read src") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// No library module uses one in its own or a higher layer: the data flow
/// registry → graph/check → compile → encoding → render → viewer/cli is one-way.
#[test]
fn modules_form_one_way_layers() {
    let src = crate::common::root().join("src");
    let layer_of = |m: &str| LAYERS.iter().position(|l| l.contains(&m));
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    files.sort();
    let mut problems = Vec::new();
    for f in &files {
        let module = module_of(f, &src);
        if module == "lib" || module == "main" || module == "wgsl" {
            continue;
        }
        let Some(own) = layer_of(&module) else {
            problems.push(format!("{}: module `{module}` is in no layer of tests/integration/architecture.rs", f.display()));
            continue;
        };
        let text = std::fs::read_to_string(f).expect("read");
        for used in crate_uses(&text) {
            if used == module {
                continue;
            }
            match layer_of(&used) {
                Some(l) if l < own => {}
                Some(_) => problems.push(format!("{}: `{module}` uses `{used}`, which is not below it", f.display())),
                None => problems.push(format!("{}: `{module}` uses `{used}`, which is in no layer", f.display())),
            }
        }
    }
    assert!(problems.is_empty(), "{} layering problems:\n{}", problems.len(), problems.join("\n"));
    // Only main.rs uses the command line.
    let lib = std::fs::read_to_string(src.join("lib.rs")).expect("lib.rs");
    assert!(!crate_uses(&lib).contains("cli"));
}

/// Every built-in kind has a CPU model of its own stage, named like its
/// node files (`src/reference/<stage>/<name>.rs` beside
/// `nodes/<stage>/<name>.toml`), and every model is a built-in kind's.
#[test]
fn every_built_in_kind_has_a_model() {
    use volgraph::reference::{Modelled, modelled, modelled_kinds};
    let reg = crate::common::registry();
    let root = crate::common::root();
    let mut missing = Vec::new();
    for kind in reg.kinds() {
        match modelled(&kind.name) {
            Modelled::Present(m) => assert_eq!(m.stage(), kind.stage, "{}: modelled as another stage", kind.name),
            Modelled::Missing => missing.push(kind.name.clone()),
        }
        let manifest = kind.manifest_path.strip_prefix("nodes").expect("a built-in manifest under nodes/");
        let model_file = root.join("src/reference").join(manifest.with_extension("rs"));
        assert!(model_file.is_file(), "{}: no model file {}", kind.name, model_file.display());
    }
    assert!(missing.is_empty(), "built-in kinds without a CPU model: {missing:?}");
    for name in modelled_kinds() {
        assert!(reg.kind(name).is_some(), "a model for `{name}`, which is no built-in kind");
    }
}
