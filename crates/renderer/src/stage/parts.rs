//! Frame ranges: `zonal-render --frames A..B --part P` renders a slice of a run (a farm task) and
//! `--combine P...` joins the part reports into the run's report, which is then the same as a
//! whole run's for the skip checks (same `input_hash` and `frame_hashes`).
//!
//! Frames are numbered over all views of the run in order (the scene's cameras, then its camera
//! paths, or the one `--cameras` file), each view's frames in order: frame `k` of a run with a
//! 1-frame camera and a 60-frame path is the camera for `k = 0` and path frame `k - 1` after.
//!
//! A combine renders nothing and refuses (naming the part and the frame) unless the parts' ranges
//! tile `0..frames` exactly, every part was made from the current inputs (its `input_hash` is the
//! run's), every frame's hash in its part is the frame's current hash, and every image is present.

use super::{frame_key, previous_report, write_report, Inputs, View, FRAMES_CURRENT};
use crate::{RenderArgs, RenderError, RenderSummary};
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;
use std::time::Instant;
use zonal_format::reports::{FrameNoise, FrameStats, RenderReport, StageReport};
use zonal_format::InputHash;
use zonal_scene::RenderSettings;

/// What a report needs beyond its frames.
pub(super) struct Context<'a> {
    pub args: &'a RenderArgs,
    pub scene: &'a zonal_scene::LoadedScene,
    pub inputs: &'a Inputs,
    pub views: &'a [View],
    pub settings: &'a RenderSettings,
    pub input_hash: InputHash,
    pub frames_total: usize,
    pub start: Instant,
}

/// What the frames of a report add up to: one run's, or the parts' summed by a combine.
pub(super) struct RunTotals {
    pub frames_rendered: usize,
    pub pixels: u64,
    pub rays: u64,
    pub edge_pixels: u64,
    pub full_edge_pixels: u64,
    pub setup_seconds: f64,
    pub render_seconds: f64,
    pub stats: BTreeMap<String, FrameStats>,
    pub noise: BTreeMap<String, FrameNoise>,
    /// `(what, why)` the scene did not need (besides `volume integration` and current frames).
    pub left_out: Vec<(String, String)>,
}

/// Parses `A..B` (the `--frames` flag).
pub fn parse_frames(text: &str) -> Result<Range<usize>, String> {
    let bad = || format!("--frames {text:?}: give a range A..B of frame numbers, e.g. --frames 0..10");
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let a: usize = a.trim().parse().map_err(|_| bad())?;
    let b: usize = b.trim().parse().map_err(|_| bad())?;
    Ok(a..b)
}

/// The frames this run renders: `--frames`, checked against the run's frame count, else all.
pub(super) fn range(args: &RenderArgs, total: usize) -> Result<Range<usize>, RenderError> {
    let Some(r) = &args.frames else { return Ok(0..total) };
    if r.start >= r.end || r.end > total {
        return Err(RenderError::Input(format!(
            "--frames {}..{}: need A < B <= {total} (this run has {total} frames, numbered over its views in order)",
            r.start, r.end
        )));
    }
    if args.part.is_none() {
        return Err(RenderError::Input("--frames needs --part FILE: the part report of the range (join the parts with --combine)".into()));
    }
    Ok(r.clone())
}

/// A part report as written by a `--frames` run.
struct Part {
    range: Range<usize>,
    report: StageReport<RenderReport>,
}

