//! Case templates: a graph file whose parameter strings hold `${name}`
//! placeholders, filled from one row of a cases table (`volgraph batch`) or
//! from a dict (the Python package), so one pipeline serves a cohort.
//!
//! ```toml
//! [[node]]
//! id = 1
//! kind = "volume"
//! params = { file = "/data/${case}/t1.nii.gz", modality = "mr-t1" }
//!
//! [[node]]
//! id = 2
//! kind = "classify.lut1d"
//! inputs = { in = 1 }
//! params = { tf = "gray", window_center = "${wc}", window_width = 400.0 }
//! ```
//!
//! A placeholder inside a longer string is replaced as text. A string that
//! is exactly one placeholder takes the value's type from the parameter:
//! text for file, string and enum parameters, otherwise the value is read
//! as `--set` reads one (`40`, `[0, -600, 0]`, `true`), so
//! `window_center = "${wc}"` becomes the number 40. Placeholders may stand
//! in node parameters (also inside lists and tables), not in `[scene]` or
//! `[camera]`: set those per case with the row's `set` column. A filled
//! graph keeps the template's spans, so its diagnostics point at the
//! template's lines; a placeholder left without a value is E020 there.

use super::SceneGraph;
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::registry::{ParamType, Registry};
use crate::value::Value;
use std::collections::{BTreeMap, BTreeSet};

/// Every placeholder name the graph's node parameters use, sorted.
pub fn placeholders(g: &SceneGraph) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for n in g.nodes() {
        for v in n.params.values() {
            collect(v, &mut out);
        }
    }
    out
}

/// "placeholder `${a}`, `${b}` has no value", for E020.
pub fn unfilled_message<'a>(names: impl IntoIterator<Item = &'a str>) -> String {
    let list: Vec<String> = names.into_iter().map(|n| format!("`${{{n}}}`")).collect();
    format!("placeholder {} has no value", list.join(", "))
}

/// The placeholder names in one parameter value (empty: nothing to fill).
pub fn placeholders_in(v: &Value) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    collect(v, &mut out);
    out
}

fn collect(v: &Value, out: &mut BTreeSet<String>) {
    match v {
        Value::Str(s) => {
            if let Ok(pieces) = split(s) {
                out.extend(pieces.into_iter().filter_map(|p| match p {
                    Piece::Name(n) => Some(n.to_string()),
                    Piece::Text(_) => None,
                }));
            }
        }
        Value::List(items) => items.iter().for_each(|i| collect(i, out)),
        Value::Table(t) => t.values().for_each(|i| collect(i, out)),
        Value::Float(_) | Value::Int(_) | Value::Bool(_) => {}
    }
}

/// Replaces every placeholder with its value from `values`. Every problem
/// is reported at once, on the parameter's line: a placeholder without a
/// value (E020), a malformed one or a value that is not a value (E002).
pub fn fill(g: &mut SceneGraph, reg: &Registry, values: &BTreeMap<String, String>) -> Result<(), Diagnostics> {
    let mut d = Diagnostics::default();
    let path = g.path.clone();
    let ids: Vec<u32> = g.nodes().map(|n| n.id).collect();
    for id in ids {
        let node = g.node_mut(id).expect("listed node");
        let kind = reg.kind(&node.kind);
        let names: Vec<String> = node.params.keys().cloned().collect();
        for name in names {
            // File, string and enum parameters keep a whole-string value as text.
            let textual =
                kind.and_then(|k| k.param(&name)).is_some_and(|p| matches!(p.ty, ParamType::Path | ParamType::Str | ParamType::Enum(_)));
            let span = node.spans.params.get(&name).cloned();
            let v = node.params.get_mut(&name).expect("listed parameter");
            let problem = |message: String, code: Code, label: &str| Diagnostic::new(code, &path, message).at(span.clone(), label).node(id);
            if let Err((code, message)) = fill_value(v, values, textual) {
                let label = if code == Code::PlaceholderUnfilled { "no value for this placeholder" } else { "bad placeholder" };
                d.push(problem(format!("parameter `{name}`: {message}"), code, label));
            }
        }
    }
    if d.0.is_empty() { Ok(()) } else { Err(d) }
}

fn fill_value(v: &mut Value, values: &BTreeMap<String, String>, textual: bool) -> Result<(), (Code, String)> {
    match v {
        Value::Str(s) => {
            let pieces = split(s).map_err(|e| (Code::BadParamValue, e))?;
            if pieces.iter().all(|p| matches!(p, Piece::Text(_))) {
                return Ok(());
            }
            let missing: Vec<&str> = pieces
                .iter()
                .filter_map(|p| if let Piece::Name(n) = p { Some(*n) } else { None })
                .filter(|n| !values.contains_key(*n))
                .collect();
            if !missing.is_empty() {
                return Err((Code::PlaceholderUnfilled, format!("{} (give it a column in the cases table)", unfilled_message(missing))));
            }
            let filled = match pieces.as_slice() {
                [Piece::Name(n)] if !textual => {
                    let text = &values[*n];
                    Value::parse_cli(text.trim()).map_err(|e| (Code::BadParamValue, format!("`${{{n}}}` = {e}")))?
                }
                _ => Value::Str(
                    pieces
                        .iter()
                        .map(|p| match p {
                            Piece::Text(t) => *t,
                            Piece::Name(n) => values[*n].as_str(),
                        })
                        .collect(),
                ),
            };
            *v = filled;
            Ok(())
        }
        Value::List(items) => items.iter_mut().try_for_each(|i| fill_value(i, values, true)),
        Value::Table(t) => t.values_mut().try_for_each(|i| fill_value(i, values, true)),
        Value::Float(_) | Value::Int(_) | Value::Bool(_) => Ok(()),
    }
}

#[derive(Debug, PartialEq)]
enum Piece<'a> {
    Text(&'a str),
    Name(&'a str),
}

/// `a/${x}/b` → [Text("a/"), Name("x"), Text("/b")]. A name is a letter or
/// `_` followed by letters, digits and `_`.
fn split(s: &str) -> Result<Vec<Piece<'_>>, String> {
    let mut out = Vec::new();
    let mut rest = s;
    while let Some(at) = rest.find("${") {
        if at > 0 {
            out.push(Piece::Text(&rest[..at]));
        }
        let after = &rest[at + 2..];
        let end = after.find('}').ok_or_else(|| format!("`{s}`: `${{` without a closing `}}`"))?;
        let name = &after[..end];
        let valid = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !valid {
            return Err(format!("`${{{name}}}` is not a placeholder name (letters, digits and _, not starting with a digit)"));
        }
        out.push(Piece::Name(name));
        rest = &after[end + 1..];
    }
    if !rest.is_empty() {
        out.push(Piece::Text(rest));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_text_and_names() {
        assert_eq!(split("a/${x}/b").unwrap(), vec![Piece::Text("a/"), Piece::Name("x"), Piece::Text("/b")]);
        assert_eq!(split("${case}").unwrap(), vec![Piece::Name("case")]);
        assert_eq!(split("no placeholder $ {x}").unwrap(), vec![Piece::Text("no placeholder $ {x}")]);
        assert!(split("${x").is_err());
        assert!(split("${1x}").is_err());
        assert!(split("${}").is_err());
    }
}
