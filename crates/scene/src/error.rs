use std::path::{Path, PathBuf};

/// A scene (or camera path) file is unreadable, malformed or out of range.
///
/// Displays as `FILE: at JSON.PATH: message`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {}{message}", file.display(), if json_path.is_empty() { String::new() } else { format!("at {json_path}: ") })]
pub struct SceneError {
    /// The file.
    pub file: PathBuf,
    /// JSON path of the field, e.g. `materials.white.reflectance[1]`; empty for the whole file.
    pub json_path: String,
    /// What is wrong and how to fix it.
    pub message: String,
}

impl SceneError {
    /// A new error.
    pub fn new(file: &Path, json_path: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError { file: file.to_path_buf(), json_path: json_path.into(), message: message.into() }
    }
}
