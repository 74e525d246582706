//! zonal-inspect: print any artifact's header (`--json` for JSON), verify its checksum, check a
//! scene file, or print the JSON Schemas of the scene and camera-path formats.
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use zonal_format::Artifact;

/// Print an artifact's header, verify it, print a stage report, or check a scene file.
#[derive(Parser)]
#[command(name = "zonal-inspect", version, about)]
struct Args {
    /// An artifact (ELEMENTS, FACTORS, SOLUTION, BAKE), a stage report (.report.json) or a scene file (.json).
    file: Option<PathBuf>,
    /// Print as JSON (artifacts: the header and metadata).
    #[arg(long)]
    json: bool,
    /// Also read all data and check the CRC.
    #[arg(long)]
    verify: bool,
    /// With a scene FILE: print its band names, space-separated (for the Makefile).
    #[arg(long, conflicts_with_all = ["json", "verify", "files"])]
    bands: bool,
    /// With a scene FILE: print the files it refers to (OBJ, VDB, camera paths), resolved against
    /// the scene's folder, space-separated (for the Makefile's dependencies).
    #[arg(long, conflicts_with_all = ["json", "verify"])]
    files: bool,
    /// With a scene FILE: print its render mode (`flat`, `smooth`, `hybrid`, `baked`; for the
    /// Makefile, which bakes only for `baked`).
    #[arg(long, conflicts_with_all = ["json", "verify", "files", "bands"])]
    render_mode: bool,
    /// Print the scene format's JSON Schema and exit.
    #[arg(long, conflicts_with = "file")]
    scene_schema: bool,
    /// Print the camera-path file's JSON Schema and exit.
    #[arg(long, conflicts_with = "file")]
    camera_path_schema: bool,
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-inspect", run)
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    if args.scene_schema {
        print!("{}", zonal_scene::scene_schema());
        return Ok(());
    }
    if args.camera_path_schema {
        print!("{}", zonal_scene::camera_path_schema());
        return Ok(());
    }
    let Some(file) = args.file else { anyhow::bail!("give a FILE to inspect (an artifact or a scene .json); see --help") };
    if file.to_string_lossy().ends_with(".report.json") {
        // A stage report: check the fields every report has, then print it.
        let text = std::fs::read_to_string(&file).with_context(|| format!("{}: cannot read", file.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", file.display()))?;
        for key in ["stage", "seconds", "left_out"] {
            if v.get(key).is_none() {
                anyhow::bail!("{}: not a zonal stage report: it has no `{key}` field (schemas/report.schema.json)", file.display());
            }
        }
        if args.json {
            println!("{}", serde_json::to_string_pretty(&v).context("formatting JSON")?);
        } else {
            println!("{}: report of {} ({} s)", file.display(), v["stage"].as_str().unwrap_or("?"), v["seconds"]);
            for item in v["left_out"].as_array().into_iter().flatten() {
                println!("  left out: {}: {}", item["what"].as_str().unwrap_or("?"), item["why"].as_str().unwrap_or("?"));
            }
            if let Some(map) = v.as_object() {
                for (k, val) in map.iter().filter(|(k, _)| !["stage", "seconds", "left_out"].contains(&k.as_str())) {
                    let t = val.to_string();
                    println!("  {k:<28} {}", if t.len() > 100 { format!("{}...", &t[..100]) } else { t });
                }
            }
        }
        return Ok(());
    }
    if args.render_mode {
        let s = zonal_scene::LoadedScene::load(&file)?;
        println!("{}", serde_json::to_value(s.scene.discretisation.render.mode).context("the mode")?.as_str().unwrap_or_default());
        return Ok(());
    }
    if args.bands || args.files {
        let s = zonal_scene::LoadedScene::load(&file)?;
        let words: Vec<String> = if args.bands { s.band_names() } else { referenced(&s).iter().map(|p| p.display().to_string()).collect() };
        if let Some(w) = words.iter().find(|w| w.contains(char::is_whitespace)) {
            anyhow::bail!("{}: {w:?} contains white space, which Make cannot list: rename it", file.display());
        }
        println!("{}", words.join(" "));
        return Ok(());
    }
    if file.extension().is_some_and(|e| e == "json") {
        let s = zonal_scene::LoadedScene::load(&file)?;
        let views = s.views()?;
        let frames: usize = views.iter().map(|(_, f)| f.len()).sum();
        if args.json {
            println!("{}", serde_json::json!({"scene": file, "valid": true, "bands": s.band_names(), "surfaces": s.scene.surfaces.len(), "media": s.scene.media.len(), "views": views.len(), "frames": frames}));
        } else {
            println!("{}: valid scene: {} bands {:?}, {} surfaces, {} media, {} views ({} frames)", file.display(), s.band_count(), s.band_names(), s.scene.surfaces.len(), s.scene.media.len(), views.len(), frames);
        }
        return Ok(());
    }
    let a = Artifact::open(&file, None)?;
    if args.verify {
        a.verify()?;
    }
    let m = a.meta();
    if args.json {
        let v = serde_json::json!({
            "file": file, "kind": m.kind, "version": m.version, "writer": m.writer, "input_hash": m.input_hash,
            "bands": m.bands, "crc32": a.crc(), "verified": args.verify, "sections": m.sections, "info": m.info,
        });
        println!("{}", serde_json::to_string_pretty(&v).context("formatting JSON")?);
    } else {
        println!("{}: {} artifact, format version {}", file.display(), m.kind, m.version);
        println!("  written by   {}", m.writer);
        println!("  input hash   {}", m.input_hash);
        println!("  bands        {}", m.bands.join(", "));
        println!("  data crc32   {:#010x}{}", a.crc(), if args.verify { " (verified)" } else { "" });
        println!("  sections");
        for s in &m.sections {
            println!("    {:<20} {:?} {:?} at {} ({} bytes)", s.name, s.dtype, s.shape, s.offset, s.bytes);
        }
        println!("  info         {}", serde_json::to_string(&m.info).context("formatting JSON")?);
    }
    Ok(())
}

/// The files a scene refers to: the OBJ and VDB files its elements hash
/// (`zonal_cli::inputs::referenced_files`), then its camera-path files, resolved against the
/// scene's folder.
fn referenced(s: &zonal_scene::LoadedScene) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = zonal_cli::inputs::referenced_files(s).into_iter().map(|(_, p)| p).collect();
    out.extend(s.scene.camera_paths.iter().filter_map(|c| c.file.as_ref()).map(|f| s.resolve(f)));
    out
}
