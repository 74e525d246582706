//! Image files: the linear EXR (the result) and the tone-mapped sRGB PNG (a preview).
//! `schemas/images.md` documents both.
//!
//! **EXR:** one layer, no layer name, one `f32` channel per band named as the band, scan lines,
//! ZIP compression (lossless), values in W m^-2 sr^-1. The EXR format stores channels sorted by
//! name; readers find them by name.
//!
//! **PNG:** 8-bit RGB with an `sRGB` chunk. Each channel is the sRGB transfer function of
//! `clamp(exposure * L, 0, 1)`, rounded to the nearest of 0..=255. Which band feeds which channel
//! is [`PngMapping::for_bands`]: the bands named `R`, `G`, `B` when all three exist, otherwise the
//! first three bands, two bands as R and G (B = 0), and one band as grey.
//!
//! **Folders:** frame `k` of a view is `IMAGES/<view>/kkkk.<ext>` ([`frame_path`]), for the
//! renderer and the reference alike.

use crate::{Frame, ImageError};
use std::path::{Path, PathBuf};

/// The path of frame `index` of `view` under `images`, with extension `ext`.
pub fn frame_path(images: &Path, view: &str, index: usize, ext: &str) -> PathBuf {
    images.join(view).join(format!("{index:04}.{ext}"))
}

/// Which band feeds each PNG channel (R, G, B); `None` is 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PngMapping(pub [Option<usize>; 3]);

impl PngMapping {
    /// The mapping for bands with these names.
    pub fn for_bands(names: &[String]) -> PngMapping {
        let find = |n: &str| names.iter().position(|b| b == n);
        if let (Some(r), Some(g), Some(b)) = (find("R"), find("G"), find("B")) {
            return PngMapping([Some(r), Some(g), Some(b)]);
        }
        match names.len() {
            0 => PngMapping([None; 3]),
            1 => PngMapping([Some(0); 3]),
            2 => PngMapping([Some(0), Some(1), None]),
            _ => PngMapping([Some(0), Some(1), Some(2)]),
        }
    }

    /// The band names per channel, for the report (`"0"` for a channel that is 0).
    pub fn describe(&self, names: &[String]) -> [String; 3] {
        self.0.map(|c| c.map_or_else(|| "0".to_string(), |b| names[b].clone()))
    }
}

/// The sRGB transfer function (IEC 61966-2-1) of a linear value in [0, 1].
pub fn srgb_encode(x: f64) -> f64 {
    if x <= 0.0031308 {
        12.92 * x.max(0.0)
    } else {
        1.055 * x.min(1.0).powf(1.0 / 2.4) - 0.055
    }
}

/// The 8-bit sRGB code of linear value `x` after `exposure`: clamp, transfer, round.
pub fn srgb8(x: f64, exposure: f64) -> u8 {
    let v = exposure * x;
    // NaN shows as black rather than as whatever `min`/`max` make of it.
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    (srgb_encode(v) * 255.0).round() as u8
}

/// The peak memory of one frame of `width x height` pixels and `bands` bands while it is rendered
/// and written: the radiance and standard-error images and the pixel ids (f32, f32, u32), then
/// the EXR's channel planes and its encoded bytes, and the PNG's RGB and encoded bytes.
pub fn frame_bytes(width: u32, height: u32, bands: usize) -> u64 {
    zonal_core::memory::product(&[width as u64, height as u64, 16 * bands as u64 + 12])
}

/// Refuses, before anything is allocated, a frame whose [`frame_bytes`] exceed `budget`; `what`
/// names the camera (view and frame).
pub fn check_frame_memory(width: u32, height: u32, bands: usize, budget: &zonal_core::memory::Budget, what: &str) -> Result<(), ImageError> {
    let per = 16 * bands as u64 + 12;
    budget.check(frame_bytes(width, height, bands), format!("{what}: {width} x {height} pixels ({per} B each for the images and their files)")).map_err(|over| ImageError::Input(format!("{over}: make the camera's width and height smaller (memory grows with their product)")))
}

/// The EXR file of `frame`, one channel per band named `names[b]`.
pub fn exr_bytes(frame: &Frame, names: &[String]) -> Result<Vec<u8>, ImageError> {
    use exr::prelude::*;
    if names.len() != frame.bands {
        return Err(ImageError::Input(format!("{} band names for a frame of {} bands", names.len(), frame.bands)));
    }
    let (w, h) = (frame.width as usize, frame.height as usize);
    let nb = frame.bands;
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = names
        .iter()
        .enumerate()
        .map(|(b, name)| {
            let plane: Vec<f32> = frame.pixels.iter().skip(b).step_by(nb).copied().collect();
            AnyChannel::new(name.as_str(), FlatSamples::F32(plane))
        })
        .collect();
    let image = Image::from_encoded_channels((w, h), Encoding::SMALL_LOSSLESS, AnyChannels::sort(list));
    let mut buf = std::io::Cursor::new(Vec::new());
    image.write().non_parallel().to_buffered(&mut buf).map_err(|e| ImageError::Codec(format!("encoding EXR: {e}")))?;
    Ok(buf.into_inner())
}

