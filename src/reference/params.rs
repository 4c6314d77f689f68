//! A node's checked parameters as its model reads them: by name and type,
//! where a missing or mistyped one is an error naming the node — never a
//! silent 0. Each model decodes what it reads into a struct of its own once,
//! when the oracle resolves the graph, not per sample.

use super::error::{ReferenceError, Result};
use crate::value::Typed;
use crate::value::objects::ObjectTable;
use glam::{Mat4, Vec3, Vec4};
use std::collections::BTreeMap;

/// Node `node`'s parameters (every one filled in by the encoding, defaults included).
pub struct NodeParams {
    pub node: u32,
    pub kind: String,
    pub values: BTreeMap<String, Typed>,
}

impl NodeParams {
    fn missing(&self, param: &str, expected: &'static str) -> ReferenceError {
        ReferenceError::Param { node: self.node, kind: self.kind.clone(), param: param.into(), expected }
    }

    fn floats(&self, name: &str, n: usize, expected: &'static str) -> Result<&[f32]> {
        match self.values.get(name) {
            Some(Typed::Floats(v)) if v.len() == n => Ok(v),
            _ => Err(self.missing(name, expected)),
        }
    }

    pub fn f32(&self, name: &str) -> Result<f32> {
        Ok(self.floats(name, 1, "a number")?[0])
    }
    pub fn vec3(&self, name: &str) -> Result<Vec3> {
        Ok(Vec3::from_slice(self.floats(name, 3, "three numbers")?))
    }
    pub fn vec4(&self, name: &str) -> Result<Vec4> {
        Ok(Vec4::from_slice(self.floats(name, 4, "four numbers")?))
    }
    /// A `mat4x4f` parameter (column-major, as the uniform holds it).
    pub fn mat4(&self, name: &str) -> Result<Mat4> {
        Ok(Mat4::from_cols_slice(self.floats(name, 16, "a 4x4 matrix")?))
    }
    /// A `u32` parameter, or an enum's choice index.
    pub fn u32(&self, name: &str) -> Result<u32> {
        match self.values.get(name) {
            Some(Typed::U32(x)) => Ok(*x),
            _ => Err(self.missing(name, "a whole number or a choice")),
        }
    }
    pub fn bool(&self, name: &str) -> Result<bool> {
        match self.values.get(name) {
            Some(Typed::U32(x)) => Ok(*x == 1),
            _ => Err(self.missing(name, "true or false")),
        }
    }
    pub fn polygon(&self, name: &str) -> Result<Vec<[f32; 2]>> {
        match self.values.get(name) {
            Some(Typed::Polygon(v)) => Ok(v.clone()),
            _ => Err(self.missing(name, "a polygon")),
        }
    }
    pub fn objects(&self, name: &str) -> Result<ObjectTable> {
        match self.values.get(name) {
            Some(Typed::Objects(t)) => Ok((**t).clone()),
            _ => Err(self.missing(name, "an object list")),
        }
    }
}

/// What a model is built from: its parameters and the first atlas row of
/// each of its LUT resources (by resource name).
pub struct NodeCtx {
    pub params: NodeParams,
    pub luts: BTreeMap<String, usize>,
}

impl NodeCtx {
    pub fn node(&self) -> u32 {
        self.params.node
    }
    /// The first atlas row of resource `name`.
    pub fn lut(&self, name: &str) -> Result<usize> {
        self.luts.get(name).copied().ok_or_else(|| ReferenceError::Inputs {
            node: self.params.node,
            kind: self.params.kind.clone(),
            message: format!("the plan gives it no `{name}` table"),
        })
    }
    /// An error about this node's inputs.
    pub fn inputs_error(&self, message: impl Into<String>) -> ReferenceError {
        ReferenceError::Inputs { node: self.params.node, kind: self.params.kind.clone(), message: message.into() }
    }
}
