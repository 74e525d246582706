//! The fuzz targets: what a stage does with a file of each kind, and their seed inputs.

use crate::mutate::{self, Rng};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The targets, in the order `make fuzz` runs them.
pub const TARGETS: [&str; 8] = ["scene", "camera_path", "obj", "vdb", "elements", "factors", "solution", "container"];
/// A target that fails on purpose (inputs `panic`, `alloc`, `hang`), to check the harness; not
/// part of the default list.
pub const SELFTEST: &str = "selftest";

/// A seed input with the size fields the mutator aims at.
pub struct Seed {
    /// Where it came from (file, or file#grid).
    #[allow(dead_code)]
    pub name: String,
    pub bytes: Vec<u8>,
    pub fields: Vec<(usize, u8)>,
}

/// The file extension a target's inputs are saved with.
pub fn ext(target: &str) -> &'static str {
    match target {
        "scene" | "camera_path" => "json",
        "obj" => "obj",
        "vdb" => "vdb",
        "elements" => "zel",
        "factors" => "zff",
        "solution" | "container" => "zsol",
        _ => "bin",
    }
}

/// Runs one input: `Ok(true)` accepted, `Ok(false)` refused with an error (the normal outcome of
/// a bad input), `Err` a finding that is not a crash (a panic caught by a reader's own guard).
/// Panics propagate to the caller, which records them.
pub fn run(target: &str, input: &[u8], dir: &Path) -> Result<bool, String> {
    let file = dir.join(format!("input.{}", ext(target)));
    std::fs::write(&file, input).map_err(|e| format!("harness: cannot write {}: {e}", file.display()))?;
    let ok = match target {
        "scene" => match std::str::from_utf8(input) {
            Err(_) => false,
            Ok(text) => match zonal_scene::LoadedScene::from_str(&file, text) {
                Ok(s) => s.views().is_ok(),
                Err(_) => false,
            },
        },
        "camera_path" => zonal_scene::load_camera_path(&file).is_ok(),
        "obj" => zonal_mesh::read_obj(&file, &zonal_scene::Placement::default()).is_ok(),
        "vdb" => return vdb(input),
        "elements" => match zonal_format::elements::read(&file, None) {
            Ok(f) => {
                let _ = zonal_format::elements::geometry_hash(&f.elements);
                true
            }
            Err(_) => false,
        },
        "factors" => match zonal_format::factors::Factors::open(&file, None) {
            Ok(f) => {
                let mut sum = 0.0f64;
                for m in 0..f.info.matrices as usize {
                    sum += f.g(m).iter().map(|&x| x as f64).sum::<f64>() + f.weight(m).iter().sum::<f64>() + f.escape(m).iter().sum::<f64>();
                }
                for b in 0..f.artifact.meta().bands.len() {
                    let _ = f.matrix_of_band(b);
                }
                let _ = f.settings();
                // Hierarchical factors: the solve's checks and one product through the operator.
                for m in 0..f.info.matrices as usize {
                    if let Ok(Some(op)) = zonal_solver::hierarchical::block_operator(&file, &f, m) {
                        let x = vec![1.0; op.n()];
                        let mut y = vec![0.0; op.n()];
                        op.apply(&x, &mut y);
                        sum += y.iter().sum::<f64>();
                    }
                }
                std::hint::black_box(sum);
                true
            }
            Err(_) => false,
        },
        "solution" => zonal_format::solution::read(&file, None).is_ok(),
        "container" => match zonal_format::Artifact::open(&file, None) {
            Ok(a) => {
                let _ = a.verify();
                for s in a.meta().sections.clone() {
                    let r = match s.dtype {
                        zonal_format::Dtype::F64 => a.f64s(&s.name, Some(&s.shape)).map(|v| v.len()),
                        zonal_format::Dtype::F32 => a.f32s(&s.name, Some(&s.shape)).map(|v| v.len()),
                        zonal_format::Dtype::U32 => a.u32s(&s.name, Some(&s.shape)).map(|v| v.len()),
                        zonal_format::Dtype::U8 => a.u8s(&s.name, Some(&s.shape)).map(|v| v.len()),
                    };
                    let _ = r;
                }
                let _ = a.info_field::<serde_json::Value>("patches");
                true
            }
            Err(_) => false,
        },
        // The harness's own check (tests/fuzz.rs): one input of each failure it must catch.
        "selftest" => match input {
            b"panic" => panic!("selftest: a panic"),
            b"alloc" => std::hint::black_box(vec![1u8; 1 << 40]).is_empty(),
            b"hang" => loop {
                std::thread::sleep(std::time::Duration::from_secs(1));
            },
            _ => true,
        },
        other => return Err(format!("harness: unknown target {other}")),
    };
    Ok(ok)
}

