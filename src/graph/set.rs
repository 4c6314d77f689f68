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
