//! The error measures of an image against a reference, on plain numbers (unit-tested on synthetic
//! images). All measures take every band together unless they say "per band"; every relative
//! measure divides by the reference's `sum |b|` over the same pixels (and bands), so a value is
//! `NaN` (JSON `null`) where the reference is zero there.
//!
//! - **block relMAE**: the image is cut into `block x block` pixel blocks from the top-left
//!   (partial blocks at the right and bottom edges count with their own pixel counts `n_k`);
//!   `sum_k,c n_k |mean_k(a_c) - mean_k(b_c)| / sum_k,c n_k |mean_k(b_c)|`. Averaging over a block
//!   first keeps the reference's per-pixel noise from dominating.
//! - **pixel relMAE**: `sum |a - b| / sum |b|`.
//! - **relRMSE**: `sqrt(mean (a - b)^2) / mean |b|`; **bias**: `sum (a - b) / sum |b|` (signed).
//! - **reference noise** (with the reference's per-pixel standard errors `se`): a block mean's
//!   standard error is `sqrt(sum se^2) / n_k`, and an exact image would still show
//!   `E|mean_k(b) - mu_k| = sqrt(2/pi) sqrt(sum se^2) / n_k` (Gaussian block means), summed like
//!   the block error; likewise `sqrt(2/pi) sum se / sum |b|` for pixel relMAE. The noise-corrected
//!   relRMSE is `sqrt(max(0, mean((a - b)^2 - se^2))) / mean |b|` (the estimate of the distance to
//!   the expected reference, as in zonal-study).
//! - **regions**: the image cut into a `REGIONS x REGIONS` grid (pixel `x` is in column
//!   `floor(REGIONS x / width)`); each region's `share` of the block error (every pixel carries its
//!   block's `sum_c |mean_k(a_c) - mean_k(b_c)|`, so the shares add up to 1 and a region sees the
//!   same error as the headline measure), its `pixel_share` of the pixel error, and its signed
//!   relative error `sum (a - b) / sum |b|`.
//! - **worst blocks**: the blocks with the largest `sum_c n_k |mean_k(a_c) - mean_k(b_c)|` (their
//!   part of the block error), blocks without error left out.
use serde::Serialize;

/// `sqrt(2 / pi)`: the mean absolute value of a standard normal variable.
pub const MEAN_ABS_NORMAL: f64 = std::f64::consts::FRAC_2_SQRT_PI * std::f64::consts::FRAC_1_SQRT_2;
/// The regions grid is `REGIONS x REGIONS`.
pub const REGIONS: usize = 4;
/// How many worst blocks are listed.
pub const WORST_BLOCKS: usize = 5;

/// An image: one plane of `width * height` values (row-major, top row first) per band.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Band (channel) names, one per plane.
    pub bands: Vec<String>,
    /// The planes.
    pub planes: Vec<Vec<f32>>,
}

#[cfg(test)]
impl Image {
    /// A `width x height` image whose band `c` at pixel `(x, y)` is `f(x, y, c)`.
    pub fn from_fn(width: usize, height: usize, bands: &[&str], f: impl Fn(usize, usize, usize) -> f32) -> Image {
        let planes = (0..bands.len()).map(|c| (0..width * height).map(|i| f(i % width, i / width, c)).collect()).collect();
        Image { width, height, bands: bands.iter().map(|s| s.to_string()).collect(), planes }
    }
}

/// One band's measures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BandMeasures {
    /// The band's name.
    pub band: String,
    /// Block relMAE of this band.
    pub block_rel_mae: f64,
    /// Pixel relMAE of this band.
    pub pixel_rel_mae: f64,
    /// relRMSE of this band.
    pub rel_rmse: f64,
    /// Signed mean error over the band's mean |reference|.
    pub bias: f64,
}

/// One band's share of the reference's noise.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BandNoise {
    /// The band's name.
    pub band: String,
    /// Expected block relMAE of an exact image against this noisy reference.
    pub block_rel_mae: f64,
    /// Expected pixel relMAE of an exact image.
    pub pixel_rel_mae: f64,
    /// The reference's own relRMSE, `sqrt(mean se^2) / mean |b|`.
    pub rel_rmse: f64,
    /// relRMSE with the reference's noise taken out.
    pub rel_rmse_corrected: f64,
}

