//! Why the oracle cannot cast a graph: a kind it has no model for (a user
//! kind from `--nodes`: callers fall back to an approximate path and say
//! so), a parameter its model needs that is missing or mistyped, or a graph
//! the encoding refuses.

use crate::diag::Diagnostics;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// The graph uses a kind without a CPU model.
    #[error("the reference does not model `{kind}` (node {node})")]
    Unmodelled { node: u32, kind: String },
    /// A parameter the kind's model reads is missing, or not of the type it expects.
    #[error("node {node} (`{kind}`): parameter `{param}` is missing or is not {expected}")]
    Param { node: u32, kind: String, param: String, expected: &'static str },
    /// A node's inputs are not what its model reads (a plan the model cannot follow).
    #[error("node {node} (`{kind}`): {message}")]
    Inputs { node: u32, kind: String, message: String },
    /// The graph's parameters or tables do not encode (the same diagnostics the renderer gives).
    #[error("{0}")]
    Graph(Diagnostics),
}

impl From<Diagnostics> for ReferenceError {
    fn from(d: Diagnostics) -> Self {
        ReferenceError::Graph(d)
    }
}

impl From<crate::diag::Diagnostic> for ReferenceError {
    fn from(d: crate::diag::Diagnostic) -> Self {
        ReferenceError::Graph(Diagnostics(vec![d]))
    }
}

pub type Result<T> = std::result::Result<T, ReferenceError>;
