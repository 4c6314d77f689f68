//! Every limit of `volgraph::limits` at the limit (accepted) and one past it
//! (refused with its code, naming the file and, where there is one, the
//! node). CPU only: graphs are checked without data, never rendered.

use crate::common::{registry, root};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use volgraph::check::{self, Options};
use volgraph::diag::{Code, Diagnostics};
use volgraph::graph::file as graph_file;
use volgraph::limits::*;
use volgraph::registry::Registry;

fn path() -> PathBuf {
    root().join("graphs/limits.toml")
}

/// `text` checked without data: Ok, or its diagnostics.
fn check_text(text: &str) -> Result<(), Diagnostics> {
    let g = graph_file::parse(&path(), text)?;
    check::check_with(&g, &registry(), &Options { no_data: true, ..Options::default() })
}

/// Refused with `code`, a message containing `says`, the diagnostic on `node`.
#[track_caller]
fn refused(text: &str, code: Code, says: &str, node: Option<u32>) {
    let d = check_text(text).expect_err("accepted past the limit");
    let hit = d.iter().find(|x| x.code == code).unwrap_or_else(|| panic!("no {code:?} among:\n{}", d.render(&[])));
    assert!(hit.message.contains(says), "{code:?} says `{}`, not `{says}`", hit.message);
    assert_eq!(hit.file, path());
    assert!(hit.span.is_some(), "{code:?} has no line");
    if node.is_some() {
        assert_eq!(hit.node, node, "{code:?} names another node");
    }
}

#[track_caller]
fn accepted(text: &str) {
    if let Err(d) = check_text(text) {
        panic!("refused at the limit:\n{}", d.render(&[(path(), text.to_string())]));
    }
}

/// A one-volume case: volume 1 → node 2 (`classify`, with `params`) →
/// combine 3 → composite 4, with `scene` lines added to `[scene]`.
fn case(scene: &str, classify: &str, params: &str) -> String {
    let size = if scene.contains("size =") { "" } else { "size = [32, 32]\n" };
    format!(
        "[scene]\n{size}{scene}\n\
         [[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"../data/x.nii.gz\" }}\n\
         [[node]]\nid = 2\nkind = \"{classify}\"\ninputs = {{ in = 1 }}\nparams = {{ {params} }}\n\
         [[node]]\nid = 3\nkind = \"combine.linear\"\ninputs = {{ in = [2] }}\n\
         [[node]]\nid = 4\nkind = \"composite.front_to_back\"\ninputs = {{ in = 3 }}\n"
    )
}

fn list(n: usize, item: impl Fn(usize) -> String) -> String {
    let items: Vec<String> = (0..n).map(item).collect();
    format!("[{}]", items.join(", "))
}

#[test]
fn nodes_per_graph() {
    // volume → MAX_NODES - 4 transforms → classify → combine → composite.
    let graph = |nodes: usize| {
        let mut s = String::from("[[node]]\nid = 1\nkind = \"volume\"\nparams = { file = \"../data/x.nii.gz\" }\n");
        let transforms = nodes - 4;
        for i in 0..transforms {
            writeln!(s, "[[node]]\nid = {}\nkind = \"transform\"\ninputs = {{ in = {} }}", i + 2, i + 1).unwrap();
        }
        let last = transforms + 1;
        write!(
            s,
            "[[node]]\nid = {}\nkind = \"classify.lut1d\"\ninputs = {{ in = {last} }}\n\
             [[node]]\nid = {}\nkind = \"combine.linear\"\ninputs = {{ in = [{}] }}\n\
             [[node]]\nid = {}\nkind = \"composite.front_to_back\"\ninputs = {{ in = {} }}\n",
            last + 1,
            last + 2,
            last + 1,
            last + 3,
            last + 2
        )
        .unwrap();
        s
    };
    accepted(&graph(MAX_NODES));
    // Past the limit the node in file order after the MAX_NODES-th is named.
    let past = graph(MAX_NODES + 1);
    let g = graph_file::parse(&path(), &past).unwrap();
    let named = g.nodes().nth(MAX_NODES).unwrap().id;
    refused(&past, Code::OverLimit, &format!("at most {MAX_NODES}"), Some(named));
}

