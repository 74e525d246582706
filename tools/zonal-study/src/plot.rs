//! The log-log plot of error against run time: the zonal curves (one per form-factor estimator)
//! and the reference on the same axes, dots at the measured points labelled with their settings, lines joining each method's
//! ladder in order of time, a dashed 1/sqrt(t) guide through the reference's first point, tick
//! labels at every decade, axis labels and a legend.
//!
//! Text: plotters' `ab_glyph` font backend with DejaVu Sans compiled in (`fonts/`, Bitstream
//! Vera licence beside it), registered once as "sans-serif" so that no system font is needed.

use crate::metrics::Point;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Registers the compiled-in font under "sans-serif" (once per process).
fn register_font() -> anyhow::Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        anyhow::bail!("the compiled-in font fonts/DejaVuSans.ttf does not parse (rebuild zonal-study)")
    }
}

fn decade_range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.filter(|x| *x > 0.0 && x.is_finite()).fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if !lo.is_finite() {
        return (0.1, 10.0);
    }
    (10f64.powf(lo.log10().floor()), 10f64.powf(hi.log10().ceil().max(lo.log10().floor() + 1.0)))
}

/// `1e-3`, `0.01`, `0.1`, `1`, `10`, `100`, `1e3` at decades; three significant digits between
/// (plotters' log axis may put ticks there).
fn decade_label(x: f64) -> String {
    let k = x.log10().round() as i32;
    if (x.log10() - k as f64).abs() > 1e-9 {
        let digits = (2 - x.log10().floor() as i32).max(0) as usize;
        return format!("{x:.digits$}");
    }
    match k {
        -2..=0 => format!("{}", 10f64.powi(k)),
        1..=2 => format!("{}", 10i64.pow(k as u32)),
        _ => format!("1e{k}"),
    }
}

/// One curve: its legend name, colour, and measured points with a short label each.
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Colour of line, dots and labels.
    pub colour: RGBColor,
    /// Points and their labels (settings).
    pub points: Vec<(Point, String)>,
    /// Whether the points' labels are drawn (a series whose points share another's settings
    /// leaves them out).
    pub labelled: bool,
}

/// The plot's texts.
pub struct Labels<'a> {
    /// Title (top).
    pub title: &'a str,
    /// x axis.
    pub x: &'a str,
    /// y axis.
    pub y: &'a str,
    /// A horizontal dotted line at this error with its legend entry (the reference's noise).
    pub floor: Option<(f64, String)>,
}

/// A pixel rectangle `[x0, x1) x [y0, y1)` (label placement).
#[derive(Clone, Copy, Debug)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    fn overlap_area(&self, o: &Rect) -> i32 {
        (self.x1.min(o.x1) - self.x0.max(o.x0)).max(0) * (self.y1.min(o.y1) - self.y0.max(o.y0)).max(0)
    }
}

fn draw_err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("{}: drawing the plot: {e:?}", path.display())
}