/// The VDB reader as zonal-voxelize uses it: open, then every scalar float grid read and sampled.
/// A vdb-rs panic caught by the reader's `catch_unwind` is a finding: our own walk should have
/// refused the file first.
fn vdb(input: &[u8]) -> Result<bool, String> {
    let mut f = match zonal_media::vdb::VdbFile::from_bytes(Path::new("input.vdb"), input.to_vec()) {
        Ok(f) => f,
        Err(e) => return guard_finding(e.to_string()).map(|_| false),
    };
    let mut ok = true;
    for g in f.grid_names() {
        let _ = f.grid_type(&g);
        match f.read_float_grid(&g) {
            Ok(grid) => {
                let s = grid.summary();
                let sampler = grid.sampler();
                let probe = grid.items.first().map_or([0; 3], |i| i.index);
                std::hint::black_box((s, sampler.get(probe)));
            }
            Err(e) => {
                guard_finding(e.to_string())?;
                ok = false;
            }
        }
    }
    Ok(ok)
}

fn guard_finding(msg: String) -> Result<(), String> {
    if msg.contains("(it panicked:") {
        Err(format!("vdb-rs panicked behind the guard: {msg}"))
    } else {
        Ok(())
    }
}

/// Makes the seed inputs of every target. `root` is the repository, `bins` the stage binaries
/// (the pipeline runs on a tiny scene to make real artifacts), `work` a scratch directory.
pub fn seeds(target: &str, root: &Path, bins: &Path, work: &Path) -> Result<Vec<Seed>> {
    let plain = |name: String, bytes: Vec<u8>| Seed { name, bytes, fields: Vec::new() };
    let mut out = Vec::new();
    match target {
        "scene" => {
            for p in sorted(&root.join("scenes"), "json")? {
                let b = std::fs::read(&p)?;
                if serde_json::from_slice::<serde_json::Value>(&b)?.get("bands").is_some() {
                    out.push(plain(p.display().to_string(), b));
                }
            }
        }
        "camera_path" => {
            for p in sorted(&root.join("scenes"), "json")? {
                let b = std::fs::read(&p)?;
                if serde_json::from_slice::<serde_json::Value>(&b)?.get("frames").is_some() {
                    out.push(plain(p.display().to_string(), b));
                }
            }
        }
        "obj" => {
            for (name, text) in OBJ_SEEDS {
                out.push(plain(name.to_string(), text.as_bytes().to_vec()));
            }
        }
        "vdb" => {
            let mut files = sorted(&root.join("tests/data/vdb"), "vdb")?;
            files.extend(sorted(&root.join("scenes/data"), "vdb")?);
            for p in files {
                let b = std::fs::read(&p)?;
                let layout = zonal_media::vdb_check::check_header(&b).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
                // One small file per grid (faster to read, so more inputs per second), and the
                // whole file.
                for g in &layout.grids {
                    let one = single_grid(&b, &layout, g).ok_or_else(|| anyhow::anyhow!("{}: grid {:?}: its descriptor lies outside the file; cannot cut it out as a seed", p.display(), g.name))?;
                    let fields = zonal_media::vdb_check::size_fields(&one);
                    out.push(Seed { name: format!("{}#{}", p.display(), g.name), bytes: one, fields });
                }
                let fields = zonal_media::vdb_check::size_fields(&b);
                out.push(Seed { name: p.display().to_string(), bytes: b, fields });
            }
        }
        "elements" | "factors" | "solution" | "container" => {
            let dir = pipeline(root, bins, work)?;
            let files: Vec<&str> = match target {
                "elements" => vec!["elements.zel"],
                "factors" => vec!["factors.zff", "factors-hierarchical.zff"],
                "solution" => vec!["solution-R.zsol", "solution-G.zsol"],
                _ => vec!["elements.zel", "factors.zff", "solution-B.zsol"],
            };
            for f in files {
                let p = dir.join(f);
                let b = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
                out.push(Seed { name: f.to_string(), bytes: b, fields: mutate::CONTAINER_FIELDS.to_vec() });
            }
        }
        other => bail!("unknown target {other:?}: the targets are {}", TARGETS.join(", ")),
    }
    if out.is_empty() {
        bail!("no seed inputs for target {target} under {}", root.display());
    }
    Ok(out)
}

/// One mutated input for `target`, fixed by `rng`.
pub fn mutate(target: &str, seeds: &[Seed], rng: &mut Rng) -> Vec<u8> {
    // Small VDB seeds (one grid) most of the time; whole files now and then.
    let s = rng.pick(seeds);
    let other = &rng.pick(seeds).bytes;
    let mut b = s.bytes.clone();
    let many = if rng.chance(0.7) { 1 } else { 4 };
    let rounds = 1 + rng.below(many);
    for _ in 0..rounds {
        match target {
            "scene" | "camera_path" => b = mutate::json(&b, rng),
            "obj" => b = mutate::obj(&b, rng),
            "vdb" => {
                if rng.chance(0.6) && mutate::field(&mut b, &s.fields, rng) {
                } else {
                    mutate::bytes(&mut b, other, rng)
                }
            }
            _ => mutate::container(&mut b, other, rng),
        }
    }
    b.truncate(16 << 20);
    b
}

