//! The scenes the tests build: the shipped scenes as JSON, and the coarse cornell-fog box that the
//! Make-driven tests (pipeline, farm, reliability) share, written into a test's folder.

use crate::util::root;
use std::path::Path;

/// `scenes/<name>.json` as JSON (`name` without the extension).
pub fn shipped(name: &str) -> serde_json::Value {
    let p = root().join(format!("scenes/{name}.json"));
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// cornell-fog, coarse: 0.25 m patches and zones (145 elements), `rays` rays per element, the main
/// camera `size` x `size`; the camera paths as shipped.
pub fn coarse_fog(rays: u32, size: u32) -> serde_json::Value {
    let mut v = shipped("cornell-fog");
    v["discretisation"] = serde_json::json!({"patch_size": 0.25, "zone_size": 0.25, "formfactors": {"rays_per_element": rays}});
    v["cameras"][0]["width"] = size.into();
    v["cameras"][0]["height"] = size.into();
    v
}

/// Writes `v` pretty-printed to `dir/file`; returns that path.
pub fn write_pretty(dir: &Path, file: &str, v: &serde_json::Value) -> String {
    let p = dir.join(file);
    std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
    p.to_str().unwrap().to_string()
}
