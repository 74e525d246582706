//! zonal-compare: how far an image is from a reference, and where the error lives.
//!
//! `zonal-compare IMAGE.exr REFERENCE.exr [--stderr REFERENCE.stderr.exr] [--block 8]
//! [--json FILE] [--error-image FILE.png] [--error-scale 0.1] [--quiet]`
//!
//! Reads two EXR images of the same size and channel (band) names, as zonal-render and
//! zonal-reference write them, and measures the block and pixel relMAE, relRMSE, bias, the
//! reference's own noise (with `--stderr`), a 4 x 4 grid of regions and the worst blocks
//! (definitions in `metrics.rs`). An alpha channel (`A`, as Cycles' RGBA EXRs have) is
//! ignored in either file, and the summary and `--json` say so. Prints a short summary unless `--quiet`; `--json` writes
//! everything (the fields are listed in tools/zonal-compare/README.md); `--error-image` writes
//! the signed relative error per pixel as an 8-bit PNG (blue too dark, white exact, red too
//! bright, saturating at `+-error-scale`). Exit codes: 0 ok, 2 error (unreadable file, size or
//! channel mismatch, a non-finite value, a negative standard error).
use anyhow::{bail, Context, Result};
use clap::Parser;
use zonal_image::metrics::{self, Comparison, Image};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// How far an image is from a reference, and where the error lives.
///
/// An alpha channel `A` (Cycles writes RGBA EXRs) is ignored in any of the files; the summary and
/// `--json` (`ignored_channels`) name the files it was dropped from.
#[derive(Parser)]
#[command(name = "zonal-compare", version, about, long_about)]
struct Args {
    /// The image to judge (EXR, one channel per band; an alpha channel A is ignored).
    image: PathBuf,
    /// The reference (EXR with the same size and channel names; an alpha channel A is ignored,
    /// so a Cycles RGBA render compares with zonal's R, G, B).
    reference: PathBuf,
    /// The reference's per-pixel standard errors (zonal-reference's NNNN.stderr.exr).
    #[arg(long)]
    stderr: Option<PathBuf>,
    /// Block size in pixels for the block relMAE and the worst blocks.
    #[arg(long, default_value_t = 8)]
    block: usize,
    /// Writes every measure as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Writes the signed relative error per pixel as a PNG (blue too dark, red too bright).
    #[arg(long)]
    error_image: Option<PathBuf>,
    /// The error image shows each block's signed relative error (the error the block relMAE
    /// measures, without the pixel noise) instead of each pixel's.
    #[arg(long, requires = "error_image")]
    error_blocks: bool,
    /// The relative error at which the error image saturates.
    #[arg(long, default_value_t = 0.1)]
    error_scale: f64,
    /// No summary on stdout.
    #[arg(long)]
    quiet: bool,
}

/// The name of the channel that is alpha, not a band (Cycles' RGBA EXRs), and never compared.
const ALPHA: &str = "A";

/// Reads an EXR into planes in the file's channel order (sorted by name), refusing non-finite
/// values (and negative ones where `nonnegative`). An alpha channel is dropped (and listed in
/// `ignored`) unless it is the only channel.
fn read(path: &Path, what: &str, nonnegative: bool, ignored: &mut Vec<serde_json::Value>) -> Result<Image> {
    let (w, h, channels) = zonal_image::files::read_exr(path).with_context(|| format!("cannot read the {what}"))?;
    let (w, h) = (w as usize, h as usize);
    if w == 0 || h == 0 || channels.is_empty() {
        bail!("{}: the {what} has no pixels or no channels ({w}x{h}, {} channels)", path.display(), channels.len());
    }
    let mut img = Image { width: w, height: h, bands: vec![], planes: vec![] };
    let only_alpha = channels.iter().all(|(n, _)| n == ALPHA);
    for (name, values) in channels {
        if name == ALPHA && !only_alpha {
            ignored.push(serde_json::json!({"file": path, "channel": name, "why": "alpha, not a band"}));
            continue;
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite() || (nonnegative && *v < 0.0)) {
            bail!("{}: channel {name} at pixel ({}, {}) is {}: the {what} must be finite{}", path.display(), i % w, i / w, values[i], if nonnegative { " and not negative" } else { "" });
        }
        img.bands.push(name);
        img.planes.push(values);
    }
    Ok(img)
}

/// Refuses `img` (from `path`) unless it has the reference's size and channels.
fn check_matches(img: &Image, path: &Path, what: &str, r: &Image, rpath: &Path) -> Result<()> {
    if (img.width, img.height) != (r.width, r.height) {
        bail!("{}: the {what} is {}x{} pixels but the reference {} is {}x{}", path.display(), img.width, img.height, rpath.display(), r.width, r.height);
    }
    if img.bands != r.bands {
        bail!("{}: the {what} has channels [{}] but the reference {} has [{}]", path.display(), img.bands.join(", "), rpath.display(), r.bands.join(", "));
    }
    Ok(())
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.3} %", 100.0 * x)
    } else {
        "n/a (reference is zero)".into()
    }
}

fn signed_pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:+.3} %", 100.0 * x)
    } else {
        "n/a".into()
    }
}