/// The reference's own noise, from its per-pixel standard errors.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Noise {
    /// Expected block relMAE of an exact image against this reference.
    pub block_rel_mae: f64,
    /// Expected pixel relMAE of an exact image.
    pub pixel_rel_mae: f64,
    /// The reference's own relRMSE.
    pub rel_rmse: f64,
    /// relRMSE with the reference's noise taken out.
    pub rel_rmse_corrected: f64,
    /// The same per band.
    pub per_band: Vec<BandNoise>,
}

/// One region of the regions grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Region {
    /// Grid row (0 at the top).
    pub row: usize,
    /// Grid column (0 at the left).
    pub col: usize,
    /// First pixel column.
    pub x0: usize,
    /// First pixel row.
    pub y0: usize,
    /// One past the last pixel column.
    pub x1: usize,
    /// One past the last pixel row.
    pub y1: usize,
    /// Share of the total block error.
    pub share: f64,
    /// Share of the total pixel error.
    pub pixel_share: f64,
    /// The region's block error over its `sum |b|`.
    pub block_rel_mae: f64,
    /// The region's pixel relMAE.
    pub pixel_rel_mae: f64,
    /// Signed relative error `sum (a - b) / sum |b|` over the region.
    pub rel_error: f64,
}

/// One block with its error.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Block {
    /// First pixel column.
    pub x: usize,
    /// First pixel row.
    pub y: usize,
    /// Width in pixels (less than the block size at the right edge).
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Its part of the block error's numerator, `sum_c n |mean(a_c) - mean(b_c)|`.
    pub abs_error: f64,
    /// Its share of the total block error.
    pub share: f64,
    /// Signed relative error of the block mean, `sum_c (mean(a_c) - mean(b_c)) / sum_c |mean(b_c)|`.
    pub rel_error: f64,
    /// With standard errors: the same quantity as `abs_error` an exact image would show on average.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_abs_error: Option<f64>,
}

/// Everything `compare` measures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Band names.
    pub bands: Vec<String>,
    /// Block size in pixels.
    pub block_size: usize,
    /// Block relMAE, all bands.
    pub block_rel_mae: f64,
    /// Pixel relMAE, all bands.
    pub pixel_rel_mae: f64,
    /// relRMSE, all bands.
    pub rel_rmse: f64,
    /// Signed mean error over the reference mean.
    pub bias: f64,
    /// The same per band.
    pub per_band: Vec<BandMeasures>,
    /// The reference's noise (with standard errors).
    pub noise: Option<Noise>,
    /// The regions grid size (`REGIONS`).
    pub regions_grid: usize,
    /// The regions, row by row.
    pub regions: Vec<Region>,
    /// The worst blocks, worst first.
    pub worst_blocks: Vec<Block>,
}

/// The blocks of a `width x height` image: `(x0, y0, w, h)`, row by row from the top-left.
pub fn blocks(width: usize, height: usize, size: usize) -> Vec<(usize, usize, usize, usize)> {
    assert!(size > 0);
    let mut v = Vec::new();
    for y0 in (0..height).step_by(size) {
        for x0 in (0..width).step_by(size) {
            v.push((x0, y0, size.min(width - x0), size.min(height - y0)));
        }
    }
    v
}

/// The first pixel of region `r` of `n` along an axis of `len` pixels: `ceil(r len / n)`.
fn region_start(r: usize, len: usize, n: usize) -> usize {
    (r * len).div_ceil(n)
}

/// `num / den`: NaN or infinite where the reference is zero (JSON `null`).
fn ratio(num: f64, den: f64) -> f64 {
    num / den
}