fn read_part(path: &Path, run_hash: &str) -> Result<Part, RenderError> {
    let bad = |why: String| RenderError::Input(format!("{}: {why}: rerun its zonal-render --frames task", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read the part report ({e})")))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(format!("not a JSON part report ({e})")))?;
    if value.get("stage").and_then(|s| s.as_str()) != Some("zonal-render") {
        return Err(bad("not a zonal-render report".into()));
    }
    let report: StageReport<RenderReport> = serde_json::from_value(value).map_err(|e| bad(format!("not a zonal-render part report ({e})")))?;
    let range = report.fields.frames_range.map(|[a, b]| a as usize..b as usize).ok_or_else(|| bad("no frames_range: it is a whole run's report, not a --frames part".into()))?;
    if report.fields.input_hash != run_hash {
        return Err(bad("it was rendered from other inputs (its input_hash is not this run's)".into()));
    }
    Ok(Part { range, report })
}

/// `--combine PART...`: checks the parts against the run and writes the run's report.
pub(super) fn combine(ctx: &Context, jobs: &[(usize, usize, InputHash)], present: &dyn Fn(usize, usize) -> bool) -> Result<RenderSummary, RenderError> {
    let args = ctx.args;
    let run_hash = ctx.input_hash.hex();
    let mut parts = vec![];
    for p in &args.combine {
        parts.push((p, read_part(p, &run_hash)?));
    }
    parts.sort_by_key(|(_, part)| (part.range.start, part.range.end));
    // The ranges must tile 0..frames.
    let mut next = 0;
    for (p, part) in &parts {
        if part.range.start != next {
            let what = if part.range.start > next { format!("frames {next}..{} are in no part", part.range.start) } else { format!("its frames {}..{} overlap another part's", part.range.start, part.range.end) };
            return Err(RenderError::Input(format!("{}: {what}: give every part of the run once", p.display())));
        }
        next = part.range.end;
    }
    if next != ctx.frames_total {
        return Err(RenderError::Input(format!("--combine: frames {next}..{} are in no part: give every part of the run once", ctx.frames_total)));
    }
    let mut tally = RunTotals { frames_rendered: 0, pixels: 0, rays: 0, edge_pixels: 0, full_edge_pixels: 0, setup_seconds: 0.0, render_seconds: 0.0, stats: BTreeMap::new(), noise: BTreeMap::new(), left_out: vec![] };
    let mut hashes = BTreeMap::new();
    // The report states the scene's ineffective settings itself: not copied from the parts.
    let ineffective: Vec<(String, String)> = zonal_scene::ineffective::for_render(&ctx.scene.scene).into_iter().map(|n| (n.field.to_string(), format!("does nothing: {}", n.why))).collect();
    for (p, part) in &parts {
        let v = &part.report;
        let (_, part_hashes) = previous_report(p).unwrap_or_default();
        for &(view, i, h) in &jobs[part.range.clone()] {
            let key = frame_key(&ctx.views[view].name, i);
            if part_hashes.get(&key) != Some(&h.hex()) {
                return Err(RenderError::Input(format!("{}: frame {key} has another hash than this run's: rerun its zonal-render --frames task", p.display())));
            }
            if !present(view, i) {
                return Err(RenderError::Input(format!("{}: frame {key}: an image is missing under {}: rerun its zonal-render --frames task", p.display(), args.images.display())));
            }
            hashes.insert(key, h.hex());
        }
        let f = &v.fields;
        tally.frames_rendered += f.frames_rendered as usize;
        tally.pixels += f.pixels;
        tally.rays += f.rays;
        tally.edge_pixels += f.edge_pixels;
        tally.full_edge_pixels += f.edge_pixels_full;
        tally.setup_seconds += f.setup_seconds;
        tally.render_seconds += f.render_seconds;
        tally.stats.extend(f.frame_stats.iter().map(|(k, x)| (k.clone(), x.clone())));
        tally.noise.extend(f.noise.iter().map(|(k, x)| (k.clone(), x.clone())));
        for lo in &v.left_out {
            let entry = (lo.what.clone(), lo.why.clone());
            if lo.why != FRAMES_CURRENT && lo.what != "volume integration" && !ineffective.contains(&entry) && !tally.left_out.contains(&entry) {
                tally.left_out.push(entry);
            }
        }
    }
    write_report(ctx, &args.report, None, hashes, &tally)?;
    log::info!("{}: {} parts joined, {} of {} frames rendered by them", args.report.display(), parts.len(), tally.frames_rendered, ctx.frames_total);
    Ok(RenderSummary { up_to_date: false, frames: ctx.frames_total, frames_rendered: tally.frames_rendered, pixels: tally.pixels, rays: tally.rays })
}