fn summary(a: &Args, m: &Comparison) -> String {
    let mut s = format!("{} vs {} ({}x{}, bands {}, {}x{} blocks)\n", a.image.display(), a.reference.display(), m.width, m.height, m.bands.join(" "), m.block_size, m.block_size);
    let bands = |f: &dyn Fn(usize) -> f64| m.per_band.iter().enumerate().map(|(i, b)| format!("{} {}", b.band, pct(f(i)))).collect::<Vec<_>>().join(", ");
    s += &format!("block relMAE  {}  ({})\n", pct(m.block_rel_mae), bands(&|i| m.per_band[i].block_rel_mae));
    s += &format!("pixel relMAE  {}  ({})\n", pct(m.pixel_rel_mae), bands(&|i| m.per_band[i].pixel_rel_mae));
    s += &format!("relRMSE       {}", pct(m.rel_rmse));
    if let Some(n) = &m.noise {
        s += &format!(" (noise-corrected {})", pct(n.rel_rmse_corrected));
    }
    s += &format!(", bias {}\n", signed_pct(m.bias));
    match &m.noise {
        Some(n) => s += &format!("reference noise: block relMAE {}, pixel relMAE {} (an exact image would show these)\n", pct(n.block_rel_mae), pct(n.pixel_rel_mae)),
        None => s += "reference noise: unknown (give --stderr)\n",
    }
    let mut worst: Vec<_> = m.regions.iter().filter(|r| r.share > 0.0).collect();
    worst.sort_by(|p, q| q.share.total_cmp(&p.share));
    if worst.is_empty() {
        s += "worst regions: none (no error)\n";
    } else {
        s += "worst regions (4x4 grid):\n";
        for r in worst.iter().take(3) {
            s += &format!("  row {} col {} (x {}..{}, y {}..{}): {:.1} % of the block error, signed {}\n", r.row, r.col, r.x0, r.x1, r.y0, r.y1, 100.0 * r.share, signed_pct(r.rel_error));
        }
    }
    s
}

/// The error image: one RGB pixel per pixel, colours from `metrics::diverging_rgb`; the pixel's
/// own error, or its block's (`block`).
fn error_png(a: &Image, b: &Image, scale: f64, block: Option<usize>) -> Result<Vec<u8>> {
    let e = match block {
        Some(size) => metrics::block_rel_error(a, b, size),
        None => metrics::pixel_rel_error(a, b),
    };
    let rgb: Vec<u8> = e.into_iter().flat_map(|e| metrics::diverging_rgb(e, scale)).collect();
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, b.width as u32, b.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().context("encoding the error image")?;
        w.write_image_data(&rgb).context("encoding the error image")?;
        w.finish().context("encoding the error image")?;
    }
    Ok(out)
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("{}: cannot create the folder", d.display()))?;
    }
    zonal_image::files::write_file(path, bytes)?;
    Ok(())
}

fn run(a: &Args) -> Result<()> {
    if a.block == 0 {
        bail!("--block must be at least 1 pixel");
    }
    if !(a.error_scale > 0.0 && a.error_scale.is_finite()) {
        bail!("--error-scale must be a positive number (0.1 is 10 %)");
    }
    let mut ignored = Vec::new();
    let img = read(&a.image, "image", false, &mut ignored)?;
    let r = read(&a.reference, "reference", false, &mut ignored)?;
    check_matches(&img, &a.image, "image", &r, &a.reference)?;
    let se = match &a.stderr {
        Some(p) => {
            let s = read(p, "standard-error image", true, &mut ignored)?;
            check_matches(&s, p, "standard-error image", &r, &a.reference)?;
            Some(s)
        }
        None => None,
    };
    let m = metrics::compare(&img, &r, se.as_ref(), a.block);
    if let Some(p) = &a.error_image {
        write(p, &error_png(&img, &r, a.error_scale, a.error_blocks.then_some(a.block))?)?;
    }
    if let Some(p) = &a.json {
        let mut v = serde_json::to_value(&m)?;
        v["image"] = serde_json::json!(a.image);
        v["reference"] = serde_json::json!(a.reference);
        v["stderr"] = serde_json::json!(a.stderr);
        v["ignored_channels"] = serde_json::json!(ignored);
        v["error_image"] = match &a.error_image {
            Some(e) => serde_json::json!({
                "path": e,
                "scale": a.error_scale,
                "quantity": if a.error_blocks {
                    format!("sum over bands and the pixel's {0}x{0} block of (image - reference) / the same sum of |reference|", a.block)
                } else {
                    "sum over bands of (image - reference) / sum over bands of |reference|, per pixel".to_string()
                },
                "colours": "white 0; linear in 8-bit code values to blue (0,0,255) at -scale and below (too dark), red (255,0,0) at +scale and above (too bright)"
            }),
            None => serde_json::Value::Null,
        };
        write(p, format!("{}\n", serde_json::to_string_pretty(&v)?).as_bytes())?;
    }
    if !a.quiet {
        use std::io::Write;
        let mut s = summary(a, &m);
        for i in &ignored {
            s += &format!("ignored: channel {} of {} ({})\n", i["channel"].as_str().unwrap_or(""), i["file"].as_str().unwrap_or(""), i["why"].as_str().unwrap_or(""));
        }
        std::io::stdout().write_all(s.as_bytes())?;
    }
    Ok(())
}

fn main() -> ExitCode {
    zonal_cli::main_wrapper("zonal-compare", || run(&Args::parse()))
}