/// Draws `series` into a PNG at `path`; returns the axis ranges ((x0, x1), (y0, y1)), which are
/// whole decades.
pub fn plot(path: &Path, labels: &Labels, series: &[Series]) -> anyhow::Result<((f64, f64), (f64, f64))> {
    register_font()?;
    let ok = |p: &Point| p.seconds > 0.0 && p.error > 0.0 && p.seconds.is_finite() && p.error.is_finite();
    let xr = decade_range(series.iter().flat_map(|s| s.points.iter().filter(|p| ok(&p.0)).map(|p| p.0.seconds)));
    let floor = labels.floor.as_ref().filter(|f| f.0 > 0.0 && f.0.is_finite());
    let yr = decade_range(series.iter().flat_map(|s| s.points.iter().filter(|p| ok(&p.0)).map(|p| p.0.error)).chain(floor.map(|f| f.0)));
    let (w, h) = (1000u32, 720u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let e = draw_err(path);
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(labels.title, ("sans-serif", 22))
            .margin(20)
            .margin_right(70)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d((xr.0..xr.1).log_scale(), (yr.0..yr.1).log_scale())
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc(labels.x)
            .y_desc(labels.y)
            .x_label_formatter(&|x| decade_label(*x))
            .y_label_formatter(&|y| decade_label(*y))
            .axis_desc_style(("sans-serif", 18))
            .label_style(("sans-serif", 15))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(200, 200, 200))
            .draw()
            .map_err(&e)?;
        // Lines and dots first, then the labels, placed where they cover no dot, no other label
        // and not the legend.
        let mut sorted: Vec<Vec<(Point, &str)>> = vec![];
        for s in series {
            let mut p: Vec<(Point, &str)> = s.points.iter().filter(|p| ok(&p.0)).map(|(p, l)| (*p, l.as_str())).collect();
            p.sort_by(|a, b| a.0.seconds.total_cmp(&b.0.seconds));
            let colour = s.colour;
            chart
                .draw_series(LineSeries::new(p.iter().map(|(q, _)| (q.seconds, q.error)), colour.stroke_width(2)))
                .map_err(&e)?
                .label(s.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3)));
            chart.draw_series(p.iter().map(|(q, _)| Circle::new((q.seconds, q.error), 5, colour.filled()))).map_err(&e)?;
            sorted.push(p);
        }
        let px = |q: &Point| chart.backend_coord(&(q.seconds, q.error));
        let (area_x, area_y) = chart.plotting_area().get_pixel_range();
        let mut taken: Vec<Rect> = sorted.iter().flatten().map(|(q, _)| {
            let (x, y) = px(q);
            Rect { x0: x - 6, y0: y - 6, x1: x + 6, y1: y + 6 }
        }).collect();
        // The legend (upper right): its entries' widths at the legend's font, a row of about 22
        // pixels each (plotters' default spacing), the floor and guide included.
        {
            let font = TextStyle::from(("sans-serif", 16).into_font());
            let names = series.iter().map(|s| s.name.clone()).chain(floor.map(|f| f.1.clone())).chain(std::iter::once("error ~ 1/sqrt(time)".to_string()));
            let (mut wmax, mut n) = (0i32, 0i32);
            for name in names {
                wmax = wmax.max(root.estimate_text_size(&name, &font).map_err(&e)?.0 as i32);
                n += 1;
            }
            taken.push(Rect { x0: area_x.end - wmax - 60, y0: area_y.start, x1: area_x.end, y1: area_y.start + 22 * n + 20 });
        }
        let label_style = TextStyle::from(("sans-serif", 13).into_font());
        // Labelled series take turns preferring above and below their points: curves that run
        // close together keep their labels apart.
        let mut labelled = 0usize;
        let mut texts = vec![];
        for (s, p) in series.iter().zip(&sorted) {
            if !s.labelled {
                continue;
            }
            let style = label_style.color(&s.colour);
            let above = labelled % 2 == 0;
            labelled += 1;
            for (q, l) in p {
                let (tw, th) = root.estimate_text_size(l, &label_style).map_err(&e)?;
                let (tw, th) = (tw as i32, th as i32);
                let (x, y) = px(q);
                let (up, down) = (-th - 6, 6);
                let (ys, alt) = if above { ([up, down], [up - th, down + th]) } else { ([down, up], [down + th, up - th]) };
                let mut cands = vec![];
                for dy in ys.into_iter().chain(alt) {
                    for dx in [8, -8 - tw, -tw / 2] {
                        cands.push((dx, dy));
                    }
                }
                // The first candidate inside the plot that covers nothing, else the one inside
                // that covers least.
                let cost = |&(dx, dy): &(i32, i32)| -> Option<i32> {
                    let r = Rect { x0: x + dx - 1, y0: y + dy - 1, x1: x + dx + tw + 1, y1: y + dy + th + 1 };
                    let inside = r.x0 >= area_x.start && r.x1 <= area_x.end && r.y0 >= area_y.start && r.y1 <= area_y.end;
                    inside.then(|| taken.iter().map(|t| t.overlap_area(&r)).sum())
                };
                let (dx, dy) = cands.iter().copied().filter_map(|c| cost(&c).map(|k| (k, c))).min_by_key(|&(k, _)| k).map(|(_, c)| c).unwrap_or(cands[0]);
                taken.push(Rect { x0: x + dx, y0: y + dy, x1: x + dx + tw, y1: y + dy + th });
                texts.push(EmptyElement::at((q.seconds, q.error)) + Text::new(l.to_string(), (dx, dy), style.clone()));
            }
        }
        chart.draw_series(texts).map_err(&e)?;
        // A 1/sqrt(t) guide through the reference's first point: an unbiased Monte Carlo
        // estimator's error falls along it.
        if let Some(r) = series.iter().find(|s| s.name.to_lowercase().contains("reference")) {
            if let Some((p0, _)) = r.points.iter().filter(|p| ok(&p.0)).min_by(|a, b| a.0.seconds.total_cmp(&b.0.seconds)) {
                let n = 40;
                let guide: Vec<(f64, f64)> = (0..=n)
                    .map(|i| p0.seconds * (xr.1 / p0.seconds).powf(i as f64 / n as f64))
                    .map(|t| (t, p0.error * (p0.seconds / t).sqrt()))
                    .filter(|&(_, y)| y >= yr.0 && y <= yr.1)
                    .collect();
                let grey = RGBColor(150, 150, 150);
                chart
                    .draw_series(DashedLineSeries::new(guide, 6, 5, grey.stroke_width(1)))
                    .map_err(&e)?
                    .label("error ~ 1/sqrt(time)")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], grey.stroke_width(1)));
            }
        }
        if let Some((y, name)) = floor {
            let c = RGBColor(60, 140, 60);
            chart
                .draw_series(DashedLineSeries::new([(xr.0, *y), (xr.1, *y)], 2, 4, c.stroke_width(2)))
                .map_err(&e)?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(("sans-serif", 16))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()
            .map_err(&e)?;
        root.present().map_err(&e)?;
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

    fn series(name: &str, colour: RGBColor, pts: &[(f64, f64)]) -> Series {
        Series { name: name.into(), colour, points: pts.iter().map(|&(s, e)| (Point { seconds: s, error: e }, format!("{s} s"))).collect(), labelled: true }
    }

    #[test]
    fn plot_writes_a_png_with_decade_axes_and_text() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("study.png");
        let z = series("zonal", BLUE, &[(2.0, 0.3), (8.0, 0.1), (40.0, 0.04)]);
        let r = series("reference", RED, &[(1.0, 0.5), (4.0, 0.25), (16.0, 0.125)]);
        let (xr, yr) = plot(&p, &Labels { title: "t", x: "seconds", y: "error", floor: Some((0.02, "floor".into())) }, &[z, r]).unwrap();
        assert_eq!(xr, (1.0, 100.0));
        assert!((yr.0 - 0.01).abs() < 1e-12 && (yr.1 - 1.0).abs() < 1e-12, "{yr:?}");
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // A second plot in the same process (the font registers once).
        plot(&dir.path().join("b.png"), &Labels { title: "t", x: "x", y: "y", floor: None }, &[series("reference", RED, &[(1.0, 0.5)])]).unwrap();
    }

    #[test]
    fn decade_labels_read_plainly() {
        let l: Vec<String> = [1e-4, 1e-3, 0.01, 0.1, 1.0, 10.0, 100.0, 1000.0].iter().map(|&x| decade_label(x)).collect();
        assert_eq!(l, ["1e-4", "1e-3", "0.01", "0.1", "1", "10", "100", "1e3"]);
        assert_eq!(decade_label(0.2), "0.200");
        assert_eq!(decade_label(50.0), "50.0");
    }
}
