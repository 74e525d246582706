//! zonal-compare through the real binary: two small hand-made EXR images with hand-computed
//! measures, the error image's colours, and the bad inputs (exit 2, the file named).

use crate::util::{read_json, run, run_ok, tempdir};
use std::path::Path;
use zonal_image::files::{exr_bytes, write_file};
use zonal_image::Frame;

/// Writes a `w x h` EXR whose band `c` (named `names[c]`) at pixel `(x, y)` is `f(x, y, c)`.
fn exr(dir: &Path, name: &str, w: u32, h: u32, names: &[&str], f: impl Fn(u32, u32, usize) -> f32) -> String {
    let mut pixels = Vec::new();
    for y in 0..h {
        for x in 0..w {
            for c in 0..names.len() {
                pixels.push(f(x, y, c));
            }
        }
    }
    let frame = Frame { width: w, height: h, bands: names.len(), pixels };
    let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    let p = dir.join(name);
    write_file(&p, &exr_bytes(&frame, &names).unwrap()).unwrap();
    name.to_string()
}

/// Reference: 12 x 10, R = 1 and G = 3. Image: R = 1.5 in block (8, 0) (x 8..12, y 0..8, a
/// partial 4 x 8 block), and G = 4 at (0, 0), 2 at (1, 0) (cancelling in block (0, 0)'s mean).
fn reference(x: u32, y: u32, c: usize) -> f32 {
    let _ = (x, y);
    [1.0, 3.0][c]
}
fn image(x: u32, y: u32, c: usize) -> f32 {
    match (c, x, y) {
        (0, 8.., ..8) => 1.5,
        (1, 0, 0) => 4.0,
        (1, 1, 0) => 2.0,
        _ => reference(x, y, c),
    }
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn close(v: &serde_json::Value, want: f64) {
    let x = f(v);
    assert!((x - want).abs() <= 1e-12 * want.abs(), "{x} vs {want}");
}

#[test]
fn compare_measures_and_locates_the_error() {
    let d = tempdir("compare");
    let bands = ["R", "G"];
    let img = exr(d.path(), "image.exr", 12, 10, &bands, image);
    let r = exr(d.path(), "ref.exr", 12, 10, &bands, reference);
    // Standard error 1/8 on R, none on G.
    let se = exr(d.path(), "ref.stderr.exr", 12, 10, &bands, |_, _, c| [0.125, 0.0][c]);
    let o = run_ok(d.path(), "zonal-compare", &[&img, &r, "--stderr", &se, "--json", "out/compare.json", "--error-image", "out/error.png"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("block relMAE  3.333 %"), "{stdout}");
    assert!(stdout.contains("pixel relMAE  3.750 %"), "{stdout}");
    assert!(stdout.contains("row 0 col 3"), "{stdout}");
    let j = read_json(&d.path().join("out/compare.json"));
    assert_eq!(j["width"], 12);
    assert_eq!(j["height"], 10);
    assert_eq!(j["block_size"], 8);
    assert_eq!(j["bands"], serde_json::json!(["G", "R"]), "EXR channel order (sorted by name)");
    assert_eq!(j["image"], "image.exr");
    assert_eq!(j["reference"], "ref.exr");
    assert_eq!(j["stderr"], "ref.stderr.exr");
    // sum |b| = 120 (1 + 3) = 480. Block error: 32 pixels of R off by 0.5 in their block's mean;
    // G's two pixels cancel in block (0, 0). Pixel error adds G's |+1| + |-1|.
    assert_eq!(f(&j["block_rel_mae"]), 16.0 / 480.0);
    assert_eq!(f(&j["pixel_rel_mae"]), 18.0 / 480.0);
    assert_eq!(f(&j["bias"]), 16.0 / 480.0);
    // sum (a - b)^2 = 32 / 4 + 2 = 10 over 240 values; mean |b| = 2.
    close(&j["rel_rmse"], (10.0f64 / 240.0).sqrt() / 2.0);
    let g = &j["per_band"][0];
    assert_eq!(g["band"], "G");
    assert_eq!(f(&g["block_rel_mae"]), 0.0);
    assert_eq!(f(&g["pixel_rel_mae"]), 2.0 / 360.0);
    assert_eq!(f(&g["bias"]), 0.0);
    let rb = &j["per_band"][1];
    assert_eq!(rb["band"], "R");
    assert_eq!(f(&rb["block_rel_mae"]), 16.0 / 120.0);
    assert_eq!(f(&rb["pixel_rel_mae"]), 16.0 / 120.0);
    close(&rb["rel_rmse"], (8.0f64 / 120.0).sqrt());
    // Reference noise: blocks of 64, 32, 16 and 8 pixels, each sqrt(2/pi) sqrt(n / 64) on R.
    let k = (2.0 / std::f64::consts::PI).sqrt();
    let n = &j["noise"];
    close(&n["block_rel_mae"], k * 0.125 * (8.0 + 32f64.sqrt() + 4.0 + 8f64.sqrt()) / 480.0);
    close(&n["pixel_rel_mae"], k * 0.125 * 120.0 / 480.0);
    close(&n["rel_rmse"], (120.0f64 / 64.0 / 240.0).sqrt() / 2.0);
    close(&n["rel_rmse_corrected"], ((10.0 - 120.0 / 64.0) / 240.0f64).sqrt() / 2.0);
    close(&n["per_band"][1]["block_rel_mae"], k * 0.125 * (8.0 + 32f64.sqrt() + 4.0 + 8f64.sqrt()) / 120.0);
    assert_eq!(f(&n["per_band"][0]["block_rel_mae"]), 0.0);
    // The one block in error, with its coordinates.
    let wb = j["worst_blocks"].as_array().unwrap();
    assert_eq!(wb.len(), 1, "{wb:?}");
    assert_eq!((&wb[0]["x"], &wb[0]["y"], &wb[0]["width"], &wb[0]["height"]), (&8.into(), &0.into(), &4.into(), &8.into()));
    assert_eq!(f(&wb[0]["abs_error"]), 16.0);
    assert_eq!(f(&wb[0]["share"]), 1.0);
    assert_eq!(f(&wb[0]["rel_error"]), 0.125);
    close(&wb[0]["noise_abs_error"], k * 0.125 * 32f64.sqrt());
    // Regions of a 12 x 10 image: columns [0,3) [3,6) [6,9) [9,12), rows [0,3) [3,5) [5,8) [8,10).
    assert_eq!(j["regions_grid"], 4);
    let reg = j["regions"].as_array().unwrap();
    assert_eq!(reg.len(), 16);
    let at = |row: usize, col: usize| {
        let r = &reg[row * 4 + col];
        assert_eq!((&r["row"], &r["col"]), (&row.into(), &col.into()));
        r
    };
    let r03 = at(0, 3);
    assert_eq!((&r03["x0"], &r03["x1"], &r03["y0"], &r03["y1"]), (&9.into(), &12.into(), &0.into(), &3.into()));
    // 9 of the block's 32 pixels, each carrying 0.5: 4.5 of 16.
    assert_eq!(f(&r03["share"]), 4.5 / 16.0);
    assert_eq!(f(&r03["pixel_share"]), 4.5 / 18.0);
    assert_eq!(f(&r03["rel_error"]), 0.125);
    assert_eq!(f(&at(1, 3)["share"]), 3.0 / 16.0);
    assert_eq!(f(&at(2, 3)["share"]), 4.5 / 16.0);
    assert_eq!(f(&at(3, 3)["share"]), 0.0);
    assert_eq!(f(&at(0, 2)["share"]), 1.5 / 16.0);
    assert_eq!(f(&at(0, 2)["rel_error"]), 1.5 / 36.0);
    let r00 = at(0, 0);
    assert_eq!(f(&r00["share"]), 0.0);
    assert_eq!(f(&r00["pixel_share"]), 2.0 / 18.0);
    assert_eq!(f(&r00["rel_error"]), 0.0);
    let total: f64 = reg.iter().map(|r| f(&r["share"])).sum();
    assert_eq!(total, 1.0);
    // The error image: red where too bright, blue where too dark, white where exact.
    assert_eq!(f(&j["error_image"]["scale"]), 0.1);
    assert_eq!(j["error_image"]["path"], "out/error.png");
    let bytes = std::fs::read(d.path().join("out/error.png")).unwrap();
    let mut rd = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; rd.output_buffer_size().unwrap()];
    let info = rd.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height, info.color_type, info.bit_depth), (12, 10, png::ColorType::Rgb, png::BitDepth::Eight));
    let px = |x: usize, y: usize| [buf[(y * 12 + x) * 3], buf[(y * 12 + x) * 3 + 1], buf[(y * 12 + x) * 3 + 2]];
    assert_eq!(px(9, 0), [255, 0, 0], "+12.5 % saturates red");
    assert_eq!(px(8, 7), [255, 0, 0]);
    assert_eq!(px(0, 0), [255, 0, 0], "+25 %");
    assert_eq!(px(1, 0), [0, 0, 255], "-25 % saturates blue");
    assert_eq!(px(5, 5), [255, 255, 255]);
    assert_eq!(px(8, 8), [255, 255, 255]);

    // A coarser scale and no noise: the same pixel is a paler red; no "noise" in the JSON.
    run_ok(d.path(), "zonal-compare", &[&img, &r, "--quiet", "--json", "plain.json", "--error-image", "pale.png", "--error-scale", "0.25", "--block", "4"]);
    let p = read_json(&d.path().join("plain.json"));
    assert!(p["noise"].is_null() && p["stderr"].is_null());
    assert_eq!(p["block_size"], 4);
    // 4 x 4 blocks: block (0, 0) holds both G pixels and still cancels.
    assert_eq!(f(&p["block_rel_mae"]), 16.0 / 480.0);
    let bytes = std::fs::read(d.path().join("pale.png")).unwrap();
    let mut rd = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; rd.output_buffer_size().unwrap()];
    rd.next_frame(&mut buf).unwrap();
    assert_eq!(&buf[9 * 3..9 * 3 + 3], &[255, 128, 128], "0.125 / 0.25 is half way to red");

    // The block error image: block (0, 0) cancels, so its pixels are white where the pixel image
    // has +25 % and -25 %.
    run_ok(d.path(), "zonal-compare", &[&img, &r, "--quiet", "--json", "blocks.json", "--error-image", "blocks.png", "--error-blocks", "--block", "4"]);
    let bytes = std::fs::read(d.path().join("blocks.png")).unwrap();
    let mut rd = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; rd.output_buffer_size().unwrap()];
    rd.next_frame(&mut buf).unwrap();
    assert_eq!(&buf[0..6], &[255, 255, 255, 255, 255, 255]);
    assert!(read_json(&d.path().join("blocks.json"))["error_image"]["quantity"].as_str().unwrap().contains("4x4 block"));
    let o = run(d.path(), "zonal-compare", &[&img, &r, "--error-blocks"]);
    assert_eq!(o.status.code(), Some(2), "--error-blocks needs --error-image");
    let o = run_ok(d.path(), "zonal-compare", &[&img, &r, "--quiet"]);
    assert!(o.stdout.is_empty());
}

