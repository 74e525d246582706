//! Band images as OpenEXR: one f32 channel per band, named by the band, scan lines top to bottom,
//! the layout zonal-render writes (`<images>/<view>/NNNN.exr`).
//!
//! This writer is small and private to the reference on purpose until zonal-render's crate
//! exposes its own; then both should use one.

use exr::prelude::*;
use std::path::Path;

/// An image of `bands` channels, pixel-major and band-fastest: `data[(j * width + i) * nb + b]`.
#[derive(Clone, Debug, PartialEq)]
pub struct BandImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Band (channel) names.
    pub bands: Vec<String>,
    /// The values.
    pub data: Vec<f32>,
}

/// An EXR error with the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {msg}")]
pub struct ExrError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub msg: String,
}

fn err(path: &Path, msg: impl std::fmt::Display) -> ExrError {
    ExrError { path: path.display().to_string(), msg: msg.to_string() }
}

impl BandImage {
    /// The value of pixel (i, j) in band b.
    pub fn get(&self, i: usize, j: usize, b: usize) -> f32 {
        self.data[(j * self.width + i) * self.bands.len() + b]
    }

    /// Writes the image atomically (temporary file, then rename).
    pub fn write(&self, path: &Path) -> std::result::Result<(), ExrError> {
        let nb = self.bands.len();
        let channels: SmallVec<[AnyChannel<FlatSamples>; 4]> = self
            .bands
            .iter()
            .enumerate()
            .map(|(b, name)| AnyChannel::new(name.as_str(), FlatSamples::F32(self.data.iter().skip(b).step_by(nb).copied().collect())))
            .collect();
        let layer = Layer::new((self.width, self.height), LayerAttributes::default(), Encoding::SMALL_LOSSLESS, AnyChannels::sort(channels));
        let image = Image::from_layer(layer);
        let mut buf = std::io::Cursor::new(Vec::new());
        image.write().to_buffered(&mut buf).map_err(|e| err(path, format!("cannot encode EXR: {e}")))?;
        zonal_format::atomic::write_bytes_atomic(path, buf.get_ref()).map_err(|e| err(path, format!("cannot write: {e}")))
    }

    /// Reads an image with the channels `bands` (in that order); any other channel is ignored.
    pub fn read(path: &Path, bands: &[String]) -> std::result::Result<BandImage, ExrError> {
        let img = read().no_deep_data().largest_resolution_level().all_channels().first_valid_layer().all_attributes().from_file(path).map_err(|e| err(path, format!("cannot read EXR: {e}")))?;
        let layer = img.layer_data;
        let (w, h) = (layer.size.width(), layer.size.height());
        let nb = bands.len();
        let mut data = vec![0f32; w * h * nb];
        for (b, name) in bands.iter().enumerate() {
            let ch = layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name.to_string() == *name)
                .ok_or_else(|| err(path, format!("has no channel `{name}` (the scene's bands must match the image's channels)")))?;
            for (p, v) in ch.sample_data.values_as_f32().enumerate() {
                data[p * nb + b] = v;
            }
        }
        Ok(BandImage { width: w, height: h, bands: bands.to_vec(), data })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_values_and_orientation() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v/0000.exr");
        let (w, h) = (5, 3);
        let bands = vec!["R".to_string(), "G".to_string(), "B".to_string()];
        let data = (0..w * h * 3).map(|k| k as f32 * 0.25 - 1.0).collect();
        let img = BandImage { width: w, height: h, bands: bands.clone(), data };
        img.write(&p).unwrap();
        let back = BandImage::read(&p, &bands).unwrap();
        assert_eq!(back, img);
        // Channel order in the file is sorted, but values stay with their names.
        let only_b = BandImage::read(&p, &["B".to_string()]).unwrap();
        assert_eq!(only_b.get(4, 2, 0), img.get(4, 2, 2));
        let e = BandImage::read(&p, &["X".to_string()]).unwrap_err();
        assert!(e.to_string().contains("has no channel `X`"), "{e}");
    }
}
