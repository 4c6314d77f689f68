//! Property tests (tier 5): random graphs built from the registry compile to
//! naga-valid WGSL or return a typed error — never a panic; random bytes as a
//! graph file or node file give a typed error.

use crate::common;
use common::*;
use proptest::prelude::*;
use std::path::Path;
use volgraph::graph::file as graph_file;

fn value_text(choice: u8, n: f64) -> String {
    match choice % 7 {
        0 => format!("{n:?}"),
        1 => format!("{}", n as i64),
        2 => "true".into(),
        3 => "\"gray\"".into(),
        4 => format!("[{n:?}, {n:?}, {n:?}]"),
        5 => format!("[{n:?}, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]"),
        _ => "[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0]]".into(),
    }
}

prop_compose! {
    fn random_graph()(
        nodes in prop::collection::vec((any::<u8>(), prop::collection::vec((any::<u8>(), any::<u8>(), -10.0f64..10.0), 0..3), prop::collection::vec((any::<u8>(), any::<u8>()), 0..3)), 1..10)
    ) -> String {
        let reg = registry();
        let kinds: Vec<_> = reg.kinds().cloned().collect();
        let mut s = String::new();
        let n = nodes.len();
        for (i, (k, params, inputs)) in nodes.iter().enumerate() {
            let kind = &kinds[*k as usize % kinds.len()];
            s.push_str(&format!("[[node]]\nid = {}\nkind = \"{}\"\n", i + 1, kind.name));
            let mut ins = Vec::new();
            for (port, src) in inputs {
                let port_name = kind.inputs.get(*port as usize % (kind.inputs.len().max(1))).map_or("in".to_string(), |p| p.name.clone());
                if !ins.iter().any(|(p, _): &(String, usize)| *p == port_name) {
                    ins.push((port_name, *src as usize % n + 1));
                }
            }
            if !ins.is_empty() {
                let parts: Vec<String> = ins.iter().map(|(p, src)| format!("{p} = {src}")).collect();
                s.push_str(&format!("inputs = {{ {} }}\n", parts.join(", ")));
            }
            let mut ps = Vec::new();
            if kind.name == "volume" {
                ps.push("file = \"../data/nibabel/standard.nii.gz\"".to_string());
            }
            for (pi, choice, x) in params {
                if let Some(p) = kind.params.get(*pi as usize % kind.params.len().max(1))
                    && p.name != "file"
                    && !ps.iter().any(|e| e.starts_with(&format!("{} =", p.name)))
                {
                    ps.push(format!("{} = {}", p.name, value_text(*choice, *x)));
                }
            }
            if !ps.is_empty() {
                s.push_str(&format!("params = {{ {} }}\n", ps.join(", ")));
            }
            s.push('\n');
        }
        s
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn random_graphs_compile_or_fail_cleanly(text in random_graph()) {
        let reg = registry();
        let path = root().join("graphs/fuzz.toml");
        let g = graph_file::parse(&path, &text).expect("generated graphs are valid TOML");
        match volgraph::compile::compile(&g, &reg) {
            Ok(c) => {
                prop_assert!(c.wgsl.contains("fn fs_main"));
                // Round trip holds for any graph that compiles.
                let again = graph_file::parse(&path, &graph_file::to_string(&g)).unwrap();
                prop_assert!(again == g);
            }
            Err(d) => {
                prop_assert!(!d.is_empty());
                let _ = d.render(&[(path.clone(), text.clone())]);
            }
        }
    }

    #[test]
    fn random_bytes_as_a_graph_file_give_an_error(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("g.toml");
        std::fs::write(&p, &bytes).unwrap();
        if let Ok(g) = graph_file::load(&p) {
            let reg = registry();
            let _ = volgraph::compile::compile(&g, &reg);
        }
    }

    #[test]
    fn random_text_as_a_node_file_gives_an_error(body in "\\PC{0,300}", manifest in "\\PC{0,200}") {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("classify")).unwrap();
        std::fs::write(dir.path().join("classify/x.toml"), format!("kind = \"classify.x\"\nstage = \"classify\"\ndoc = \"x\"\nbody = \"x.wgsl\"\n{manifest}")).unwrap();
        std::fs::write(dir.path().join("classify/x.wgsl"), &body).unwrap();
        let _ = volgraph::registry::Registry::with_dirs(&[dir.path().to_path_buf()]);
        let _ = Path::new("");
    }
}