/// A copy of a VDB file holding only grid `g`: the header, then `g`'s descriptor and data with
/// its offsets moved; `None` where the layout points outside `b`.
fn single_grid(b: &[u8], l: &zonal_media::vdb_check::Layout, g: &zonal_media::vdb_check::GridLayout) -> Option<Vec<u8>> {
    let head = l.grid_count_pos as usize;
    let start = g.descriptor_pos as usize;
    let end = l.grids.iter().find(|o| o.descriptor_pos > g.descriptor_pos).map_or(b.len(), |o| o.descriptor_pos as usize);
    let mut out = b.get(..head)?.to_vec();
    out.extend_from_slice(&1u32.to_le_bytes());
    let body = head + 4;
    let delta = body as i64 - start as i64;
    out.extend_from_slice(b.get(start..end)?);
    // The three offsets follow the three names.
    let mut at = body;
    for _ in 0..3 {
        let n = u32::from_le_bytes(out.get(at..at + 4)?.try_into().ok()?) as usize;
        at += 4 + n;
    }
    for k in 0..3 {
        let o = at + 8 * k;
        let v = u64::from_le_bytes(out.get(o..o + 8)?.try_into().ok()?) as i64 + delta;
        out.get_mut(o..o + 8)?.copy_from_slice(&(v as u64).to_le_bytes());
    }
    Some(out)
}

fn sorted(dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    Ok(v)
}

/// Runs voxelize, formfactors and solve on a tiny copy of cornell-fog (patches and zones of
/// 0.5 m, 64 rays per element) into `work/pipeline`, once.
fn pipeline(root: &Path, bins: &Path, work: &Path) -> Result<PathBuf> {
    let dir = work.join("pipeline");
    if dir.join("solution-B.zsol").exists() && dir.join("factors-hierarchical.zff").exists() {
        return Ok(dir);
    }
    std::fs::create_dir_all(&dir)?;
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(root.join("scenes/cornell-fog.json"))?)?;
    v["discretisation"] = serde_json::json!({"patch_size": 0.5, "zone_size": 0.5, "formfactors": {"rays_per_element": 64}});
    v["camera_paths"] = serde_json::json!([]);
    let scene = dir.join("scene.json");
    std::fs::write(&scene, serde_json::to_vec_pretty(&v)?)?;
    let s = |p: &str| dir.join(p).display().to_string();
    let sc = scene.display().to_string();
    let mut steps: Vec<(&str, Vec<String>)> = vec![
        ("zonal-voxelize", vec!["--scene".into(), sc.clone(), "-o".into(), s("elements.zel")]),
        ("zonal-formfactors", vec!["--scene".into(), sc.clone(), "--elements".into(), s("elements.zel"), "-o".into(), s("factors.zff")]),
        ("zonal-formfactors", vec!["--scene".into(), sc.clone(), "--elements".into(), s("elements.zel"), "-o".into(), s("factors-hierarchical.zff"), "--exchange".into(), "hierarchical".into()]),
    ];
    for band in ["R", "G", "B"] {
        steps.push(("zonal-solve", vec!["--scene".into(), sc.clone(), "--elements".into(), s("elements.zel"), "--factors".into(), s("factors.zff"), "--band".into(), band.into(), "-o".into(), s(&format!("solution-{band}.zsol"))]));
    }
    for (tool, args) in steps {
        let exe = bins.join(tool);
        if !exe.exists() {
            bail!("{} is not built: run `cargo build --release --workspace --bins` (the fuzzer makes its artifact seeds with the real stages), or pass --bin DIR", exe.display());
        }
        let o = std::process::Command::new(&exe).args(&args).arg("--quiet").output().with_context(|| format!("running {}", exe.display()))?;
        if !o.status.success() {
            bail!("{tool} failed on the seed scene {}: {}", scene.display(), String::from_utf8_lossy(&o.stderr).trim());
        }
    }
    Ok(dir)
}

const OBJ_SEEDS: [(&str, &str); 3] = [
    (
        "cube.obj",
        "# a unit cube of quads\no cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
         f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n",
    ),
    (
        "tri-normals.obj",
        "mtllib scene.mtl\no tri\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nusemtl white\ns 1\n\
         f 1/1/1 2/2/1 3/3/1\no second\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf -3//1 -2//1 -1//1\n",
    ),
    (
        "polygon-degenerate.obj",
        "g poly\nv 0 0 0\nv 2 0 0\nv 3 1 0\nv 2 2 0\nv 0 2 0\nv 1 1 0\nf 1 2 3 4 5\nf 1 2 2\nf 1 6 4\nl 1 2\np 3\n",
    ),
];