#[test]
fn step_in_voxels_and_in_mm() {
    accepted(&case(&format!("step = {MIN_STEP_VOXELS}\nstep_unit = \"voxel\""), "classify.lut1d", ""));
    refused(
        &case(&format!("step = {}\nstep_unit = \"voxel\"", MIN_STEP_VOXELS * 0.99), "classify.lut1d", ""),
        Code::BadSetting,
        "smallest step",
        None,
    );
    accepted(&case(&format!("step = {MIN_STEP_MM}\nstep_unit = \"mm\""), "classify.lut1d", ""));
    refused(
        &case(&format!("step = {}\nstep_unit = \"mm\"", MIN_STEP_MM * 0.99), "classify.lut1d", ""),
        Code::BadSetting,
        "smallest step",
        None,
    );
}

#[test]
fn image_side() {
    accepted(&case(&format!("size = [{MAX_IMAGE_SIDE}, 1]"), "classify.lut1d", ""));
    refused(
        &case(&format!("size = [1, {}]", MAX_IMAGE_SIDE + 1), "classify.lut1d", ""),
        Code::BadSetting,
        &format!("between 1 and {MAX_IMAGE_SIDE}"),
        None,
    );
}

#[test]
fn transfer_function_points_and_boxes() {
    let points = |n: usize| format!("tf = {}", list(n, |i| format!("[{}, 1, 1, 1, 0.5]", i as f64 / (n - 1) as f64)));
    accepted(&case("", "classify.lut1d", &points(MAX_TF_POINTS)));
    refused(
        &case("", "classify.lut1d", &points(MAX_TF_POINTS + 1)),
        Code::BadParamValue,
        &format!("at most {MAX_TF_POINTS} points"),
        Some(2),
    );
    let boxes = |n: usize| format!("tf = {}", list(n, |_| "[0.2, 0.8, 0.1, 0.9, 1, 1, 1, 0.5]".to_string()));
    accepted(&case("", "classify.lut2d", &boxes(MAX_TF2D_BOXES)));
    refused(
        &case("", "classify.lut2d", &boxes(MAX_TF2D_BOXES + 1)),
        Code::BadParamValue,
        &format!("at most {MAX_TF2D_BOXES} boxes"),
        Some(2),
    );
}

#[test]
fn polygon_vertices() {
    let graph = |n: usize| {
        let poly = list(n, |i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            format!("[{:.4}, {:.4}]", 0.5 + 0.4 * a.cos(), 0.5 + 0.4 * a.sin())
        });
        case("", "classify.lut1d", "").replace(
            "kind = \"composite.front_to_back\"\ninputs = { in = 3 }\n",
            &format!("kind = \"composite.clipped_skull_peeling\"\ninputs = {{ in = 3, outside = 2, skull = 2, bone = 1 }}\nparams = {{ incision = {poly} }}\n"),
        )
    };
    accepted(&graph(MAX_POLYGON_VERTICES));
    refused(&graph(MAX_POLYGON_VERTICES + 1), Code::BadParamValue, &format!("at most {MAX_POLYGON_VERTICES} vertices"), Some(4));
}

/// An `objects` case: label volume 1 and data volumes 5.. as inputs.
fn objects_case(objects: &str, volumes: usize) -> String {
    let inputs: Vec<String> = (0..volumes).map(|k| format!("volume{k} = {}", 5 + k)).collect();
    let mut s = case("", "classify.objects", &format!("objects = {objects}"))
        .replace("inputs = { in = 1 }\nparams", &format!("inputs = {{ in = 1, {} }}\nparams", inputs.join(", ")));
    for k in 0..volumes {
        write!(s, "[[node]]\nid = {}\nkind = \"volume\"\nparams = {{ file = \"../data/y{k}.nii.gz\" }}\n", 5 + k).unwrap();
    }
    s
}