/// Compares `a` with the reference `b` (and its per-pixel standard errors `se`) in blocks of
/// `block` pixels. All images must have the same size and band order (the caller checks).
pub fn compare(a: &Image, b: &Image, se: Option<&Image>, block: usize) -> Comparison {
    let (w, h, nb) = (b.width, b.height, b.bands.len());
    assert!(a.width == w && a.height == h && a.planes.len() == nb && b.planes.len() == nb);
    if let Some(s) = se {
        assert!(s.width == w && s.height == h && s.planes.len() == nb);
    }
    let npx = w * h;
    // Per band pixel sums.
    let mut abs_d = vec![0.0f64; nb];
    let mut abs_b = vec![0.0f64; nb];
    let mut sgn_d = vec![0.0f64; nb];
    let mut sq_d = vec![0.0f64; nb];
    let mut se1 = vec![0.0f64; nb];
    let mut se2 = vec![0.0f64; nb];
    // Per region sums: block error carried per pixel, pixel error, signed error, |b|.
    let nr = REGIONS * REGIONS;
    let region_of = |x: usize, y: usize| (y * REGIONS / h) * REGIONS + x * REGIONS / w;
    let mut r_blk = vec![0.0f64; nr];
    let mut r_abs = vec![0.0f64; nr];
    let mut r_sgn = vec![0.0f64; nr];
    let mut r_ref = vec![0.0f64; nr];
    for c in 0..nb {
        let (pa, pb) = (&a.planes[c], &b.planes[c]);
        for i in 0..npx {
            let (x, y) = (pa[i] as f64, pb[i] as f64);
            let d = x - y;
            abs_d[c] += d.abs();
            abs_b[c] += y.abs();
            sgn_d[c] += d;
            sq_d[c] += d * d;
            let r = region_of(i % w, i / w);
            r_abs[r] += d.abs();
            r_sgn[r] += d;
            r_ref[r] += y.abs();
            if let Some(s) = se {
                let e = s.planes[c][i] as f64;
                se1[c] += e;
                se2[c] += e * e;
            }
        }
    }
    // Blocks.
    let mut blk_num = vec![0.0f64; nb];
    let mut blk_den = vec![0.0f64; nb];
    let mut blk_noise = vec![0.0f64; nb];
    let mut list = Vec::new();
    for (x0, y0, bw, bh) in blocks(w, h, block) {
        let n = (bw * bh) as f64;
        let (mut abs, mut sgn, mut refs, mut noise) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for c in 0..nb {
            let (mut sa, mut sb, mut s2) = (0.0f64, 0.0f64, 0.0f64);
            for y in y0..y0 + bh {
                for i in y * w + x0..y * w + x0 + bw {
                    sa += a.planes[c][i] as f64;
                    sb += b.planes[c][i] as f64;
                    if let Some(s) = se {
                        s2 += (s.planes[c][i] as f64).powi(2);
                    }
                }
            }
            let (ma, mb) = (sa / n, sb / n);
            blk_num[c] += n * (ma - mb).abs();
            blk_den[c] += n * mb.abs();
            // n * sqrt(2/pi) * sqrt(sum se^2) / n.
            blk_noise[c] += MEAN_ABS_NORMAL * s2.sqrt();
            abs += (ma - mb).abs();
            sgn += ma - mb;
            refs += mb.abs();
            noise += MEAN_ABS_NORMAL * s2.sqrt() / n;
        }
        // Every pixel of the block carries the block's per-pixel error `sum_c |ma - mb|`.
        for y in y0..y0 + bh {
            for x in x0..x0 + bw {
                r_blk[region_of(x, y)] += abs;
            }
        }
        list.push(Block {
            x: x0,
            y: y0,
            width: bw,
            height: bh,
            abs_error: n * abs,
            share: 0.0,
            rel_error: ratio(sgn, refs),
            noise_abs_error: se.map(|_| n * noise),
        });
    }
    let tot_blk: f64 = blk_num.iter().sum();
    let tot_den: f64 = blk_den.iter().sum();
    let tot_abs: f64 = abs_d.iter().sum();
    let tot_ref: f64 = abs_b.iter().sum();
    let tot_sq: f64 = sq_d.iter().sum();
    let nv = (npx * nb) as f64;
    let rms = |sq: f64, refs: f64, n: f64| ratio((sq / n).sqrt(), refs / n);

    list.retain(|k| k.abs_error > 0.0);
    // Stable: equal errors keep reading order.
    list.sort_by(|p, q| q.abs_error.total_cmp(&p.abs_error));
    list.truncate(WORST_BLOCKS);
    for k in &mut list {
        k.share = k.abs_error / tot_blk;
    }

    let mut regions = Vec::with_capacity(nr);
    for row in 0..REGIONS {
        for col in 0..REGIONS {
            let r = row * REGIONS + col;
            regions.push(Region {
                row,
                col,
                x0: region_start(col, w, REGIONS),
                y0: region_start(row, h, REGIONS),
                x1: region_start(col + 1, w, REGIONS),
                y1: region_start(row + 1, h, REGIONS),
                share: if tot_blk > 0.0 { r_blk[r] / tot_blk } else { 0.0 },
                pixel_share: if tot_abs > 0.0 { r_abs[r] / tot_abs } else { 0.0 },
                block_rel_mae: ratio(r_blk[r], r_ref[r]),
                pixel_rel_mae: ratio(r_abs[r], r_ref[r]),
                rel_error: ratio(r_sgn[r], r_ref[r]),
            });
        }
    }

    let per_band = (0..nb)
        .map(|c| BandMeasures {
            band: b.bands[c].clone(),
            block_rel_mae: ratio(blk_num[c], blk_den[c]),
            pixel_rel_mae: ratio(abs_d[c], abs_b[c]),
            rel_rmse: rms(sq_d[c], abs_b[c], npx as f64),
            bias: ratio(sgn_d[c], abs_b[c]),
        })
        .collect();
    let noise = se.map(|_| {
        let corrected = |sq: f64, s2: f64, refs: f64, n: f64| ratio(((sq - s2).max(0.0) / n).sqrt(), refs / n);
        Noise {
            block_rel_mae: ratio(blk_noise.iter().sum(), tot_den),
            pixel_rel_mae: ratio(MEAN_ABS_NORMAL * se1.iter().sum::<f64>(), tot_ref),
            rel_rmse: rms(se2.iter().sum(), tot_ref, nv),
            rel_rmse_corrected: corrected(tot_sq, se2.iter().sum(), tot_ref, nv),
            per_band: (0..nb)
                .map(|c| BandNoise {
                    band: b.bands[c].clone(),
                    block_rel_mae: ratio(blk_noise[c], blk_den[c]),
                    pixel_rel_mae: ratio(MEAN_ABS_NORMAL * se1[c], abs_b[c]),
                    rel_rmse: rms(se2[c], abs_b[c], npx as f64),
                    rel_rmse_corrected: corrected(sq_d[c], se2[c], abs_b[c], npx as f64),
                })
                .collect(),
        }
    });
    Comparison {
        width: w,
        height: h,
        bands: b.bands.clone(),
        block_size: block,
        block_rel_mae: ratio(tot_blk, tot_den),
        pixel_rel_mae: ratio(tot_abs, tot_ref),
        rel_rmse: rms(tot_sq, tot_ref, nv),
        bias: ratio(sgn_d.iter().sum(), tot_ref),
        per_band,
        noise,
        regions_grid: REGIONS,
        regions,
        worst_blocks: list,
    }
}

