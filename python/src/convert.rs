//! Parameter values between Python and volgraph's [`Value`], and `--set`
//! assignments built from Python objects.

use std::collections::BTreeMap;

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use volgraph::value::Value;

/// A graph value as the Python value it reads as (float, int, bool, str,
/// list, dict).
pub fn value_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Float(f) => PyFloat::new(py, *f).into_any(),
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Str(s) => PyString::new(py, s).into_any(),
        Value::List(items) => PyList::new(py, items.iter().map(|x| value_to_py(py, x)).collect::<PyResult<Vec<_>>>()?)?.into_any(),
        Value::Table(entries) => {
            let d = PyDict::new(py);
            for (k, x) in entries {
                d.set_item(k, value_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A Python value as a graph value: bool, int, float, str, list/tuple,
/// dict with str keys, or anything with `tolist()` (NumPy arrays and
/// scalars) that gives one of those.
pub fn py_to_value(obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Bool(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(Value::Int(obj.extract()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(obj.extract()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::Str(s.to_str()?.to_string()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut entries = BTreeMap::new();
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| PyTypeError::new_err(format!("table keys must be str, not {}", type_name(&k))))?;
            entries.insert(key, py_to_value(&v)?);
        }
        return Ok(Value::Table(entries));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        return Ok(Value::List(obj.try_iter()?.map(|x| py_to_value(&x?)).collect::<PyResult<_>>()?));
    }
    if obj.hasattr("tolist")? {
        let plain = obj.call_method0("tolist")?;
        if !plain.is(obj) {
            return py_to_value(&plain);
        }
    }
    Err(PyTypeError::new_err(format!("{} is not a parameter value (bool, int, float, str, list, dict or a NumPy array)", type_name(obj))))
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "this object".into())
}

/// `name=value` with the value written in TOML syntax, so that volgraph's
/// `--set` parser reads back exactly `value`.
pub fn assignment(name: &str, value: &Bound<'_, PyAny>) -> PyResult<String> {
    let v = py_to_value(value)?;
    if name.contains('=') {
        return Err(PyValueError::new_err(format!(
            "`{name}` is a parameter name (NODE.PARAM, scene.KEY or camera.KEY), not an assignment"
        )));
    }
    Ok(format!("{}={v}", name.trim()))
}

/// The assignments a `set=` argument stands for: a dict of name → value, a
/// single `"NAME=VALUE"` string, or a list of them; `None` is none.
pub fn assignments(sets: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
    let Some(sets) = sets.filter(|s| !s.is_none()) else { return Ok(Vec::new()) };
    if let Ok(d) = sets.cast::<PyDict>() {
        return d
            .iter()
            .map(|(k, v)| {
                let name: String =
                    k.extract().map_err(|_| PyTypeError::new_err("set= keys must be str (NODE.PARAM, scene.KEY or camera.KEY)"))?;
                assignment(&name, &v)
            })
            .collect();
    }
    if let Ok(s) = sets.cast::<PyString>() {
        return Ok(vec![s.to_str()?.to_string()]);
    }
    sets.try_iter()
        .map_err(|_| PyTypeError::new_err("set= takes a dict of NAME: value, or a list of \"NAME=VALUE\" strings"))?
        .map(|x| x?.extract::<String>().map_err(|_| PyTypeError::new_err("set= list items must be \"NAME=VALUE\" strings")))
        .collect()
}
