//! Deserialization that keeps the JSON path of an error below a tagged or untagged value.
//!
//! serde's derive for internally tagged (`"type": ...`) and untagged enums buffers the content
//! and deserializes it again, which loses the path (`serde_path_to_error` then stops at
//! `surfaces[2]`) and, for untagged enums, the message ("did not match any variant"). These
//! enums are deserialized by hand instead: through a `serde_json::Value`, the variant's own
//! struct with path tracking, and an error message that carries the inner path behind a marker,
//! which [`join`] splices into the outer path.

use serde::de::{DeserializeOwned, Error as _};
use serde::{Deserialize, Deserializer};
use serde_json::Value;

/// Marks the start and end of an inner path inside an error message.
const MARK: char = '\u{1}';

/// An error inside a value: its path below the value, and the message.
pub(crate) struct Nested {
    path: String,
    msg: String,
}

impl Nested {
    pub(crate) fn new(path: impl Into<String>, msg: impl Into<String>) -> Self {
        Nested { path: path.into(), msg: msg.into() }
    }
    fn into_error<E: serde::de::Error>(self) -> E {
        E::custom(format!("{MARK}{}{MARK}{}", self.path, self.msg))
    }
}

/// Deserializes `v` into `T`, recording the path of any error inside it.
pub(crate) fn variant<T: DeserializeOwned>(v: Value) -> Result<T, Nested> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = e.path().to_string();
        Nested::new(if path == "." { String::new() } else { path }, e.into_inner().to_string())
    })
}

/// An internally tagged enum: `{"type": KIND, ...fields}`; `f` builds the variant of `KIND` from
/// the other fields.
pub(crate) fn deserialize<'de, D, T>(d: D, kinds: &[&str], f: impl FnOnce(&str, Value) -> Result<T, Nested>) -> Result<T, D::Error>
where
    D: Deserializer<'de>,
{
    let list = kinds.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ");
    let Value::Object(mut map) = Value::deserialize(d)? else {
        return Err(D::Error::custom(format!("expected an object with a `type` field, one of {list}")));
    };
    let kind = match map.remove("type") {
        Some(Value::String(s)) if kinds.contains(&s.as_str()) => s,
        Some(Value::String(s)) => return Err(Nested::new("type", format!("unknown variant `{s}`, expected one of {list}")).into_error()),
        Some(other) => return Err(Nested::new("type", format!("expected a string, one of {list}, got {other}")).into_error()),
        None => return Err(D::Error::custom(format!("missing field `type` (one of {list})"))),
    };
    f(&kind, Value::Object(map)).map_err(Nested::into_error)
}

/// Deserializes a `serde_json::Value` for a hand-written untagged enum.
pub(crate) fn value<'de, D: Deserializer<'de>>(d: D) -> Result<Value, D::Error> {
    Value::deserialize(d)
}

/// Turns a [`Nested`] into the deserializer's error.
pub(crate) fn fail<E: serde::de::Error>(n: Nested) -> E {
    n.into_error()
}

/// Splices inner paths carried in `msg` into `path`: `("surfaces[2]", "\u{1}placement.x\u{1}unknown
/// field")` becomes `("surfaces[2].placement.x", "unknown field")`.
pub(crate) fn join(mut path: String, mut msg: String) -> (String, String) {
    while let Some(rest) = msg.strip_prefix(MARK) {
        let Some(end) = rest.find(MARK) else { break };
        let inner = &rest[..end];
        if !inner.is_empty() {
            if !path.is_empty() && !inner.starts_with('[') {
                path.push('.');
            }
            path.push_str(inner);
        }
        msg = rest[end + MARK.len_utf8()..].to_string();
    }
    (path, msg)
}