/// The channels of an EXR file, in file order (sorted by name), as `(name, values)`, with the
/// image size. Reads `f16`, `f32` and `u32` channels as `f32`.
pub type ExrChannels = (u32, u32, Vec<(String, Vec<f32>)>);

/// Reads the first layer of an EXR file (for tests and tools).
pub fn read_exr(path: &Path) -> Result<ExrChannels, ImageError> {
    use exr::prelude::*;
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| ImageError::Codec(format!("{}: reading EXR: {e}", path.display())))?;
    let size = img.layer_data.size;
    let ch = img.layer_data.channel_data.list.iter().map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect())).collect();
    Ok((size.0 as u32, size.1 as u32, ch))
}

/// The PNG preview of `frame`.
pub fn png_bytes(frame: &Frame, mapping: PngMapping, exposure: f64) -> Result<Vec<u8>, ImageError> {
    let nb = frame.bands;
    let mut rgb = Vec::with_capacity(frame.pixels.len() / nb.max(1) * 3);
    for px in frame.pixels.chunks_exact(nb.max(1)) {
        for c in mapping.0 {
            rgb.push(c.map_or(0, |b| srgb8(px[b] as f64, exposure)));
        }
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, frame.width, frame.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        // A preview: fast deflate (a tenth of a baked frame's time with the default level).
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header().map_err(|e| ImageError::Codec(format!("encoding PNG: {e}")))?;
        w.write_image_data(&rgb).map_err(|e| ImageError::Codec(format!("encoding PNG: {e}")))?;
        w.finish().map_err(|e| ImageError::Codec(format!("encoding PNG: {e}")))?;
    }
    Ok(out)
}

/// Writes `bytes` to `path` atomically, naming the file in the error.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ImageError> {
    zonal_format::atomic::write_bytes_atomic(path, bytes).map_err(|e| ImageError::Io { path: path.to_path_buf(), source: e })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> Frame {
        // 3 x 2, bands R G B; pixel (i, j) band b = i + 10 j + 100 b (scaled).
        let mut pixels = vec![];
        for j in 0..2 {
            for i in 0..3 {
                for b in 0..3 {
                    pixels.push(0.001 * (i + 10 * j + 100 * b) as f32);
                }
            }
        }
        Frame { width: 3, height: 2, bands: 3, pixels }
    }

    #[test]
    fn exr_round_trip_names_and_values() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.exr");
        let f = frame();
        let names: Vec<String> = ["R", "G", "B"].map(String::from).to_vec();
        write_file(&p, &exr_bytes(&f, &names).unwrap()).unwrap();
        let (w, h, ch) = read_exr(&p).unwrap();
        assert_eq!((w, h), (3, 2));
        let got: Vec<&str> = ch.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(got, ["B", "G", "R"], "EXR stores channels sorted by name");
        for (name, values) in &ch {
            let b = names.iter().position(|n| n == name).unwrap();
            for j in 0..2 {
                for i in 0..3 {
                    assert_eq!(values[j * 3 + i], f.get(i as u32, j as u32, b), "{name} ({i},{j})");
                }
            }
        }
        assert!(exr_bytes(&f, &names[..2]).is_err());
    }

    #[test]
    fn png_is_valid_srgb_with_the_documented_mapping() {
        let f = frame();
        let names: Vec<String> = ["B", "G", "R"].map(String::from).to_vec();
        let m = PngMapping::for_bands(&names);
        assert_eq!(m, PngMapping([Some(2), Some(1), Some(0)]));
        let bytes = png_bytes(&f, m, 2.0).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = dec.read_info().unwrap();
        assert!(r.info().srgb.is_some());
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height, info.color_type, info.bit_depth), (3, 2, png::ColorType::Rgb, png::BitDepth::Eight));
        // Pixel (1, 1): PNG red is band 2 (named R), value 0.001 * (1 + 10 + 200) = 0.211.
        let px = &buf[(3 + 1) * 3..(3 + 1) * 3 + 3];
        assert_eq!(px[0], srgb8(0.211, 2.0));
        assert_eq!(px[2], srgb8(0.011, 2.0));
        // The transfer function's fixed points and clamping.
        assert_eq!(srgb8(0.0, 1.0), 0);
        assert_eq!(srgb8(1.0, 1.0), 255);
        assert_eq!(srgb8(7.0, 1.0), 255);
        assert_eq!(srgb8(-1.0, 1.0), 0);
        assert_eq!(srgb8(f64::NAN, 1.0), 0);
        assert_eq!(srgb8(0.18, 1.0), 118, "mid grey");
        assert!((srgb_encode(0.0031308) - 0.04045).abs() < 1e-5, "the two pieces meet");
        assert_eq!(PngMapping::for_bands(&["x".into()]), PngMapping([Some(0); 3]));
        assert_eq!(PngMapping::for_bands(&["a".into(), "b".into(), "c".into(), "d".into()]), PngMapping([Some(0), Some(1), Some(2)]));
    }
}
