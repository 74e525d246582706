//! The log-log plot of error against run time: zonal (blue) and reference (red) on the same
//! axes, dots at the measured points, lines joining each method's ladder in order of time, a grey
//! grid line at every decade.

use crate::metrics::Point;
use plotters::prelude::*;
use std::path::Path;

fn decade_range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.filter(|x| *x > 0.0 && x.is_finite()).fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if !lo.is_finite() {
        return (0.1, 10.0);
    }
    (10f64.powf(lo.log10().floor()), 10f64.powf(hi.log10().ceil().max(lo.log10().floor() + 1.0)))
}

/// Draws `series` (name, colour, points) into a PNG at `path`; returns the axis ranges
/// ((x0, x1), (y0, y1)), which are whole decades.
pub fn plot(path: &Path, series: &[(&str, RGBColor, Vec<Point>)]) -> anyhow::Result<((f64, f64), (f64, f64))> {
    let xr = decade_range(series.iter().flat_map(|s| s.2.iter().map(|p| p.seconds)));
    let yr = decade_range(series.iter().flat_map(|s| s.2.iter().map(|p| p.error)));
    let (w, h) = (800u32, 600u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
    let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{}: drawing the plot: {e}", path.display()))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .build_cartesian_2d((xr.0..xr.1).log_scale(), (yr.0..yr.1).log_scale())
        .map_err(|e| anyhow::anyhow!("{}: drawing the plot: {e}", path.display()))?;
    // No text: the workspace builds plotters without a font backend. A grey line at every
    // decade stands in for the tick labels; the ranges go into study.json.
    let grey = RGBColor(200, 200, 200);
    let decades = |lo: f64, hi: f64| (lo.log10().round() as i32..=hi.log10().round() as i32).map(|k| 10f64.powi(k)).collect::<Vec<_>>();
    for x in decades(xr.0, xr.1) {
        chart.draw_series(LineSeries::new([(x, yr.0), (x, yr.1)], grey)).map_err(|e| anyhow::anyhow!("drawing the plot: {e}"))?;
    }
    for y in decades(yr.0, yr.1) {
        chart.draw_series(LineSeries::new([(xr.0, y), (xr.1, y)], grey)).map_err(|e| anyhow::anyhow!("drawing the plot: {e}"))?;
    }
    for (_, colour, pts) in series {
        let mut p: Vec<(f64, f64)> = pts.iter().filter(|p| p.seconds > 0.0 && p.error > 0.0).map(|p| (p.seconds, p.error)).collect();
        p.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart.draw_series(LineSeries::new(p.clone(), colour.stroke_width(2))).map_err(|e| anyhow::anyhow!("drawing the plot: {e}"))?;
        chart.draw_series(p.iter().map(|&(x, y)| Circle::new((x, y), 5, colour.filled()))).map_err(|e| anyhow::anyhow!("drawing the plot: {e}"))?;
    }
    root.present().map_err(|e| anyhow::anyhow!("{}: drawing the plot: {e}", path.display()))?;
    }
    // plotters' bitmap backend draws into memory here (its file output needs the `image` crate);
    // the png crate encodes it.
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header()?;
        wr.write_image_data(&buf)?;
        wr.finish()?;
    }
    zonal_format::atomic::write_bytes_atomic(path, &out).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok((xr, yr))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_writes_a_png_with_decade_axes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("study.png");
        let z: Vec<Point> = [(2.0, 0.3), (8.0, 0.1), (40.0, 0.04)].iter().map(|&(s, e)| Point { seconds: s, error: e }).collect();
        let r: Vec<Point> = [(1.0, 0.5), (4.0, 0.25), (16.0, 0.125)].iter().map(|&(s, e)| Point { seconds: s, error: e }).collect();
        let (xr, yr) = plot(&p, &[("zonal", BLUE, z), ("reference", RED, r)]).unwrap();
        assert_eq!(xr, (1.0, 100.0));
        assert!((yr.0 - 0.01).abs() < 1e-12 && (yr.1 - 1.0).abs() < 1e-12, "{yr:?}");
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
    }
}