#[test]
fn objects_components_blends_volumes_and_labels() {
    let objects = |n: usize| list(n, |i| format!("{{ labels = [{}], volume = 0, tf = \"hot\" }}", i + 1));
    accepted(&objects_case(&objects(MAX_OBJECTS - 1), 1));
    refused(&objects_case(&objects(MAX_OBJECTS), 1), Code::BadParamValue, "too many objects", Some(2));

    // Transfer functions: the background takes one, an object blending
    // MAX_BLEND volumes MAX_BLEND, an object with one volume one.
    let blend = |k: usize| list(k, |j| format!("{{ volume = {}, tf = \"hot\", weight = 1.0 }}", j % MAX_OBJECT_VOLUMES as usize));
    let tables = |n: usize| {
        let (blended, single) = ((n - 1) / MAX_BLEND, (n - 1) % MAX_BLEND);
        let mut objs: Vec<String> = (0..blended).map(|i| format!("{{ labels = [{}], blend = {} }}", i + 1, blend(MAX_BLEND))).collect();
        objs.extend((0..single).map(|i| format!("{{ labels = [{}], volume = 0, tf = \"hot\" }}", blended + i + 1)));
        format!("[{}]", objs.join(", "))
    };
    accepted(&objects_case(&tables(MAX_COMPONENTS), MAX_OBJECT_VOLUMES as usize));
    refused(
        &objects_case(&tables(MAX_COMPONENTS + 1), MAX_OBJECT_VOLUMES as usize),
        Code::BadParamValue,
        &format!("at most {MAX_COMPONENTS}"),
        Some(2),
    );
    let blended = |objs: usize, per: usize| list(objs, |i| format!("{{ labels = [{}], blend = {} }}", i + 1, blend(per)));

    accepted(&objects_case(&blended(1, MAX_BLEND), MAX_OBJECT_VOLUMES as usize));
    refused(
        &objects_case(&blended(1, MAX_BLEND + 1), MAX_OBJECT_VOLUMES as usize),
        Code::BadParamValue,
        &format!("1 to {MAX_BLEND}"),
        Some(2),
    );

    let on = |v: u32| format!("[{{ labels = [1], volume = {v}, tf = \"hot\" }}]");
    accepted(&objects_case(&on(MAX_OBJECT_VOLUMES - 1), MAX_OBJECT_VOLUMES as usize));
    refused(
        &objects_case(&on(MAX_OBJECT_VOLUMES), MAX_OBJECT_VOLUMES as usize),
        Code::ObjectVolumeNotConnected,
        "volume0 … volume3 only",
        Some(2),
    );

    let label = |l: usize| format!("[{{ labels = [{l}], volume = 0, tf = \"hot\" }}]");
    accepted(&objects_case(&label(LABELS - 1), 1));
    refused(&objects_case(&label(LABELS), 1), Code::BadParamValue, "label", Some(2));
}

#[test]
fn combine_inputs() {
    let graph = |n: usize| {
        let mut s = String::new();
        let mut chains = Vec::new();
        for k in 0..n {
            let v = 100 + 2 * k;
            write!(s, "[[node]]\nid = {v}\nkind = \"volume\"\nparams = {{ file = \"../data/x.nii.gz\" }}\n[[node]]\nid = {}\nkind = \"classify.lut1d\"\ninputs = {{ in = {v} }}\n", v + 1).unwrap();
            chains.push((v + 1).to_string());
        }
        write!(s, "[[node]]\nid = 1\nkind = \"combine.linear\"\ninputs = {{ in = [{}] }}\n[[node]]\nid = 2\nkind = \"composite.front_to_back\"\ninputs = {{ in = 1 }}\n", chains.join(", ")).unwrap();
        s
    };
    let max = MAX_COMBINE_INPUTS as usize;
    accepted(&graph(max));
    refused(&graph(max + 1), Code::CombineArity, &format!("at most {max}"), Some(1));
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn graph_file_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let base = case("", "classify.lut1d", "");
    // Padded with a comment to exactly the limit, then one byte more.
    let padded = |total: u64| {
        let pad = total as usize - base.len() - 2;
        format!("{base}#{}\n", "x".repeat(pad))
    };
    let at = write(dir.path(), "at.toml", &padded(MAX_GRAPH_FILE_BYTES));
    assert_eq!(std::fs::metadata(&at).unwrap().len(), MAX_GRAPH_FILE_BYTES);
    graph_file::load(&at).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    let past = write(dir.path(), "past.toml", &padded(MAX_GRAPH_FILE_BYTES + 1));
    let d = graph_file::load(&past).expect_err("a graph file past the limit loaded");
    assert_eq!(d.0[0].code, Code::GraphUnreadable);
    assert_eq!(d.0[0].file, past);
    assert!(d.0[0].message.contains("at most"), "{}", d.0[0].message);
}

