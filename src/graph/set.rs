//! `--set` assignments: `NODE_ID.PARAM=VALUE`, `scene.KEY=VALUE` or
//! `camera.KEY=VALUE` (TOML values), applied to a loaded graph — by
//! `volgraph render` and `bench` on the command line, by batch rows and by
//! the Python bindings alike.

use super::SceneGraph;
use crate::value::Value;

/// A `--set` that could not be applied, with the assignment as written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--set {assignment}: {message}")]
pub struct SetError {
    pub assignment: String,
    pub message: String,
}

/// Applies `--set` assignments in order; the first bad one is the error.
pub fn apply_sets(g: &mut SceneGraph, sets: &[String]) -> Result<(), SetError> {
    for s in sets {
        apply_set(g, s).map_err(|message| SetError { assignment: s.clone(), message })?;
    }
    Ok(())
}

fn apply_set(g: &mut SceneGraph, s: &str) -> Result<(), String> {
    let (lhs, rhs) = s.split_once('=').ok_or("expected NODE.PARAM=VALUE")?;
    let value = Value::parse_cli(rhs.trim())?;
    let (target, param) = lhs.trim().split_once('.').ok_or("expected NODE.PARAM=VALUE")?;
    if target == "scene" || target == "camera" {
        return super::file::set_setting(g, lhs.trim(), &value);
    }
    let id: u32 = target.parse().map_err(|_| format!("`{target}` is not a node id (or scene/camera)"))?;
    let node = g.node_mut(id).ok_or_else(|| format!("there is no node {id}"))?;
    node.params.insert(param.to_string(), value);
    node.spans.params.remove(param);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A setting finite as an f64 but not as the f32 it is held in (the
    /// param_value fuzz target's `camera.ortho_height = 1e99`, which a save
    /// then wrote as `inf`) is refused, by `--set` and in a graph file alike.
    #[test]
    fn settings_beyond_f32_are_refused() {
        let base = "[camera]\nprojection = \"perspective\"\n";
        let mut g = super::super::file::parse(std::path::Path::new("set.toml"), base).unwrap();
        for set in ["camera.ortho_height=1e99", "scene.step=1e39", "camera.eye=[0.0, 1e40, 0.0]", "scene.opacity_unit=1e-50"] {
            let e = apply_sets(&mut g, &[set.to_string()]).expect_err(set);
            assert!(e.message.starts_with("expected"), "{set}: {e}");
        }
        assert!(apply_sets(&mut g, &["camera.ortho_height=3e38".to_string()]).is_ok(), "the largest f32s stay accepted");
        let text = format!("{base}ortho_height = 1e99\n");
        let loaded = super::super::file::parse(std::path::Path::new("set.toml"), &text).unwrap();
        assert!(
            loaded.build_problems.iter().any(|d| d.message.starts_with("`camera.ortho_height`: expected a positive number")),
            "1e99 was taken as an ortho height: {:?}",
            loaded.build_problems
        );
    }
}