/// The signed relative error of every pixel, all bands together: `sum_c (a - b) / sum_c |b|`
/// (row-major). Where the reference is zero it is 0 if the image is too, else `+-inf`.
pub fn pixel_rel_error(a: &Image, b: &Image) -> Vec<f64> {
    block_rel_error(a, b, 1)
}

/// The signed relative error of every pixel's block of `size` pixels (as [`blocks`] cuts them),
/// all bands together: `sum (a - b) / sum |b|` over the block (row-major, one value per pixel). It
/// shows the error that the block relMAE measures, with the pixel noise averaged out. Where the
/// block's reference is zero it is 0 if the image is too, else `+-inf`.
pub fn block_rel_error(a: &Image, b: &Image, size: usize) -> Vec<f64> {
    let w = b.width;
    let mut out = vec![0.0; w * b.height];
    for (x0, y0, bw, bh) in blocks(w, b.height, size) {
        let (mut d, mut r) = (0.0f64, 0.0f64);
        for y in y0..y0 + bh {
            for i in y * w + x0..y * w + x0 + bw {
                for c in 0..b.planes.len() {
                    d += a.planes[c][i] as f64 - b.planes[c][i] as f64;
                    r += (b.planes[c][i] as f64).abs();
                }
            }
        }
        let e = if r > 0.0 {
            d / r
        } else if d == 0.0 {
            0.0
        } else {
            d.signum() * f64::INFINITY
        };
        for y in y0..y0 + bh {
            out[y * w + x0..y * w + x0 + bw].fill(e);
        }
    }
    out
}