#[test]
fn compare_refuses_bad_inputs_naming_the_file() {
    let d = tempdir("compare-bad");
    let bands = ["R", "G"];
    let img = exr(d.path(), "image.exr", 12, 10, &bands, image);
    let r = exr(d.path(), "ref.exr", 12, 10, &bands, reference);
    let small = exr(d.path(), "small.exr", 12, 9, &bands, reference);
    let other = exr(d.path(), "other-bands.exr", 12, 10, &["R", "B"], reference);
    let neg = exr(d.path(), "negative.stderr.exr", 12, 10, &bands, |x, _, _| if x == 3 { -1.0 } else { 0.1 });
    std::fs::write(d.path().join("garbage.exr"), b"not an EXR file").unwrap();
    let cases: [(&[&str], &str, &str); 7] = [
        (&["missing.exr", &r], "missing.exr", ""),
        (&[&img, "missing-ref.exr"], "missing-ref.exr", ""),
        (&["garbage.exr", &r], "garbage.exr", ""),
        (&[&small, &r], "small.exr", "12x9"),
        (&[&other, &r], "other-bands.exr", "channels"),
        (&[&img, &r, "--stderr", &small], "small.exr", "12x9"),
        (&[&img, &r, "--stderr", &neg], "negative.stderr.exr", "not negative"),
    ];
    for (args, file, what) in cases {
        let o = run(d.path(), "zonal-compare", args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(file) && err.contains(what), "{args:?}: the message names {file} ({what}): {err}");
        assert!(err.starts_with("zonal-compare: error: "), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = run(d.path(), "zonal-compare", &[&img, &r, "--block", "0"]);
    assert_eq!(o.status.code(), Some(2));
}

/// A Cycles render is an RGBA EXR: its alpha channel is ignored (in the reference or the image),
/// said on stdout and in the JSON, and the measures are those of R, G, B alone.
#[test]
fn compare_ignores_an_alpha_channel_as_cycles_writes() {
    let d = tempdir("compare-alpha");
    let img = exr(d.path(), "image.exr", 12, 10, &["R", "G"], image);
    let rgba = exr(d.path(), "cycles.exr", 12, 10, &["R", "G", "A"], |x, y, c| if c == 2 { 1.0 } else { reference(x, y, c) });
    let plain = exr(d.path(), "ref.exr", 12, 10, &["R", "G"], reference);
    let o = run_ok(d.path(), "zonal-compare", &[&img, &rgba, "--json", "alpha.json"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("ignored: channel A of cycles.exr (alpha, not a band)"), "{stdout}");
    run_ok(d.path(), "zonal-compare", &[&img, &plain, "--json", "plain.json", "--quiet"]);
    let (a, p) = (read_json(&d.path().join("alpha.json")), read_json(&d.path().join("plain.json")));
    assert_eq!(a["bands"], serde_json::json!(["G", "R"]));
    for k in ["block_rel_mae", "pixel_rel_mae", "rel_rmse", "bias"] {
        assert_eq!(a[k], p[k], "{k}");
    }
    assert_eq!(a["ignored_channels"], serde_json::json!([{"file": "cycles.exr", "channel": "A", "why": "alpha, not a band"}]));
    assert_eq!(p["ignored_channels"], serde_json::json!([]));
    // Alpha in the image too (both RGBA): compared as R, G.
    let img_a = exr(d.path(), "image-a.exr", 12, 10, &["R", "G", "A"], |x, y, c| if c == 2 { 0.5 } else { image(x, y, c) });
    run_ok(d.path(), "zonal-compare", &[&img_a, &rgba, "--json", "both.json", "--quiet"]);
    assert_eq!(read_json(&d.path().join("both.json"))["block_rel_mae"], p["block_rel_mae"]);
}
