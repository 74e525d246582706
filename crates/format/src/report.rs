//! The JSON report beside every artifact: `<artifact>.report.json`. Schema: `schemas/report.schema.json`.
//!
//! Every report has `"stage"`, `"seconds"`, `"max_rss_bytes"` and `"left_out"` (what the scene did
//! not need, with the reason); each stage adds its own fields, one typed struct per stage
//! ([`crate::reports`]), through [`Report::fields`].

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One thing a stage skipped because the scene did not need it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct LeftOut {
    /// What was skipped.
    pub what: String,
    /// Why.
    pub why: String,
}

/// A stage report under construction.
#[derive(Clone, Debug)]
pub struct Report {
    fields: serde_json::Map<String, serde_json::Value>,
    left_out: Vec<LeftOut>,
}

/// The report path of an artifact.
pub fn report_path(artifact: &Path) -> PathBuf {
    let mut s = artifact.as_os_str().to_owned();
    s.push(".report.json");
    PathBuf::from(s)
}

/// The process's peak resident set size in bytes (`VmHWM:` of `/proc/self/status`, kB x 1024),
/// or `None` where that cannot be read.
pub fn max_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_vm_hwm(&status)
}

fn parse_vm_hwm(status: &str) -> Option<u64> {
    let line = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?;
    let kb: u64 = line.trim().strip_suffix("kB")?.trim().parse().ok()?;
    kb.checked_mul(1024)
}

impl Report {
    /// A report for `stage` (the tool's name).
    pub fn new(stage: &str) -> Self {
        let mut fields = serde_json::Map::new();
        fields.insert("stage".into(), stage.into());
        Report { fields, left_out: vec![] }
    }
    /// Sets one field by name (tests; a stage sets its fields typed, through [`Report::fields`]).
    pub fn set(&mut self, key: &str, value: impl Serialize) -> &mut Self {
        self.fields.insert(key.into(), serde_json::to_value(value).expect("plain data"));
        self
    }
    /// Sets the stage's own fields: every field of `fields` (a struct of [`crate::reports`]), at
    /// the top level of the report.
    pub fn fields<T: Serialize>(&mut self, fields: &T) -> &mut Self {
        if let serde_json::Value::Object(m) = serde_json::to_value(fields).expect("report fields are plain data") {
            self.fields.extend(m);
        }
        self
    }
    /// Records something left out.
    pub fn left_out(&mut self, what: impl Into<String>, why: impl Into<String>) -> &mut Self {
        self.left_out.push(LeftOut { what: what.into(), why: why.into() });
        self
    }
    /// The report as JSON, with `seconds` and `max_rss_bytes` (read now).
    pub fn to_json(&self, seconds: f64) -> serde_json::Value {
        let mut f = self.fields.clone();
        f.insert("seconds".into(), seconds.into());
        f.insert("max_rss_bytes".into(), max_rss_bytes().into());
        f.insert("left_out".into(), serde_json::to_value(&self.left_out).expect("plain data"));
        serde_json::Value::Object(f)
    }
    /// Writes the report beside `artifact` (atomically), then commits the artifact (gives it the
    /// report's time: [`crate::atomic`]'s protocol), and returns the report's path.
    pub fn write(&self, artifact: &Path, seconds: f64) -> std::io::Result<PathBuf> {
        let p = report_path(artifact);
        let mut text = serde_json::to_string_pretty(&self.to_json(seconds)).expect("plain data");
        text.push('\n');
        crate::atomic::write_bytes_atomic(&p, text.as_bytes())?;
        crate::atomic::commit(artifact).map_err(|e| std::io::Error::new(e.kind(), format!("{}: cannot set its time: {e}", artifact.display())))?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn peak_rss_is_read_from_vm_hwm() {
        assert_eq!(super::parse_vm_hwm("Name:\tx\nVmPeak:\t  100 kB\nVmHWM:\t    2048 kB\nVmRSS:\t 1 kB\n"), Some(2048 * 1024));
        assert_eq!(super::parse_vm_hwm("Name:\tx\n"), None);
        assert_eq!(super::parse_vm_hwm("VmHWM:\t 12 MB\n"), None);
        if cfg!(target_os = "linux") {
            assert!(super::max_rss_bytes().is_some_and(|b| b > 0));
        }
        let j = super::Report::new("t").to_json(1.0);
        assert!(j.get("max_rss_bytes").is_some());
    }
}