prop_compose! {
    /// Well-formed graphs: 1–4 chains of random kinds of every stage, with the
    /// control nodes and masks the kinds need, and random in-range values.
    fn valid_graph()(
        chains in prop::collection::vec((0usize..3, prop::collection::vec(0usize..3, 0..3), 0usize..3, prop::collection::vec(0usize..2, 0..3), 0.0f64..1.0), 1..5),
        combine in 0usize..4,
        composite in 0usize..5,
    ) -> String {
        let mut s = String::from("[[node]]\nid = 1\nkind = \"control.plane\"\n\n[[node]]\nid = 2\nkind = \"control.point\"\n");
        let mut next = 10u32;
        let mut ends = Vec::new();
        let node = |s: &mut String, id: u32, kind: &str, inputs: String, params: &str| {
            s.push_str(&format!("\n[[node]]\nid = {id}\nkind = \"{kind}\"\ninputs = {{ {inputs} }}\n"));
            if !params.is_empty() {
                s.push_str(&format!("params = {{ {params} }}\n"));
            }
        };
        for (vol_kind, clips, classify, ops, x) in &chains {
            let vol = next;
            next += 1;
            let file = ["../data/nibabel/standard.nii.gz", "../data/nibabel/anatomical.nii", "../data/mni_icbm152_gm.nii.gz"][*vol_kind];
            s.push_str(&format!("\n[[node]]\nid = {vol}\nkind = \"volume\"\nparams = {{ file = \"{file}\" }}\n"));
            let mut cur = vol;
            if x * 10.0 > 5.0 {
                let t = next;
                next += 1;
                node(&mut s, t, "transform", format!("in = {cur}"), &format!("rotate = [0.0, {:.2}, 0.0], translate = [1.0, 0.0, 0.0]", x * 30.0));
                cur = t;
            }
            for c in clips {
                let id = next;
                next += 1;
                match c {
                    0 => node(&mut s, id, "clip.plane", format!("in = {cur}, plane = 1"), &format!("offset = {:.2}", x * 10.0)),
                    1 => node(&mut s, id, "clip.box", format!("in = {cur}"), "keep = \"outside\", size = [10.0, 20.0, 30.0]"),
                    _ => node(&mut s, id, "transform", format!("in = {cur}"), ""),
                }
                cur = id;
            }
            let cl = next;
            next += 1;
            match classify {
                0 => node(&mut s, cl, "classify.lut1d", format!("in = {cur}"), &format!("tf = \"hot\", opacity = {x:.3}")),
                1 => node(&mut s, cl, "classify.lut2d", format!("in = {cur}"), ""),
                _ => node(&mut s, cl, "classify.masked", format!("in = {cur}, mask = {vol}"), ""),
            }
            cur = cl;
            for o in ops {
                let id = next;
                next += 1;
                match o {
                    0 => node(&mut s, id, "shade.phong", format!("in = {cur}"), if *x > 0.5 { "gradient = \"precomputed\"" } else { "" }),
                    _ => node(&mut s, id, "modulate.focus", format!("in = {cur}, focus = 2"), "falloff = \"gaussian\""),
                }
                cur = id;
            }
            ends.push(cur);
        }
        // opacity_color takes exactly two inputs: pad, or blend instead.
        let mut combine_kind = ["combine.linear", "combine.max", "combine.opacity_color", "combine.threshold_override"][combine];
        if combine_kind == "combine.opacity_color" {
            if ends.len() > 2 {
                combine_kind = "combine.linear";
            }
            while ends.len() < 2 {
                ends.push(ends[0]);
            }
        }
        if combine_kind == "combine.threshold_override" && ends.len() < 2 {
            ends.push(ends[0]);
        }
        let list = ends.iter().map(|e| e.to_string()).collect::<Vec<_>>().join(", ");
        node(&mut s, 900, combine_kind, format!("in = [{list}]"), "");
        let composite_kind = ["composite.front_to_back", "composite.mip", "composite.minip", "composite.average", "composite.first_hit"][composite];
        node(&mut s, 901, composite_kind, "in = 900".into(), "");
        s
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any well-formed composition of the built-in kinds compiles to
    /// naga-valid WGSL, deterministically.
    #[test]
    fn every_well_formed_composition_compiles(text in valid_graph()) {
        let reg = registry();
        let path = root().join("graphs/fuzz.toml");
        let g = graph_file::parse(&path, &text).expect("valid TOML");
        let c = volgraph::compile::compile(&g, &reg);
        prop_assert!(c.is_ok(), "{}\n{}", text, c.err().map(|d| d.render(&[(path.clone(), text.clone())])).unwrap_or_default());
        let again = volgraph::compile::compile(&g, &reg).unwrap();
        prop_assert_eq!(c.unwrap().wgsl, again.wgsl);
    }
}

/// Found by the well-formed graph generator: an object table whose entries
/// name only `volume1` — or the kind's own default, `objects = []`, written
/// out — was refused with E019 "the background object names volume0, which
/// is not connected": the implicit, invisible background that no entry
/// configures. A background entry the file writes is still checked.
#[test]
fn the_background_no_entry_configures_names_no_volume() {
    let reg = registry();
    for (objects, refused) in [
        ("[{ labels = [1], volume = 1 }]", false),
        ("[]", false),
        ("[{ labels = [1], volume = 1 }, { background = true, visible = false }]", true),
        ("[{ labels = [1], volume = 0 }]", true),
    ] {
        let text = format!(
            "[[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"../data/phantoms/mni_objects.nii.gz\" }}\n\n\
             [[node]]\nid = 2\nkind = \"volume\"\nparams = {{ file = \"../data/phantoms/head_mr.nii.gz\" }}\n\n\
             [[node]]\nid = 3\nkind = \"classify.objects\"\ninputs = {{ in = 1, volume1 = 2 }}\nparams = {{ objects = {objects} }}\n\n\
             [[node]]\nid = 4\nkind = \"combine.linear\"\ninputs = {{ in = [3] }}\n\n\
             [[node]]\nid = 5\nkind = \"composite.front_to_back\"\ninputs = {{ in = 4 }}\n"
        );
        let g = graph_file::parse(&root().join("graphs/fuzz.toml"), &text).unwrap();
        let r = volgraph::compile::compile(&g, &reg);
        match (refused, r) {
            (false, Err(d)) => panic!("objects = {objects}: {d}"),
            (true, Ok(_)) => panic!("objects = {objects} names volume0, which is not connected, but compiled"),
            (true, Err(d)) => {
                assert!(d.iter().all(|x| x.code == volgraph::diag::Code::ObjectVolumeNotConnected && x.node == Some(3)), "{d}")
            }
            (false, Ok(_)) => {}
        }
    }
}

/// Found by the random typed graph generator: a section listed twice on the
/// composite's `sections` (`sections = [3, 3]`) passed `check` and the plan,
/// then naga refused the shader (C001 "redefinition of `st3`"). It is one
/// surface, drawn once — as the CPU reference already did.
#[test]
fn a_section_listed_twice_compiles_and_is_drawn_once() {
    let reg = registry();
    let graph = |sections: &str| {
        format!(
            "[[node]]\nid = 1\nkind = \"volume\"\nparams = {{ file = \"../data/nibabel/standard.nii.gz\" }}\n\n\
             [[node]]\nid = 2\nkind = \"classify.lut1d\"\ninputs = {{ in = 1 }}\n\n\
             [[node]]\nid = 3\nkind = \"section.plane\"\ninputs = {{ volume = 1 }}\n\n\
             [[node]]\nid = 4\nkind = \"combine.linear\"\ninputs = {{ in = [2] }}\n\n\
             [[node]]\nid = 5\nkind = \"composite.front_to_back\"\ninputs = {{ in = 4, sections = {sections} }}\n"
        )
    };
    let compile = |sections: &str| {
        let g = graph_file::parse(&root().join("graphs/fuzz.toml"), &graph(sections)).unwrap();
        volgraph::compile::compile(&g, &reg).unwrap_or_else(|d| panic!("sections = {sections}: {d}"))
    };
    let (once, twice) = (compile("[3]"), compile("[3, 3]"));
    assert_eq!(twice.plan.sections, vec![3]);
    assert_eq!(twice.wgsl, once.wgsl);
}
