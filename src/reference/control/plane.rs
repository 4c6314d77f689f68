//! `control.plane` (no body): the master clip plane other nodes read as a `Plane`.

use crate::reference::params::NodeCtx;
use crate::reference::stages::{Extra, Result};

pub fn build(n: &NodeCtx) -> Result<Extra> {
    Ok(Extra::Plane { normal: n.params.vec3("normal")?, point: n.params.vec3("point")? })
}
