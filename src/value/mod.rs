//! Parameter values: the untyped form a graph file holds ([`Value`]) and the
//! checks that turn it into what a node's parameter type expects.

pub mod objects;
pub mod tf;

use std::fmt;
pub use tf::{TfBox, TfPoint, TfSource, tf_points, tf2d_boxes};

/// A parameter value as written in a graph file.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Float(f64),
    Int(i64),
    Bool(bool),
    Str(String),
    List(Vec<Value>),
    /// A TOML table (inline `{ key = value }` or `[[…]]`): the entries of
    /// structured parameters such as an object list (`type = "objects"`).
    Table(std::collections::BTreeMap<String, Value>),
}

impl Value {
    /// Converts a TOML value; tables and dates are not parameter values.
    pub fn from_toml(v: &toml::Value) -> Result<Value, String> {
        Ok(match v {
            toml::Value::Float(f) => Value::Float(*f),
            toml::Value::Integer(i) => Value::Int(*i),
            toml::Value::Boolean(b) => Value::Bool(*b),
            toml::Value::String(s) => Value::Str(s.clone()),
            toml::Value::Array(a) => Value::List(a.iter().map(Value::from_toml).collect::<Result<_, _>>()?),
            toml::Value::Table(t) => {
                Value::Table(t.iter().map(|(k, v)| Ok((k.clone(), Value::from_toml(v)?))).collect::<Result<_, String>>()?)
            }
            toml::Value::Datetime(_) => return Err("a date is not a parameter value".into()),
        })
    }

    /// Parses a value written on the command line (`--set n3.opacity=0.5`):
    /// TOML syntax, with a bare word taken as a string.
    pub fn parse_cli(text: &str) -> Result<Value, String> {
        let doc = format!("v = {text}");
        match doc.parse::<toml::Table>() {
            Ok(t) => t.get("v").map(Value::from_toml).unwrap_or_else(|| Err("no value".into())),
            Err(_) if !text.is_empty() && text.chars().all(|c| c.is_alphanumeric() || "-_.:/".contains(c)) => {
                Ok(Value::Str(text.to_string()))
            }
            Err(e) => Err(format!("`{text}` is not a value: {}", e.message())),
        }
    }

    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// The value as a list of numbers, if it is one.
    pub fn as_f64_list(&self) -> Option<Vec<f64>> {
        match self {
            Value::List(items) => items.iter().map(Value::as_f64).collect(),
            _ => None,
        }
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Float(_) => "a float",
            Value::Int(_) => "an integer",
            Value::Bool(_) => "a boolean",
            Value::Str(_) => "a string",
            Value::List(_) => "a list",
            Value::Table(_) => "a table",
        }
    }
}

/// Writes the value in TOML syntax (floats always keep a decimal point or
/// exponent, so they read back as floats).
impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Float(x) => {
                if x.is_nan() {
                    write!(f, "nan")
                } else if x.is_infinite() {
                    write!(f, "{}", if *x > 0.0 { "inf" } else { "-inf" })
                } else {
                    write!(f, "{x:?}")
                }
            }
            Value::Int(i) => write!(f, "{i}"),
            Value::Bool(b) => write!(f, "{b}"),
            Value::Str(s) => write!(f, "{}", toml::Value::String(s.clone())),
            Value::List(items) => {
                write!(f, "[")?;
                for (i, v) in items.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{v}")?;
                }
                write!(f, "]")
            }
            Value::Table(entries) => {
                // An inline table: one line, keys sorted (BTreeMap order), so saving is deterministic.
                write!(f, "{{")?;
                for (i, (k, v)) in entries.iter().enumerate() {
                    write!(f, "{}{} = {v}", if i > 0 { ", " } else { " " }, toml_key(k))?;
                }
                write!(f, "{}}}", if entries.is_empty() { "" } else { " " })
            }
        }
    }
}

/// A TOML key, quoted when it is not a bare key.
pub fn toml_key(k: &str) -> String {
    if !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        k.to_string()
    } else {
        toml::Value::String(k.to_string()).to_string()
    }
}

/// A value checked against its parameter type.
#[derive(Debug, Clone, PartialEq)]
pub enum Typed {
    /// f32, vecN, mat4 (column-major): the floats the uniform holds.
    Floats(Vec<f32>),
    I32(i32),
    /// u32, bool (0/1) and enum (choice index).
    U32(u32),
    Tf(TfSource),
    Tf2d(Vec<TfBox>),
    /// Polygon vertices in normalized image coordinates (empty: none).
    Polygon(Vec<[f32; 2]>),
    Text(String),
    /// An object list, lowered to uniforms and atlas rows (see [`crate::value::objects`]).
    Objects(Box<crate::value::objects::ObjectTable>),
}

/// Reads a polygon `[[x, y], ...]`: no vertices (the region is unused) or
/// 3 to `max` of them, each two finite numbers.
pub fn polygon(v: &Value, max: usize) -> Result<Vec<[f32; 2]>, String> {
    let Value::List(items) = v else {
        return Err(format!("expected a polygon (a list of [x, y] vertices), found {}", v.type_name()));
    };
    if items.len() > max {
        return Err(format!("a polygon holds at most {max} vertices, found {}", items.len()));
    }
    if !items.is_empty() && items.len() < 3 {
        return Err(format!("a polygon needs at least 3 vertices (or none, for an unused region), found {}", items.len()));
    }
    items
        .iter()
        .enumerate()
        .map(|(i, item)| match item.as_f64_list() {
            Some(n) if n.len() == 2 && n.iter().all(|x| x.is_finite()) => Ok([n[0] as f32, n[1] as f32]),
            Some(n) if n.len() == 2 => Err(format!("vertex {i} has a value that is not finite")),
            _ => Err(format!("vertex {i} must be [x, y] (two numbers), found {}", item.type_name())),
        })
        .collect()
}