/// A copy of `classify.lut1d` as `classify.limit_test`, its manifest padded
/// to `manifest_bytes` with a comment.
fn kind_folder(dir: &Path, sub: &str, manifest_bytes: u64) {
    let m = std::fs::read_to_string(root().join("nodes/classify/lut1d.toml")).unwrap().replace("classify.lut1d", "classify.limit_test");
    let pad = manifest_bytes as usize - m.len() - 2;
    write(dir, &format!("{sub}/lut1d.toml"), &format!("{m}#{}\n", "x".repeat(pad)));
    write(dir, &format!("{sub}/lut1d.wgsl"), &std::fs::read_to_string(root().join("nodes/classify/lut1d.wgsl")).unwrap());
}

#[test]
fn node_file_bytes_and_folder_depth() {
    let at = tempfile::tempdir().unwrap();
    kind_folder(at.path(), "classify", MAX_NODE_FILE_BYTES);
    let mut reg = Registry::builtin().unwrap();
    reg.load_dir(at.path()).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    assert!(reg.kind("classify.limit_test").is_some());

    let past = tempfile::tempdir().unwrap();
    kind_folder(past.path(), "classify", MAX_NODE_FILE_BYTES + 1);
    let d = Registry::builtin().unwrap().load_dir(past.path()).expect_err("a node file past the limit loaded");
    assert_eq!(d.0[0].code, Code::NodeFileUnreadable);
    assert!(d.0[0].file.ends_with("classify/lut1d.toml") && d.0[0].message.contains("at most"), "{}", d.render(&[]));

    // Folders: the kind MAX_NODE_DIR_DEPTH folders down loads, one deeper is refused.
    let nest = |depth: usize| (0..depth).map(|i| format!("d{i}")).collect::<Vec<_>>().join("/");
    let deep = tempfile::tempdir().unwrap();
    kind_folder(deep.path(), &nest(MAX_NODE_DIR_DEPTH), 4096);
    Registry::builtin().unwrap().load_dir(deep.path()).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    let deeper = tempfile::tempdir().unwrap();
    kind_folder(deeper.path(), &nest(MAX_NODE_DIR_DEPTH + 1), 4096);
    let d = Registry::builtin().unwrap().load_dir(deeper.path()).expect_err("a folder past the depth loaded");
    assert!(d.0[0].message.contains("folders deep"), "{}", d.render(&[]));

    // A link back to its own folder ends at the depth limit, not in a stack overflow.
    let looped = tempfile::tempdir().unwrap();
    kind_folder(looped.path(), "classify", 4096);
    std::os::unix::fs::symlink(looped.path(), looped.path().join("classify/again")).unwrap();
    let d = Registry::builtin().unwrap().load_dir(looped.path()).expect_err("a looping folder loaded");
    assert!(d.0[0].message.contains("loops back"), "{}", d.render(&[]));
}

#[test]
fn integer_parameters_declare_a_range() {
    let dir = tempfile::tempdir().unwrap();
    let m = std::fs::read_to_string(root().join("nodes/composite/opacity_peeling.toml"))
        .unwrap()
        .replace("composite.opacity_peeling", "composite.limit_test");
    write(dir.path(), "composite/p.toml", &m.replace("range = [0, 16]\n", ""));
    write(
        dir.path(),
        "composite/opacity_peeling.wgsl",
        &std::fs::read_to_string(root().join("nodes/composite/opacity_peeling.wgsl")).unwrap(),
    );
    let d = Registry::builtin().unwrap().load_dir(dir.path()).expect_err("an integer parameter without a range loaded");
    assert!(
        d.iter().any(|x| x.code == Code::BadParamDecl && x.message.contains("`layer`") && x.message.contains("range")),
        "{}",
        d.render(&[])
    );
    write(dir.path(), "composite/p.toml", &m);
    Registry::builtin().unwrap().load_dir(dir.path()).unwrap_or_else(|d| panic!("{}", d.render(&[])));

    // A declared arity past the limit is a manifest error.
    let dir = tempfile::tempdir().unwrap();
    let m = std::fs::read_to_string(root().join("nodes/combine/threshold_override.toml"))
        .unwrap()
        .replace("combine.threshold_override", "combine.limit_test");
    let body = std::fs::read_to_string(root().join("nodes/combine/threshold_override.wgsl")).unwrap();
    write(dir.path(), "combine/threshold_override.wgsl", &body);
    let max = MAX_COMBINE_INPUTS;
    write(dir.path(), "combine/t.toml", &m.replace("arity = [2, 16]", &format!("arity = [2, {max}]")));
    Registry::builtin().unwrap().load_dir(dir.path()).unwrap_or_else(|d| panic!("{}", d.render(&[])));
    write(dir.path(), "combine/t.toml", &m.replace("arity = [2, 16]", &format!("arity = [2, {}]", max + 1)));
    let d = Registry::builtin().unwrap().load_dir(dir.path()).expect_err("an arity past the limit loaded");
    assert!(d.iter().any(|x| x.code == Code::BadArityDecl), "{}", d.render(&[]));
}

