//! The `zonal-reference` stage: reference images (mean and per-pixel standard error) for every
//! view of a scene, optional element radiosity estimates, and the report. Field list:
//! `schemas/reference-report.md`.
//!
//! The medium traced is the scene's own ([`zonal_media::FineMedium::from_scene`]: homogeneous
//! boxes exactly, VDB media voxel by voxel at their own size), not the zone grid of the elements
//! file; the patches are the elements file's. The report says so (`"medium": "scene (own
//! resolution)"`) and gives `medium_stats`: `voxels` kept, `cells` of the dense voxel grids,
//! world `bounds`, `kt_integral` per band (m^2) and the `seconds` it took to read.

use crate::render::{element_radiosities, render_frame, ElementEstimate};
use crate::world::World;
use std::path::{Path, PathBuf};
use std::time::Instant;
use zonal_format::reports::{ReferenceFrame, ReferenceMedium, ReferenceRadiosity, ReferenceReport};
use zonal_image::camera::PinholeCamera;
use zonal_image::files::{exr_bytes, frame_path, write_file};
use zonal_image::ImageError;
use zonal_scene::{Camera, LoadedScene};

/// Why the reference failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReferenceError {
    /// Inputs that disagree or are out of range; the message names the field and the fix.
    #[error("{0}")]
    Input(String),
    /// The scene or camera path file.
    #[error(transparent)]
    Scene(#[from] zonal_scene::SceneError),
    /// The elements artifact.
    #[error(transparent)]
    Format(#[from] zonal_format::FormatError),
    /// Reading the scene's media.
    #[error(transparent)]
    Media(#[from] zonal_media::MediaError),
    /// Writing an image.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// Writing a file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// Which elements to estimate radiosities for.
#[derive(Clone, Debug, PartialEq)]
pub enum Selection {
    /// Every patch and zone.
    All,
    /// Every patch.
    Patches,
    /// Every zone.
    Zones,
    /// Global element indices.
    List(Vec<usize>),
}

impl std::str::FromStr for Selection {
    type Err = String;
    /// `all`, `patches`, `zones`, or a comma-separated list of global element indices and
    /// half-open ranges `A..B`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "all" => return Ok(Selection::All),
            "patches" => return Ok(Selection::Patches),
            "zones" => return Ok(Selection::Zones),
            _ => {}
        }
        let mut v = vec![];
        for part in s.split(',').map(str::trim) {
            let bad = || format!("`{part}` is not an element index or range A..B (or use all, patches, zones)");
            if let Some((a, b)) = part.split_once("..") {
                let a: usize = a.parse().map_err(|_| bad())?;
                let b: usize = b.parse().map_err(|_| bad())?;
                v.extend(a..b);
            } else {
                v.push(part.parse().map_err(|_| bad())?);
            }
        }
        Ok(Selection::List(v))
    }
}

/// The stage's settings: zonal-reference's flags (`zonal-reference --help`, parsed by the tool).
#[derive(Clone, Debug)]
pub struct ReferenceArgs {
    /// The scene file (cameras and camera paths).
    pub scene: PathBuf,
    /// The ELEMENTS artifact (zonal-voxelize): the patches and zone grid traced.
    pub elements: PathBuf,
    /// Root of the image folders: IMAGES/<view>/NNNN.exr and NNNN.stderr.exr.
    pub images: PathBuf,
    /// Samples per pixel (at least 2).
    pub spp: u32,
    /// Render only this camera path file.
    pub cameras: Option<PathBuf>,
    /// The report file (default IMAGES/reference.report.json).
    pub report: Option<PathBuf>,
    /// Random seed; a run is deterministic for a seed.
    pub seed: u64,
    /// No progress bar.
    pub quiet: bool,
    /// Render no images (with --radiosity: only element radiosities).
    pub no_images: bool,
    /// Estimate element radiosities into this JSON file.
    pub radiosity: Option<PathBuf>,
    /// Samples per element for --radiosity.
    pub radiosity_samples: u32,
    /// Elements for --radiosity: all, patches, zones, or indices and ranges A..B, comma-separated.
    pub radiosity_elements: Selection,
}

/// What one run did.
#[derive(Clone, Debug)]
pub struct ReferenceSummary {
    /// The report written.
    pub report: PathBuf,
    /// The report's JSON.
    pub json: serde_json::Value,
}

fn views(scene: &LoadedScene, cameras: Option<&Path>) -> Result<Vec<(String, Vec<Camera>)>, ReferenceError> {
    Ok(match cameras {
        Some(p) => {
            let f = zonal_scene::load_camera_path(p)?;
            vec![(f.name, f.frames)]
        }
        None => scene.views()?,
    })
}

/// Runs the stage.
pub fn run(a: &ReferenceArgs) -> Result<ReferenceSummary, ReferenceError> {
    let start = Instant::now();
    if a.spp < 2 && !a.no_images {
        return Err(ReferenceError::Input(format!("--spp {}: give at least 2 samples per pixel (the standard error needs two)", a.spp)));
    }
    let scene = LoadedScene::load(&a.scene)?;
    let ef = zonal_format::elements::read(&a.elements, None)?;
    zonal_stage::inputs::check_elements(&scene, &ef).map_err(|e| ReferenceError::Input(format!("{e:#}")))?;
    let e = ef.elements;
    if e.bands != scene.band_names() {
        return Err(ReferenceError::Input(format!(
            "{}: bands {:?} differ from the scene's {:?} ({}): re-run zonal-voxelize on this scene",
            a.elements.display(),
            e.bands,
            scene.band_names(),
            a.scene.display()
        )));
    }
    let nb = e.band_count();
    // The media as the scene gives them (VDB voxels at their own size), not the zones.
    let t_medium = Instant::now();
    let medium = zonal_media::FineMedium::from_scene(&scene)?;
    let medium_seconds = t_medium.elapsed().as_secs_f64();
    let medium_stats = ReferenceMedium {
        voxels: medium.voxel_count(),
        cells: medium.cell_count(),
        bounds: medium.bounds().map(|(lo, hi)| [lo.to_array(), hi.to_array()]),
        kt_integral: medium.kt_integral(),
        seconds: medium_seconds,
    };
    let world = World::with_medium(e, medium);
    let mut report = zonal_format::report::Report::new("zonal-reference");
    // Images.
    let render_start = Instant::now();
    let mut frame_reports = vec![];
    let mut se_sum = vec![0.0; nb];
    let mut l_sum = vec![0.0; nb];
    let mut pixels = 0u64;
    if !a.no_images {
        let vs = views(&scene, a.cameras.as_deref())?;
        let total: u64 = vs.iter().flat_map(|(_, f)| f).map(|c| c.width as u64 * c.height as u64).sum();
        let budget = zonal_stage::memory_budget().map_err(|e| ReferenceError::Input(format!("{e:#}")))?;
        let whence = a.cameras.as_deref().unwrap_or(&scene.path);
        for (name, frames) in &vs {
            for (fi, c) in frames.iter().enumerate() {
                zonal_image::files::check_frame_memory(c.width, c.height, nb, &budget, &format!("{}: view {name:?} frame {fi}", whence.display())).map_err(|e| ReferenceError::Input(e.to_string()))?;
            }
        }
        let pb = zonal_stage::progress(total, "reference", a.quiet);
        let tick = |n: u64| pb.inc(n);
        for (vi, (name, frames)) in vs.iter().enumerate() {
            for (fi, c) in frames.iter().enumerate() {
                let cam = PinholeCamera::new(c).ok_or_else(|| ReferenceError::Input(format!("view {name} frame {fi}: degenerate camera (eye on look_at, up along the view, or an empty image)")))?;
                let t0 = Instant::now();
                let f = render_frame(&world, &cam, a.spp, a.seed, [vi as u64, fi as u64], &tick);
                let secs = t0.elapsed().as_secs_f64();
                let path = frame_path(&a.images, name, fi, "exr");
                write_file(&path, &exr_bytes(&f.mean, &world.elements.bands)?)?;
                let spath = frame_path(&a.images, name, fi, "stderr.exr");
                write_file(&spath, &exr_bytes(&f.stderr, &world.elements.bands)?)?;
                let mse = f.mean_stderr();
                let px = (f.mean.width as u64) * (f.mean.height as u64);
                let ml: Vec<f64> = (0..nb).map(|b| f.mean.pixels.iter().skip(b).step_by(nb).map(|&v| v as f64).sum::<f64>() / px as f64).collect();
                for b in 0..nb {
                    se_sum[b] += mse[b] * px as f64;
                    l_sum[b] += ml[b] * px as f64;
                }
                pixels += px;
                frame_reports.push(ReferenceFrame { view: name.clone(), frame: fi as u64, image: path.display().to_string(), stderr_image: spath.display().to_string(), seconds: secs, mean_radiance: ml, mean_standard_error: mse });
            }
        }
        pb.finish_and_clear();
    } else {
        report.left_out("images", "--no-images");
    }
    let render_seconds = render_start.elapsed().as_secs_f64();
    let px = pixels.max(1) as f64;
    let mse: Vec<f64> = se_sum.iter().map(|s| s / px).collect();
    let mut fields = ReferenceReport {
        scene: a.scene.display().to_string(),
        elements: a.elements.display().to_string(),
        seed: a.seed,
        bands: world.elements.bands.clone(),
        medium: "scene (own resolution)".into(),
        medium_stats,
        estimator: "path tracing: regular tracking through the scene's media at their own resolution (homogeneous boxes exactly, VDB voxels at their own size), collision estimator, NEE to emitting patches with MIS (balance heuristic), Russian roulette".into(),
        band_groups: world.groups.iter().map(|g| g.bands.iter().map(|&b| b as u64).collect()).collect(),
        samples_per_pixel: a.spp as u64,
        frames: frame_reports,
        pixels,
        render_seconds,
        mean_radiance: l_sum.iter().map(|s| s / px).collect(),
        mean_standard_error_all: mse.iter().sum::<f64>() / nb.max(1) as f64,
        mean_standard_error: mse,
        radiosity: None,
    };
    // Element radiosities.
    if let Some(out) = &a.radiosity {
        let n = world.elements.element_count();
        let (p, z) = (world.elements.patch_count(), world.elements.zone_count());
        let list: Vec<usize> = match &a.radiosity_elements {
            Selection::All => (0..n).collect(),
            Selection::Patches => (0..p).collect(),
            Selection::Zones => (p..p + z).collect(),
            Selection::List(v) => v.clone(),
        };
        if let Some(bad) = list.iter().find(|&&el| el >= n) {
            return Err(ReferenceError::Input(format!("--radiosity-elements: element {bad} does not exist ({p} patches and {z} zones: indices 0..{n})")));
        }
        if a.radiosity_samples < 2 {
            return Err(ReferenceError::Input("--radiosity-samples: give at least 2 samples per element".into()));
        }
        let t0 = Instant::now();
        let pb = zonal_stage::progress(list.len() as u64, "radiosity", a.quiet);
        let est: Vec<ElementEstimate> = element_radiosities(&world, &list, a.radiosity_samples, a.seed, &|k| pb.inc(k));
        pb.finish_and_clear();
        let secs = t0.elapsed().as_secs_f64();
        let doc = serde_json::json!({"bands": world.elements.bands, "samples": a.radiosity_samples, "seed": a.seed, "seconds": secs, "elements": est});
        let mut text = serde_json::to_string_pretty(&doc).expect("plain data");
        text.push('\n');
        zonal_format::atomic::write_bytes_atomic(out, text.as_bytes()).map_err(|source| ReferenceError::Io { path: out.clone(), source })?;
        fields.radiosity = Some(ReferenceRadiosity { file: out.display().to_string(), samples: a.radiosity_samples as u64, elements: list.len() as u64, seconds: secs });
    } else {
        report.left_out("radiosity", "no --radiosity FILE given");
    }
    let report_path = a.report.clone().unwrap_or_else(|| a.images.join("reference.report.json"));
    report.fields(&fields);
    let secs = start.elapsed().as_secs_f64();
    let json = report.to_json(secs);
    let mut text = serde_json::to_string_pretty(&json).expect("plain data");
    text.push('\n');
    zonal_format::atomic::write_bytes_atomic(&report_path, text.as_bytes()).map_err(|source| ReferenceError::Io { path: report_path.clone(), source })?;
    Ok(ReferenceSummary { report: report_path, json })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selections_parse() {
        assert_eq!("all".parse::<Selection>(), Ok(Selection::All));
        assert_eq!("3, 5..8".parse::<Selection>(), Ok(Selection::List(vec![3, 5, 6, 7])));
        let e = "p3".parse::<Selection>().unwrap_err();
        assert!(e.contains("`p3` is not an element index"), "{e}");
    }
}