/// The diverging colour of a signed relative error, saturating at `+-scale`: white at 0, blending
/// linearly (in 8-bit code values) to pure blue `(0, 0, 255)` at `-scale` (too dark) and pure red
/// `(255, 0, 0)` at `+scale` (too bright). NaN is white.
pub fn diverging_rgb(e: f64, scale: f64) -> [u8; 3] {
    let t = if e.is_nan() { 0.0 } else { (e / scale).clamp(-1.0, 1.0) };
    let fade = (255.0 * (1.0 - t.abs())).round() as u8;
    if t >= 0.0 {
        [255, fade, fade]
    } else {
        [fade, fade, 255]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(x: f64, want: f64, tol: f64) {
        assert!((x - want).abs() <= tol * want.abs().max(1e-300), "{x} vs {want}");
    }

    #[test]
    fn constant_scaled_by_one_percent_is_one_percent_everywhere() {
        // 20 x 13: partial blocks on both edges; two bands of different levels.
        let b = Image::from_fn(20, 13, &["G", "R"], |_, _, c| if c == 0 { 0.5 } else { 2.0 });
        let a = Image::from_fn(20, 13, &["G", "R"], |x, y, c| b.planes[c][y * 20 + x] * 1.01);
        let m = compare(&a, &b, None, 8);
        // f32 rounding of 1.01 x: relative 1e-7.
        for v in [m.block_rel_mae, m.pixel_rel_mae, m.bias] {
            close(v, 0.01, 1e-5);
        }
        // relRMSE weighs the brighter band more: the RMS of 0.005 and 0.02 over the mean 1.25.
        close(m.rel_rmse, ((0.005f64.powi(2) + 0.02f64.powi(2)) / 2.0).sqrt() / 1.25, 1e-5);
        for p in &m.per_band {
            for v in [p.block_rel_mae, p.pixel_rel_mae, p.rel_rmse, p.bias] {
                close(v, 0.01, 1e-5);
            }
        }
        for r in &m.regions {
            close(r.rel_error, 0.01, 1e-5);
            close(r.pixel_rel_mae, 0.01, 1e-5);
            close(r.block_rel_mae, 0.01, 1e-5);
        }
        let s: f64 = m.regions.iter().map(|r| r.share).sum();
        close(s, 1.0, 1e-12);
        // Every block has the same per-pixel error: the full 8 x 8 blocks are worst, read in order.
        let pos: Vec<_> = m.worst_blocks.iter().map(|k| (k.x, k.y, k.width, k.height)).collect();
        assert_eq!(pos, [(0, 0, 8, 8), (8, 0, 8, 8), (0, 8, 8, 5), (8, 8, 8, 5), (16, 0, 4, 8)]);
        close(m.worst_blocks[0].rel_error, 0.01, 1e-5);
        assert!(m.noise.is_none());
    }

    #[test]
    fn single_block_perturbation() {
        // 16 x 16, one band, reference 1. Pixel (9, 2) is +0.64: block (8, 0) is +0.01 in mean.
        // Pixels (1, 1) +0.32 and (2, 1) -0.32 cancel in block (0, 0)'s mean.
        let b = Image::from_fn(16, 16, &["Y"], |_, _, _| 1.0);
        let a = Image::from_fn(16, 16, &["Y"], |x, y, _| match (x, y) {
            (9, 2) => 1.64,
            (1, 1) => 1.32,
            (2, 1) => 0.68,
            _ => 1.0,
        });
        let m = compare(&a, &b, None, 8);
        let d = 1.64f32 as f64 - 1.0; // 0.64 up to f32 rounding
        let p = 1.32f32 as f64 - 1.0;
        let q = 1.0 - 0.68f32 as f64;
        close(m.block_rel_mae, d / 256.0, 1e-6);
        close(m.pixel_rel_mae, (d + p + q) / 256.0, 1e-12);
        close(m.bias, (d + p - q) / 256.0, 1e-9);
        close(m.rel_rmse, ((d * d + p * p + q * q) / 256.0).sqrt(), 1e-12);
        // Block (0, 0)'s mean cancels up to f32 rounding; block (8, 0) is the worst by far.
        let k = &m.worst_blocks[0];
        assert_eq!((k.x, k.y, k.width, k.height), (8, 0, 8, 8));
        close(k.abs_error, d, 1e-6);
        close(k.rel_error, d / 64.0, 1e-6);
        assert!(k.share > 0.999999, "{}", k.share);
        // 16 x 16 in a 4 x 4 grid: 4 x 4 pixel regions. Pixel (9, 2) is in region (0, 2); block
        // (8, 0) covers regions (0, 2), (0, 3), (1, 2), (1, 3), a quarter of its error each.
        for r in &m.regions {
            assert_eq!((r.x0, r.y0, r.x1 - r.x0, r.y1 - r.y0), (4 * r.col, 4 * r.row, 4, 4));
            let want = if r.row < 2 && r.col >= 2 { 0.25 } else { 0.0 };
            assert!((r.share - want).abs() < 1e-6, "{r:?}");
        }
        let r02 = &m.regions[2];
        close(r02.rel_error, d / 16.0, 1e-9);
        close(r02.pixel_share, d / (d + p + q), 1e-9);
        close(m.regions[0].pixel_share, (p + q) / (d + p + q), 1e-9);
        close(m.regions[3].rel_error, 0.0, 0.0);
    }

    #[test]
    fn partial_edge_blocks_count_with_their_pixel_counts() {
        // 10 x 9 with 8 x 8 blocks: 64, 2 x 8 = 16, 8 x 1 = 8 and 2 x 1 = 2 pixels.
        assert_eq!(blocks(10, 9, 8), vec![(0, 0, 8, 8), (8, 0, 2, 8), (0, 8, 8, 1), (8, 8, 2, 1)]);
        // Reference 2 everywhere; the image is 3 in the right column strip x = 8..10 only
        // (blocks (8, 0) and (8, 8)), and 1 at pixel (0, 0) and 3 at (1, 0) (cancelling in block (0, 0)).
        let b = Image::from_fn(10, 9, &["Y"], |_, _, _| 2.0);
        let a = Image::from_fn(10, 9, &["Y"], |x, y, _| match (x, y) {
            (8.., _) => 3.0,
            (0, 0) => 1.0,
            (1, 0) => 3.0,
            _ => 2.0,
        });
        let m = compare(&a, &b, None, 8);
        // Block error: 16 + 2 pixels off by 1 in mean: 18 / (90 * 2).
        assert_eq!(m.block_rel_mae, 18.0 / 180.0);
        assert_eq!(m.pixel_rel_mae, 20.0 / 180.0);
        assert_eq!(m.bias, 18.0 / 180.0);
        let w: Vec<_> = m.worst_blocks.iter().map(|k| (k.x, k.y, k.abs_error, k.rel_error)).collect();
        assert_eq!(w, vec![(8, 0, 16.0, 0.5), (8, 8, 2.0, 0.5)], "block (0, 0) cancels and is left out");
        // Region columns of a 10-pixel axis: [0, 3), [3, 5), [5, 8), [8, 10); rows of 9: [0, 3), [3, 5), [5, 7), [7, 9).
        let xs: Vec<_> = m.regions[..4].iter().map(|r| (r.x0, r.x1)).collect();
        assert_eq!(xs, [(0, 3), (3, 5), (5, 8), (8, 10)]);
        let ys: Vec<_> = m.regions.iter().step_by(4).map(|r| (r.y0, r.y1)).collect();
        assert_eq!(ys, [(0, 3), (3, 5), (5, 7), (7, 9)]);
        // The error lives in the last column of regions, in proportion to its rows' pixels.
        for r in &m.regions {
            let want = if r.col == 3 { ((r.y1 - r.y0) * 2) as f64 / 18.0 } else { 0.0 };
            assert_eq!(r.share, want, "{r:?}");
        }
        assert_eq!(m.regions[0].pixel_share, 2.0 / 20.0);
        assert_eq!(m.regions[3].rel_error, 0.5);
    }

    /// A fixed-seed generator of standard normal numbers (splitmix64 and Box-Muller).
    struct Gauss(u64);
    impl Gauss {
        fn uniform(&mut self) -> f64 {
            let z = zonal_core::sampling::mix64(self.0);
            self.0 = self.0.wrapping_add(zonal_core::sampling::GOLDEN);
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    #[test]
    fn noise_only_block_error_matches_the_stderr_prediction() {
        // An exact image (mu = 1, 2) against a reference with Gaussian noise whose standard error
        // varies across the image (0.05 to 0.25): measured relMAE is the reference's noise alone.
        // Over 1024 blocks x 2 bands the measured block error is within about 2 % (one standard
        // deviation) of its expectation; 10 % is five of them.
        let (w, h) = (256, 256);
        let mu = |c: usize| 1.0 + c as f64;
        let sig = |x: usize, y: usize, c: usize| (0.05 + 0.2 * (x + y) as f64 / 510.0) * mu(c);
        let mut g = Gauss(12345);
        let se = Image::from_fn(w, h, &["A", "B"], |x, y, c| sig(x, y, c) as f32);
        let mut b = Image::from_fn(w, h, &["A", "B"], |_, _, c| mu(c) as f32);
        for c in 0..2 {
            for i in 0..w * h {
                b.planes[c][i] = (mu(c) + sig(i % w, i / w, c) * g.normal()) as f32;
            }
        }
        let a = Image::from_fn(w, h, &["A", "B"], |_, _, c| mu(c) as f32);
        let m = compare(&a, &b, Some(&se), 8);
        let n = m.noise.as_ref().unwrap();
        assert!((m.block_rel_mae / n.block_rel_mae - 1.0).abs() < 0.1, "measured {} vs predicted {}", m.block_rel_mae, n.block_rel_mae);
        assert!((m.pixel_rel_mae / n.pixel_rel_mae - 1.0).abs() < 0.1, "measured {} vs predicted {}", m.pixel_rel_mae, n.pixel_rel_mae);
        for (p, q) in m.per_band.iter().zip(&n.per_band) {
            assert!((p.block_rel_mae / q.block_rel_mae - 1.0).abs() < 0.1, "{p:?} {q:?}");
        }
        // Block means average 64 pixels: the block error is about 8 times smaller.
        assert!(m.block_rel_mae < m.pixel_rel_mae / 6.0);
        assert!((m.rel_rmse / n.rel_rmse - 1.0).abs() < 0.05);
        // With the noise taken out, an exact image is (nearly) exact.
        assert!(n.rel_rmse_corrected < 0.3 * m.rel_rmse, "{}", n.rel_rmse_corrected);
        let worst = &m.worst_blocks[0];
        assert!(worst.noise_abs_error.unwrap() > 0.0);
    }

    #[test]
    fn noise_prediction_by_hand() {
        // 4 x 2, one band, block 2: two 2 x 2 blocks. se = 1/8, 1/4, 1/4, 1/2 in block 0 (row
        // major: pixels (0,0), (1,0), (0,1), (1,1)) and 0 in block 1. Reference 1.
        let b = Image::from_fn(4, 2, &["Y"], |_, _, _| 1.0);
        let se = Image::from_fn(4, 2, &["Y"], |x, y, _| match (x, y) {
            (0, 0) => 0.125,
            (1, 0) | (0, 1) => 0.25,
            (1, 1) => 0.5,
            _ => 0.0,
        });
        let a = Image::from_fn(4, 2, &["Y"], |x, _, _| if x == 0 { 1.5 } else { 1.0 });
        let m = compare(&a, &b, Some(&se), 2);
        let n = m.noise.unwrap();
        // Block 0: n sqrt(2/pi) sqrt(sum se^2) / n = sqrt(2/pi) sqrt(1/64 + 1/16 + 1/16 + 1/4).
        let s = (1.0f64 / 64.0 + 0.125 + 0.25).sqrt();
        close(n.block_rel_mae, MEAN_ABS_NORMAL * s / 8.0, 1e-12);
        close(n.pixel_rel_mae, MEAN_ABS_NORMAL * (0.125 + 0.5 + 0.5) / 8.0, 1e-12);
        // (a - b)^2 sums to 2 * 0.25; se^2 to s^2 = 25/64: sqrt((0.5 - 25/64) / 8) / 1.
        close(n.rel_rmse_corrected, ((0.5 - 25.0 / 64.0) / 8.0f64).sqrt(), 1e-12);
        close(n.rel_rmse, (25.0 / 64.0 / 8.0f64).sqrt(), 1e-12);
        close(m.block_rel_mae, 4.0 * 0.25 / 8.0, 1e-12);
        close(m.worst_blocks[0].noise_abs_error.unwrap(), MEAN_ABS_NORMAL * s, 1e-12);
    }

    #[test]
    fn zero_reference_gives_nan_not_a_panic() {
        let b = Image::from_fn(3, 3, &["Y"], |_, _, _| 0.0);
        let m = compare(&b, &b, None, 8);
        assert!(m.block_rel_mae.is_nan() && m.pixel_rel_mae.is_nan());
        assert!(m.worst_blocks.is_empty());
        // A 3 x 3 image has empty regions (a 4 x 4 grid): they are empty, not a panic.
        assert_eq!(m.regions.iter().filter(|r| r.x1 > r.x0 && r.y1 > r.y0).count(), 9);
        let j = serde_json::to_value(&m).unwrap();
        assert!(j["block_rel_mae"].is_null());
    }

    #[test]
    fn error_map_colours() {
        assert_eq!(diverging_rgb(0.0, 0.1), [255, 255, 255]);
        assert_eq!(diverging_rgb(0.1, 0.1), [255, 0, 0]);
        assert_eq!(diverging_rgb(0.5, 0.1), [255, 0, 0]);
        assert_eq!(diverging_rgb(-0.1, 0.1), [0, 0, 255]);
        assert_eq!(diverging_rgb(f64::NEG_INFINITY, 0.1), [0, 0, 255]);
        assert_eq!(diverging_rgb(0.05, 0.1), [255, 128, 128]);
        assert_eq!(diverging_rgb(-0.05, 0.1), [128, 128, 255]);
        assert_eq!(diverging_rgb(f64::NAN, 0.1), [255, 255, 255]);
        let b = Image::from_fn(2, 1, &["A", "B"], |x, _, c| if x == 0 { 1.0 + c as f32 } else { 0.0 });
        let a = Image::from_fn(2, 1, &["A", "B"], |x, _, _| if x == 0 { 1.5 } else { 1.0 });
        assert_eq!(pixel_rel_error(&a, &b), vec![0.0 / 3.0, f64::INFINITY]);
        let a2 = Image::from_fn(2, 1, &["A", "B"], |x, _, c| if x == 0 { 1.5 + c as f32 } else { 0.0 });
        assert_eq!(pixel_rel_error(&a2, &b), vec![1.0 / 3.0, 0.0]);
    }

    #[test]
    fn block_error_map_is_the_block_sum_ratio() {
        // 3 x 2 pixels in blocks of 2: blocks (0,0,2,2) and (2,0,1,2).
        let b = Image::from_fn(3, 2, &["A"], |x, y, _| (1 + x + 3 * y) as f32);
        let a = Image::from_fn(3, 2, &["A"], |x, y, _| if (x, y) == (0, 0) { 2.0 } else if x == 2 { 0.0 } else { (1 + x + 3 * y) as f32 });
        // Block 1: |b| = 1 + 2 + 4 + 5 = 12, a - b = +1; block 2: |b| = 3 + 6, a - b = -9.
        let e = block_rel_error(&a, &b, 2);
        assert_eq!(e, vec![1.0 / 12.0, 1.0 / 12.0, -1.0, 1.0 / 12.0, 1.0 / 12.0, -1.0]);
    }
}