#[test]
fn batch_jobs() {
    use clap::Parser;
    let args =
        |jobs: usize| ["volgraph", "batch", "t.toml", "--cases", "c.csv", "--out", "o", "--jobs", &jobs.to_string()].map(String::from);
    assert!(volgraph::cli::Cli::try_parse_from(args(MAX_BATCH_JOBS)).is_ok());
    let e = volgraph::cli::Cli::try_parse_from(args(MAX_BATCH_JOBS + 1)).expect_err("--jobs past the limit parsed");
    assert!(e.to_string().contains(&format!("1..={MAX_BATCH_JOBS}")), "{e}");
}

/// `case` with `camera` lines in a `[camera]` table.
fn camera_case(camera: &str) -> String {
    case("", "classify.lut1d", "").replacen("[[node]]", &format!("[camera]\n{camera}\n\n[[node]]"), 1)
}

#[test]
fn stereo_separation_near_and_lens_shift() {
    accepted(&case(&format!("stereo = \"side-by-side\"\neye_separation = {MAX_EYE_SEPARATION_MM}"), "classify.lut1d", ""));
    refused(
        &case(&format!("eye_separation = {}", MAX_EYE_SEPARATION_MM + 1.0), "classify.lut1d", ""),
        Code::BadSetting,
        &format!("at most {MAX_EYE_SEPARATION_MM} mm"),
        None,
    );
    accepted(&camera_case(&format!("near = {MAX_NEAR_MM}")));
    refused(&camera_case(&format!("near = {}", MAX_NEAR_MM + 1.0)), Code::BadSetting, &format!("at most {MAX_NEAR_MM} mm"), None);
    accepted(&camera_case(&format!("shift = [{MAX_LENS_SHIFT}, -{MAX_LENS_SHIFT}]")));
    refused(&camera_case(&format!("shift = [0.0, {}]", MAX_LENS_SHIFT + 0.5)), Code::BadSetting, "shift components must lie in", None);
}

#[test]
fn camera_path_frames_and_keys() {
    use volgraph::graph::camera_path;
    let key = "[[key]]\neye = [0.0, -100.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\n";
    let file = root().join("graphs/path.toml");
    let parse = |frames: u32, keys: usize| camera_path::parse(&file, &format!("frames = {frames}\n{}", key.repeat(keys)));
    assert_eq!(parse(MAX_PATH_FRAMES, MAX_PATH_KEYS).expect("at both limits").keys.len(), MAX_PATH_KEYS);
    for (d, says) in [
        (parse(MAX_PATH_FRAMES + 1, 1).expect_err("frames past the limit"), format!("from 1 to {MAX_PATH_FRAMES}")),
        (parse(1, MAX_PATH_KEYS + 1).expect_err("keys past the limit"), format!("at most {MAX_PATH_KEYS} keys")),
    ] {
        let hit = d.iter().find(|x| x.message.contains(&says)).unwrap_or_else(|| panic!("no `{says}` in\n{}", d.render(&[])));
        assert_eq!((hit.code, &hit.file), (Code::BadSetting, &file));
        assert!(hit.span.is_some());
    }
}
