//! Voxelize time for the reference scenes (blender-fire first): medians of 5 runs of the whole
//! stage (scene, hash, patches, zones, artifact and report), one JSON line per scene.
//! Run: `cargo bench -p zonal-voxelize`.
use std::path::Path;
use std::time::Instant;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = tempfile::tempdir().expect("temporary directory");
    for name in ["blender-fire", "cornell-fog", "cornell-thick-block", "cornell-clear"] {
        let o = zonal_voxelize::Options {
            scene: root.join(format!("scenes/{name}.json")),
            output: dir.path().join(format!("{name}.zel")),
            force: true,
            quiet: true,
        };
        let mut times = vec![];
        let mut last = serde_json::Value::Null;
        for _ in 0..5 {
            let t = Instant::now();
            match zonal_voxelize::run(&o) {
                Ok(zonal_voxelize::Outcome::Built(r)) => last = r,
                Ok(zonal_voxelize::Outcome::UpToDate) => unreachable!("forced"),
                Err(e) => panic!("{name}: {e:#}"),
            }
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        println!(
            "{}",
            serde_json::json!({"bench": "voxelize", "scene": name, "median_s": times[2], "min_s": times[0], "max_s": times[4],
                "patches": last["patches"], "zones": last["zones"], "kt_integral_defect": last["kt_integral_defect"]})
        );
    }
}
