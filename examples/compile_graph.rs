//! Using volgraph as a library: load a graph, compile it, print the plan's
//! structure hash and the WGSL's size. `cargo run --example compile_graph -- graphs/demo.toml`
use volgraph::{compile, graph::file, registry::Registry};

fn main() {
    let path = std::env::args().nth(1).unwrap_or_else(|| "graphs/demo.toml".into());
    let reg = match Registry::builtin() {
        Ok(r) => r,
        Err(d) => return eprintln!("{}", d.render(&[])),
    };
    let g = match file::load(path.as_ref()) {
        Ok(g) => g,
        Err(d) => return eprintln!("{}", d.render(&[])),
    };
    match compile::compile(&g, &reg) {
        Ok(c) => {
            println!(
                "structure {}: {} chains, {} volumes, {} WGSL lines",
                c.plan.structure_hash,
                c.plan.chains.len(),
                c.plan.volumes.len(),
                c.wgsl.lines().count()
            );
            let t = std::time::Instant::now();
            let n = 50;
            for _ in 0..n {
                let _ = naga::front::wgsl::parse_str(&c.wgsl);
            }
            println!("naga parse: {:.3} ms", t.elapsed().as_secs_f64() * 1000.0 / n as f64);
            let prelude =
                format!("const NV: u32 = 1u;\n{}{}", volgraph::registry::contract::globals(1), volgraph::registry::contract::PRELUDE);
            let t = std::time::Instant::now();
            for _ in 0..n {
                let _ = naga::front::wgsl::parse_str(&prelude);
            }
            println!("naga parse of the prelude alone: {:.3} ms", t.elapsed().as_secs_f64() * 1000.0 / n as f64);
        }
        Err(d) => eprintln!("{}", d.render(&[(g.path.clone(), g.source.clone().unwrap_or_default())])),
    }
}
