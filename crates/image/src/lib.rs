//! `zonal-image`: what the zonal renderer and the Monte Carlo reference share about pictures, so
//! that their images compare pixel for pixel: the [`Frame`] of linear radiance, the pinhole
//! camera of `docs/scenes.md` ([`camera::PinholeCamera`]), the image files ([`files`]: the EXR
//! with one `f32` channel per band, the sRGB PNG preview, the `IMAGES/<view>/NNNN.<ext>` layout of
//! `schemas/images.md`) and the error measures of an image against a reference ([`metrics`],
//! zonal-compare's and zonal-study's).
//!
//! Useful for: writing, reading and comparing images. Not useful for: computing radiance (the
//! renderer and zonal-mc do that).
#![deny(missing_docs)]

pub mod camera;
pub mod files;
pub mod metrics;

use std::path::PathBuf;

/// One rendered frame: linear radiance (W m^-2 sr^-1), pixel-major, band-fastest, rows from the
/// top: band `b` of pixel `(i, j)` is at `(j * width + i) * bands + b`.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Number of bands.
    pub bands: usize,
    /// The pixel values.
    pub pixels: Vec<f32>,
}

impl Frame {
    /// Band `b` of pixel `(i, j)`.
    pub fn get(&self, i: u32, j: u32, b: usize) -> f32 {
        self.pixels[(j as usize * self.width as usize + i as usize) * self.bands + b]
    }

    /// Per band: `(min, max, mean)` over the pixels.
    pub fn stats(&self) -> Vec<(f64, f64, f64)> {
        let n = (self.pixels.len() / self.bands.max(1)).max(1) as f64;
        (0..self.bands)
            .map(|b| {
                let it = self.pixels.iter().skip(b).step_by(self.bands).map(|&v| v as f64);
                let (lo, hi, sum) = it.fold((f64::INFINITY, f64::NEG_INFINITY, 0.0), |(lo, hi, s), v| (lo.min(v), hi.max(v), s + v));
                (lo, hi, sum / n)
            })
            .collect()
    }
}

/// Why an image could not be made, written or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImageError {
    /// The request is out of range (band names, memory); the message names what and the fix.
    #[error("{0}")]
    Input(String),
    /// A file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Encoding or decoding an image failed.
    #[error("{0}")]
    Codec(String),
}
