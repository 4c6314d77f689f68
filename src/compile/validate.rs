//! naga parse + validate of the emitted WGSL. An error is mapped back through
//! the source map to the node (and node-file line) that caused it, never
//! reported as a bare line of generated code. Also checks that naga's layout
//! of the `Params` uniform agrees with the plan's.

use super::emit::{Origin, SourceMap};
use super::plan::Plan;
use crate::diag::{Code, Diagnostic, Diagnostics, line_col};
use crate::graph::SceneGraph;
use crate::registry::contract::error_chain;

fn located(wgsl: &str, map: &SourceMap, g: &SceneGraph, offset: Option<usize>, message: String) -> Diagnostic {
    let Some(off) = offset else { return Diagnostic::new(Code::ShaderRejected, &g.path, message) };
    let (wl, wc) = line_col(wgsl, off);
    match map.origin(off) {
        Some(Origin::Body { node, file, body_line }) => {
            let start =
                map.spans.iter().find(|(_, o)| matches!(o, Origin::Body { node: n, .. } if n == node)).map(|(r, _)| r.start).unwrap_or(0);
            let (start_line, _) = line_col(wgsl, start);
            let line = body_line + wl - start_line;
            let node_span = g.node(*node).and_then(|n| n.spans.node.clone());
            Diagnostic::new(Code::ShaderRejected, &g.path, format!("{message} (in {} line {line}, column {wc})", file.display()))
                .at(node_span, "the node whose code failed")
                .node(*node)
        }
        Some(Origin::Generated { node: Some(node) }) => {
            let node_span = g.node(*node).and_then(|n| n.spans.node.clone());
            Diagnostic::new(Code::ShaderRejected, &g.path, format!("{message} (in code generated for this node)"))
                .at(node_span, "here")
                .node(*node)
        }
        _ => Diagnostic::new(Code::ShaderRejected, &g.path, format!("{message} (generated line {wl}: internal compiler error)")),
    }
}

pub fn validate(wgsl: &str, map: &SourceMap, plan: &Plan, g: &SceneGraph) -> Result<(naga::Module, naga::valid::ModuleInfo), Diagnostics> {
    let module = naga::front::wgsl::parse_str(wgsl).map_err(|e| {
        let off = e.labels().next().and_then(|(s, _)| s.to_range()).map(|r| r.start);
        Diagnostics(vec![located(wgsl, map, g, off, format!("WGSL does not parse: {}", e.message()))])
    })?;
    let mut validator = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty());
    let info = validator.validate(&module).map_err(|e| {
        // The narrowest span is the expression at fault; wider ones are its function.
        let off = e.spans().filter_map(|(s, _)| s.to_range()).min_by_key(|r| r.len()).map(|r| r.start);
        Diagnostics(vec![located(wgsl, map, g, off, format!("WGSL does not validate: {}", error_chain(e.as_inner())))])
    })?;
    check_layout(&module, plan).map_err(|m| Diagnostics(vec![Diagnostic::new(Code::LayoutMismatch, &g.path, m)]))?;
    Ok((module, info))
}

/// Compares the plan's `Params` offsets with naga's (internal consistency).
fn check_layout(module: &naga::Module, plan: &Plan) -> Result<(), String> {
    let find = |name: &str| module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).map(|(_, t)| t);
    let Some(naga::Type { inner: naga::TypeInner::Struct { members, span }, .. }) = find("Params") else {
        return Err("internal: no Params struct in the shader".into());
    };
    for m in members {
        let node: u32 =
            m.name.as_deref().and_then(|n| n.strip_prefix('n')).and_then(|n| n.parse().ok()).ok_or("internal: bad Params member")?;
        let inner = &module.types[m.ty];
        let naga::TypeInner::Struct { members: fields, .. } = &inner.inner else {
            return Err("internal: Params member is not a struct".into());
        };
        for f in fields {
            let name = f.name.as_deref().unwrap_or("");
            let planned = plan.uniform.fields.iter().find(|pf| pf.node == node && pf.name == name);
            match planned {
                Some(pf) if pf.offset == (m.offset + f.offset) as u64 => {}
                Some(pf) => {
                    return Err(format!(
                        "internal: node {node} field {name}: plan offset {} but WGSL offset {}",
                        pf.offset,
                        m.offset + f.offset
                    ));
                }
                None => return Err(format!("internal: node {node} field {name} missing from the plan")),
            }
        }
    }
    if (*span as u64) > plan.uniform.size {
        return Err(format!("internal: Params is {} bytes in WGSL but {} in the plan", span, plan.uniform.size));
    }
    Ok(())
}
