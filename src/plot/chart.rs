//! Log–log and linear line/point charts: axes and ticks, series colours and markers, legend.

use std::path::Path;

use plotters::coord::combinators::WithKeyPoints;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{ensure_font, write_png, Root, FONT};

/// Size of the charts.
const CHART_SIZE: (u32, u32) = (900, 650);

/// One data series of a chart: `points` as (x, y); `line = true` draws a polyline (broken at
/// non-finite points, with small markers too if there are at most 25 points), `line = false` draws
/// markers only. An empty `label` leaves the series out of the legend.
#[derive(Clone, Copy, Debug)]
pub struct LogLogSeries<'a> {
    pub label: &'a str,
    pub points: &'a [(f64, f64)],
    pub line: bool,
}

/// A straight reference line in log–log space, y = through.1 · (x / through.0)^slope, drawn dashed
/// over `span` (x from, x to; clipped to the data's x range), or over the x range of the data if
/// `span` is `None`.
#[derive(Clone, Copy, Debug)]
pub struct PowerLaw<'a> {
    pub label: &'a str,
    pub slope: f64,
    pub through: (f64, f64),
    pub span: Option<(f64, f64)>,
}

/// A log–log line/point chart (900 × 650) with a legend box and axis labels. Points with a
/// non-finite or non-positive coordinate are skipped. `lines` are dashed reference power laws drawn
/// over the x range of the (valid) data; the y range is widened to include them. With no valid data
/// at all an empty chart saying "no data" is written.
pub(crate) fn loglog_png(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[LogLogSeries],
    lines: &[PowerLaw],
) -> Result<(), String> {
    loglog_chart(path, title, x_label, y_label, series, lines).map(|_| ())
}

/// Where a chart put its data: the plot area in pixels and the axis ranges it spans (read by the
/// tests, which check that each curve is drawn where its data maps to).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(not(test), allow(dead_code))]
struct PlotArea {
    /// Pixel columns and rows of the plot area (half-open, rows counted from the top).
    px: std::ops::Range<i32>,
    py: std::ops::Range<i32>,
    /// Axis ranges (x0, x1, y0, y1) in data units.
    range: (f64, f64, f64, f64),
    log: bool,
}

/// [`loglog_png`], also returning where the data went.
fn loglog_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[LogLogSeries],
    lines: &[PowerLaw],
) -> Result<PlotArea, String> {
    ensure_font();
    let valid = |x: f64, y: f64| x.is_finite() && y.is_finite() && x > 0.0 && y > 0.0;
    let data = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|&(x, y)| valid(x, y));
    let data_x = Bounds::of(data.clone().map(|p| p.0));
    // Reference lines over their span or the data's x range.
    let mut ref_lines: Vec<(usize, [(f64, f64); 2])> = Vec::new();
    if let Some(data_span) = data_x {
        for (i, l) in lines.iter().enumerate() {
            let (xa, xb) = match l.span {
                Some((a, b)) => (a.max(data_span.0), b.min(data_span.1)),
                None => data_span,
            };
            let (x0, y0) = l.through;
            if !(valid(x0, y0) && l.slope.is_finite()) {
                continue;
            }
            let f = |x: f64| y0 * (x / x0).powf(l.slope);
            let seg = [(xa, f(xa)), (xb, f(xb))];
            if seg.iter().all(|&(x, y)| valid(x, y)) {
                ref_lines.push((i, seg));
            }
        }
    }
    let has_data = data_x.is_some();
    let all_y = data
        .map(|p| p.1)
        .chain(ref_lines.iter().flat_map(|(_, s)| [s[0].1, s[1].1]));
    let (x0, x1) = log_range(data_x);
    let (y0, y1) = log_range(Bounds::of(all_y));
    let to_unit = |(x, y): (f64, f64)| {
        (
            (x / x0).ln() / (x1 / x0).ln(),
            (y / y0).ln() / (y1 / y0).ln(),
        )
    };

    let mut area = None;
    write_png(path, CHART_SIZE, |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut builder = ChartBuilder::on(root);
        builder
            .margin(20)
            .margin_right(30)
            .x_label_area_size(60)
            .y_label_area_size(85);
        if !title.is_empty() {
            builder.caption(title, (FONT, 26));
        }
        let mut chart = builder
            .build_cartesian_2d(log_axis(x0, x1), log_axis(y0, y1))
            .map_err(|e| e.to_string())?;
        let (px, py) = chart.plotting_area().get_pixel_range();
        area = Some(PlotArea {
            px,
            py,
            range: (x0, x1, y0, y1),
            log: true,
        });
        configure_mesh(&mut chart, x_label, y_label, (0.0, 0.0))?;

        let mut unit_pts = Vec::new();
        draw_data(&mut chart, series, &valid, &to_unit, &mut unit_pts)?;
        for (i, seg) in &ref_lines {
            let color = REF_COLORS[i % REF_COLORS.len()];
            let style = color.stroke_width(2);
            let anno = chart
                .draw_series(DashedLineSeries::new(seg.iter().copied(), 10, 6, style))
                .map_err(|e| e.to_string())?;
            let label = lines[*i].label;
            if !label.is_empty() {
                anno.label(label).legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (7, 0)], style)
                        + PathElement::new(vec![(11, 0), (18, 0)], style)
                        + PathElement::new(vec![(22, 0), (26, 0)], style)
                });
            }
            push_segment_samples(&mut unit_pts, &[to_unit(seg[0]), to_unit(seg[1])]);
        }
        if !has_data {
            draw_no_data(root)?;
        }
        let any_label = series.iter().any(|s| !s.label.is_empty())
            || ref_lines.iter().any(|(i, _)| !lines[*i].label.is_empty());
        if any_label {
            draw_legend(&mut chart, best_corner(&unit_pts))?;
        }
        Ok(())
    })?;
    Ok(area.expect("the chart was drawn"))
}

/// A linear-axes line/point chart (900 × 650), e.g. row-averaged concentration profiles c against y
/// at several times; same series struct and conventions as [`loglog_png`] (non-finite points skipped,
/// "no data" chart when nothing is valid).
pub(crate) fn lines_png(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[LogLogSeries],
) -> Result<(), String> {
    lines_chart(path, title, x_label, y_label, series).map(|_| ())
}

/// [`lines_png`], also returning where the data went.
fn lines_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[LogLogSeries],
) -> Result<PlotArea, String> {
    ensure_font();
    let valid = |x: f64, y: f64| x.is_finite() && y.is_finite();
    let data = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|&(x, y)| valid(x, y));
    let bx = Bounds::of(data.clone().map(|p| p.0));
    let has_data = bx.is_some();
    let (x0, x1) = lin_range(bx);
    let (y0, y1) = lin_range(Bounds::of(data.map(|p| p.1)));
    let to_unit = |(x, y): (f64, f64)| ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0));

    let mut area = None;
    write_png(path, CHART_SIZE, |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut builder = ChartBuilder::on(root);
        builder
            .margin(20)
            .margin_right(30)
            .x_label_area_size(60)
            .y_label_area_size(85);
        if !title.is_empty() {
            builder.caption(title, (FONT, 26));
        }
        let mut chart = builder
            .build_cartesian_2d(lin_axis(x0, x1), lin_axis(y0, y1))
            .map_err(|e| e.to_string())?;
        let (px, py) = chart.plotting_area().get_pixel_range();
        area = Some(PlotArea {
            px,
            py,
            range: (x0, x1, y0, y1),
            log: false,
        });
        configure_mesh(
            &mut chart,
            x_label,
            y_label,
            (1e-9 * (x1 - x0), 1e-9 * (y1 - y0)),
        )?;
        let mut unit_pts = Vec::new();
        draw_data(&mut chart, series, &valid, &to_unit, &mut unit_pts)?;
        if !has_data {
            draw_no_data(root)?;
        }
        if series.iter().any(|s| !s.label.is_empty()) {
            draw_legend(&mut chart, best_corner(&unit_pts))?;
        }
        Ok(())
    })?;
    Ok(area.expect("the chart was drawn"))
}

/// Distinct series colours (matplotlib's "tab10").
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
/// Colours of the dashed reference lines.
const REF_COLORS: [RGBColor; 4] = [
    RGBColor(0, 0, 0),
    RGBColor(110, 110, 110),
    RGBColor(150, 30, 30),
    RGBColor(30, 60, 150),
];

/// Minimum and maximum of the finite values of an iterator.
struct Bounds;
impl Bounds {
    fn of(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
        it.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })
    }
}

/// Padded axis range in log space for positive bounds (default 1..10).
fn log_range(b: Option<(f64, f64)>) -> (f64, f64) {
    let Some((a, b)) = b else { return (1.0, 10.0) };
    let (la, lb) = (a.log10(), b.log10());
    let (la, lb) = if lb - la < 1e-9 {
        (la - 0.5, lb + 0.5)
    } else {
        let p = 0.05 * (lb - la);
        (la - p, lb + p)
    };
    // Keep the padded range inside the normal positive doubles.
    let (x0, x1) = (10f64.powf(la.max(-300.0)), 10f64.powf(lb.min(300.0)));
    if x0 > 0.0 && x1.is_finite() && x1 > x0 {
        (x0.min(a), x1.max(b))
    } else {
        (1.0, 10.0)
    }
}

/// A log axis with our own ticks: powers of ten, plus 2 and 5 (or all of 1..9) times them when the
/// range spans too few decades for three labels; minor grid lines at the other integer multiples.
fn log_axis(a: f64, b: f64) -> WithKeyPoints<LogCoord<f64>> {
    let (bold, light) = log_ticks(a, b);
    (a..b)
        .log_scale()
        .with_key_points(bold)
        .with_light_points(light)
}

fn log_ticks(a: f64, b: f64) -> (Vec<f64>, Vec<f64>) {
    let inside = |v: &f64| *v >= a * (1.0 - 1e-9) && *v <= b * (1.0 + 1e-9);
    let (e0, e1) = (a.log10().floor() as i32 - 1, b.log10().ceil() as i32 + 1);
    let multiples = |ms: &[f64], step: i32| -> Vec<f64> {
        (e0..=e1)
            .filter(|e| e.rem_euclid(step) == 0)
            .flat_map(|e| ms.iter().map(move |m| m * 10f64.powi(e)))
            .filter(inside)
            .collect()
    };
    let decades = (e1 - e0) as usize;
    if decades > 12 {
        let step = decades.div_ceil(10) as i32;
        return (multiples(&[1.0], step), Vec::new());
    }
    let all: [f64; 9] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    let mut bold = Vec::new();
    for ms in [&[1.0][..], &[1.0, 2.0, 5.0][..], &all[..]] {
        bold = multiples(ms, 1);
        if bold.len() >= 3 {
            break;
        }
    }
    if bold.len() < 3 {
        // Less than a factor of ~2.5: ordinary "nice" linear ticks.
        return (nice_ticks(a, b, 5), Vec::new());
    }
    let light = if decades <= 9 {
        multiples(&all, 1)
            .into_iter()
            .filter(|v| !bold.iter().any(|b| (b / v - 1.0).abs() < 1e-9))
            .collect()
    } else {
        Vec::new()
    };
    (bold, light)
}

/// About `n` round-numbered ticks in [a, b].
fn nice_ticks(a: f64, b: f64, n: usize) -> Vec<f64> {
    nice_steps(a, b, n)
        .map(|(ticks, _)| ticks)
        .unwrap_or_else(|| vec![a, b])
}

/// Round-numbered ticks in [a, b] (about `n`) and the step between them.
fn nice_steps(a: f64, b: f64, n: usize) -> Option<(Vec<f64>, f64)> {
    let raw = (b - a) / n.max(1) as f64;
    if !(raw.is_finite() && raw > 0.0 && a.is_finite() && b.is_finite()) {
        return None;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let (first, last) = ((a / step).ceil(), (b / step).floor());
    if !(first.is_finite() && last.is_finite()) || last - first > 1000.0 || last < first {
        return None;
    }
    let ticks = (0..=(last - first) as i64)
        .map(|k| (first + k as f64) * step)
        .collect();
    Some((ticks, step))
}

/// A linear axis with our own round-numbered ticks (plotters' own tick search can hang or assert on
/// extreme ranges) and a minor grid at a fifth (or quarter) of the tick step.
struct LinAxis {
    a: f64,
    b: f64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

fn lin_axis(a: f64, b: f64) -> LinAxis {
    let (bold, light) = match nice_steps(a, b, 10) {
        Some((bold, step)) => {
            let mantissa = step / 10f64.powf(step.log10().floor());
            let fine = step
                / if (mantissa - 2.0).abs() < 1e-6 {
                    4.0
                } else {
                    5.0
                };
            let (f0, f1) = ((a / fine).ceil(), (b / fine).floor());
            let light = if f0.is_finite() && f1.is_finite() && f1 >= f0 && f1 - f0 <= 2000.0 {
                (0..=(f1 - f0) as i64)
                    .map(|k| (f0 + k as f64) * fine)
                    .filter(|v| !bold.iter().any(|t| (t - v).abs() < 1e-6 * fine))
                    .collect()
            } else {
                Vec::new()
            };
            (bold, light)
        }
        None => (vec![a, b], Vec::new()),
    };
    LinAxis { a, b, bold, light }
}

impl Ranged for LinAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = (v - self.a) / (self.b - self.a);
        let p = limit.0 as f64 + t * (limit.1 - limit.0) as f64;
        // NaN casts to 0; the clamp keeps far-away points from overflowing the rasteriser.
        p.round().clamp(-1e7, 1e7) as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.a..self.b
    }
}

/// Padded linear axis range (default 0..1).
fn lin_range(b: Option<(f64, f64)>) -> (f64, f64) {
    let Some((a, b)) = b else { return (0.0, 1.0) };
    // Keep the span (and the padding) finite.
    let (a, b) = (a.max(-1e300), b.min(1e300));
    if b - a <= 1e-12 * a.abs().max(b.abs()) || !(b - a).is_finite() {
        let d = if a == 0.0 { 1.0 } else { 0.1 * a.abs() };
        (a - d, b + d)
    } else {
        let p = 0.04 * (b - a);
        (a - p, b + p)
    }
}

/// Tick-label text: plain decimals for moderate magnitudes, scientific notation otherwise.
fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return String::new();
    }
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (1e-3..1e5).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).clamp(0, 7) as usize;
        trim(format!("{v:.decimals$}"))
    } else {
        let s = format!("{v:.2e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m.to_string())),
            None => s,
        }
    }
}

fn configure_mesh<'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    x_label: &str,
    y_label: &str,
    zero_tol: (f64, f64),
) -> Result<(), String>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    // Round-off ticks of a linear axis (e.g. 5.6e-17 for 0) print as "0".
    let fmt_x = |v: &f64| fmt_num(if v.abs() < zero_tol.0 { 0.0 } else { *v });
    let fmt_y = |v: &f64| fmt_num(if v.abs() < zero_tol.1 { 0.0 } else { *v });
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&fmt_x)
        .y_label_formatter(&fmt_y)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 19))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(|e| e.to_string())
}

/// Pixel offsets of the marker polygons: circle, square, triangle, diamond, inverted triangle.
fn marker_shape(kind: usize, r: i32) -> Vec<(i32, i32)> {
    let rf = r as f64;
    let poly = |n: usize, rot: f64, scale: f64| -> Vec<(i32, i32)> {
        (0..n)
            .map(|k| {
                let t = rot + std::f64::consts::TAU * k as f64 / n as f64;
                (
                    (scale * rf * t.cos()).round() as i32,
                    (-scale * rf * t.sin()).round() as i32,
                )
            })
            .collect()
    };
    match kind % 5 {
        0 => poly(16, 0.0, 1.0),
        1 => vec![
            (-r + 1, -r + 1),
            (r - 1, -r + 1),
            (r - 1, r - 1),
            (-r + 1, r - 1),
        ],
        2 => poly(3, std::f64::consts::FRAC_PI_2, 1.2),
        3 => poly(4, 0.0, 1.2),
        _ => poly(3, -std::f64::consts::FRAC_PI_2, 1.2),
    }
}

/// Append unit-square samples along a polyline (for choosing the legend corner).
fn push_segment_samples(out: &mut Vec<(f64, f64)>, pts: &[(f64, f64)]) {
    if pts.len() == 1 {
        out.push(pts[0]);
    }
    for w in pts.windows(2) {
        for k in 0..=8 {
            let t = k as f64 / 8.0;
            out.push((
                w[0].0 + t * (w[1].0 - w[0].0),
                w[0].1 + t * (w[1].1 - w[0].1),
            ));
        }
    }
}

/// Draw the data series (lines split at invalid points, markers) and register their legend entries.
/// Also records the drawn geometry in unit-square coordinates into `unit_pts`.
fn draw_data<'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    series: &[LogLogSeries],
    valid: &dyn Fn(f64, f64) -> bool,
    to_unit: &dyn Fn((f64, f64)) -> (f64, f64),
    unit_pts: &mut Vec<(f64, f64)>,
) -> Result<(), String>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let mut marker_kind = 0usize;
    for (i, s) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|&(x, y)| valid(x, y))
            .collect();
        let markers = !s.line || pts.len() <= 25;
        let kind = marker_kind;
        if markers {
            marker_kind += 1;
        }
        let r = if s.line { 4 } else { 5 };
        if s.line {
            let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for &(x, y) in s.points {
                if valid(x, y) {
                    segments.last_mut().unwrap().push((x, y));
                } else if !segments.last().unwrap().is_empty() {
                    segments.push(Vec::new());
                }
            }
            for seg in segments.iter().filter(|s| !s.is_empty()) {
                chart
                    .draw_series(LineSeries::new(seg.iter().copied(), color.stroke_width(2)))
                    .map_err(|e| e.to_string())?;
                let unit: Vec<_> = seg.iter().map(|&p| to_unit(p)).collect();
                push_segment_samples(unit_pts, &unit);
            }
        } else {
            unit_pts.extend(pts.iter().map(|&p| to_unit(p)));
        }
        if markers {
            let shape = marker_shape(kind, r);
            chart
                .draw_series(
                    pts.iter().map(|&p| {
                        EmptyElement::at(p) + Polygon::new(shape.clone(), color.filled())
                    }),
                )
                .map_err(|e| e.to_string())?;
        }
        if !s.label.is_empty() {
            let line_w = if s.line { 2 } else { 0 };
            let shape = if markers {
                marker_shape(kind, r)
            } else {
                Vec::new()
            };
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                .map_err(|e| e.to_string())?
                .label(s.label)
                .legend(move |(x, y)| {
                    let line_pts = if line_w > 0 {
                        vec![(0, 0), (24, 0)]
                    } else {
                        Vec::new()
                    };
                    let marker: Vec<(i32, i32)> =
                        shape.iter().map(|&(dx, dy)| (dx + 12, dy)).collect();
                    EmptyElement::at((x, y))
                        + PathElement::new(line_pts, color.stroke_width(line_w.max(1)))
                        + Polygon::new(marker, color.filled())
                });
        }
    }
    Ok(())
}

/// The plot-area corner with the fewest drawn points (unit-square coordinates).
fn best_corner(unit_pts: &[(f64, f64)]) -> SeriesLabelPosition {
    let count = |fx: &dyn Fn(f64) -> bool, fy: &dyn Fn(f64) -> bool| {
        unit_pts.iter().filter(|&&(x, y)| fx(x) && fy(y)).count()
    };
    let (lo, hi) = (|v: f64| v < 0.42, |v: f64| v > 0.58);
    // Preference order on ties: upper right, upper left, lower right, lower left.
    let counts = [
        count(&hi, &hi),
        count(&lo, &hi),
        count(&hi, &lo),
        count(&lo, &lo),
    ];
    let best = (0..4).min_by_key(|&k| (counts[k], k)).unwrap_or(0);
    match best {
        0 => SeriesLabelPosition::UpperRight,
        1 => SeriesLabelPosition::UpperLeft,
        2 => SeriesLabelPosition::LowerRight,
        _ => SeriesLabelPosition::LowerLeft,
    }
}

fn draw_legend<'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    pos: SeriesLabelPosition,
) -> Result<(), String>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .position(pos)
        .margin(14)
        .legend_area_size(30)
        .label_font((FONT, 16))
        .background_style(WHITE.mix(0.88))
        .border_style(RGBColor(150, 150, 150))
        .draw()
        .map_err(|e| e.to_string())
}

fn draw_no_data(root: &Root<'_>) -> Result<(), String> {
    let (w, h) = root.dim_in_pixel();
    let style = TextStyle::from((FONT, 28).into_font())
        .color(&RGBColor(150, 150, 150))
        .pos(Pos::new(HPos::Center, VPos::Center));
    root.draw(&Text::new(
        "no data",
        ((w / 2) as i32, (h / 2) as i32),
        style,
    ))
    .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{names, png_size, read_rgb};
    use super::*;

    /// Pixel (column, row) of a data point, from the plot area and the axis ranges alone: the
    /// left/bottom edge is the axis start, the right/top edge its end, log or linear in between.
    fn to_pixel(a: &PlotArea, (x, y): (f64, f64)) -> (f64, f64) {
        let (x0, x1, y0, y1) = a.range;
        let t = |v: f64, lo: f64, hi: f64| {
            if a.log {
                (v / lo).ln() / (hi / lo).ln()
            } else {
                (v - lo) / (hi - lo)
            }
        };
        let (left, right) = (a.px.start as f64, (a.px.end - 1) as f64);
        let (top, bottom) = (a.py.start as f64, (a.py.end - 1) as f64);
        (
            left + t(x, x0, x1) * (right - left),
            bottom - t(y, y0, y1) * (bottom - top),
        )
    }

    /// Pixels of exactly `color`.
    fn pixels_of(w: usize, rgb: &[u8], color: RGBColor) -> Vec<(f64, f64)> {
        rgb.chunks(3)
            .enumerate()
            .filter(|(_, p)| p == &[color.0, color.1, color.2])
            .map(|(i, _)| ((i % w) as f64, (i / w) as f64))
            .collect()
    }

    fn dist_to_polyline(p: (f64, f64), line: &[(f64, f64)]) -> f64 {
        let seg = |a: (f64, f64), b: (f64, f64)| {
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
        };
        if line.len() == 1 {
            return seg(line[0], line[0]);
        }
        line.windows(2)
            .map(|w| seg(w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    }

    /// Points every pixel along a polyline (in pixel coordinates).
    fn along(line: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for w in line.windows(2) {
            let n = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1).ceil().max(1.0) as usize;
            for k in 0..n {
                let t = k as f64 / n as f64;
                out.push((
                    w[0].0 + t * (w[1].0 - w[0].0),
                    w[0].1 + t * (w[1].1 - w[0].1),
                ));
            }
        }
        out
    }

    /// The pixels of `color` hug the polyline `line` (data coordinates): none farther than `off`
    /// from it, and at least `covered` of the points along it have one within 2 pixels.
    fn assert_curve(
        name: &str,
        area: &PlotArea,
        (w, rgb): (usize, &[u8]),
        color: RGBColor,
        line: &[(f64, f64)],
        off: f64,
        covered: f64,
    ) {
        let line: Vec<(f64, f64)> = line.iter().map(|&p| to_pixel(area, p)).collect();
        let pix = pixels_of(w, rgb, color);
        assert!(!pix.is_empty(), "{name}: no pixel of its colour");
        for &p in &pix {
            let d = dist_to_polyline(p, &line);
            assert!(d <= off, "{name}: pixel {p:?} is {d:.1} px off the curve");
        }
        let samples = if line.len() == 1 {
            line.clone()
        } else {
            along(&line)
        };
        let hit = samples
            .iter()
            .filter(|s| pix.iter().any(|p| (p.0 - s.0).hypot(p.1 - s.1) <= 2.0))
            .count();
        let frac = hit as f64 / samples.len() as f64;
        assert!(
            frac >= covered,
            "{name}: only {:.0} % of the curve is drawn",
            100.0 * frac
        );
    }

    /// The pixels of `color` are the markers at `points` (data coordinates): each marker has pixels
    /// of the colour at its centre, and none lies farther than `r` from a marker's centre.
    fn assert_markers(
        name: &str,
        area: &PlotArea,
        (w, rgb): (usize, &[u8]),
        color: RGBColor,
        points: &[(f64, f64)],
        r: f64,
    ) {
        let centres: Vec<(f64, f64)> = points.iter().map(|&p| to_pixel(area, p)).collect();
        let pix = pixels_of(w, rgb, color);
        for c in &centres {
            let near = pix
                .iter()
                .filter(|p| (p.0 - c.0).hypot(p.1 - c.1) <= 2.0)
                .count();
            assert!(near >= 5, "{name}: no marker at {c:?}");
        }
        for p in &pix {
            let d = centres
                .iter()
                .map(|c| (p.0 - c.0).hypot(p.1 - c.1))
                .fold(f64::INFINITY, f64::min);
            assert!(d <= r, "{name}: pixel {p:?} is {d:.1} px from every marker");
        }
    }

    #[test]
    fn loglog_png_writes_chart() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("loglog.png");
        let a: Vec<(f64, f64)> = (1..50)
            .map(|i| (i as f64, (i as f64).powf(1.0 / 3.0)))
            .collect();
        let b: Vec<(f64, f64)> = (1..10)
            .map(|i| (10.0 * i as f64, 0.5 * (i as f64)))
            .collect();
        loglog_png(
            &path,
            "L(t)",
            "t",
            "L",
            &[
                LogLogSeries {
                    label: "a",
                    points: &a,
                    line: true,
                },
                LogLogSeries {
                    label: "b",
                    points: &b,
                    line: false,
                },
            ],
            &[PowerLaw {
                label: "t^(1/3)",
                slope: 1.0 / 3.0,
                through: (1.0, 1.0),
                span: None,
            }],
        )
        .unwrap();
        assert_eq!(png_size(&path), CHART_SIZE);
        assert_eq!(names(dir.path()), vec!["loglog.png".to_string()]);
    }

    #[test]
    fn loglog_png_survives_nan_empty_and_nonpositive_data() {
        let dir = tempfile::tempdir().unwrap();
        let nan = [
            (f64::NAN, 1.0),
            (1.0, f64::NAN),
            (2.0, 3.0),
            (f64::INFINITY, 2.0),
            (-1.0, 1.0),
            (3.0, 0.0),
            (4.0, 5.0),
        ];
        let only_bad = [(f64::NAN, f64::NAN), (0.0, 1.0), (-2.0, -3.0)];
        let single = [(5.0, 5.0)];
        let lines = [
            PowerLaw {
                label: "nan slope",
                slope: f64::NAN,
                through: (1.0, 1.0),
                span: None,
            },
            PowerLaw {
                label: "bad anchor",
                slope: 1.0,
                through: (-1.0, 1.0),
                span: None,
            },
            PowerLaw {
                label: "huge",
                slope: 1e6,
                through: (1.0, 1.0),
                span: None,
            },
            PowerLaw {
                label: "",
                slope: -1.0,
                through: (2.0, 3.0),
                span: None,
            },
        ];
        let cases: Vec<(&str, Vec<LogLogSeries>)> = vec![
            (
                "mixed",
                vec![
                    LogLogSeries {
                        label: "nan",
                        points: &nan,
                        line: true,
                    },
                    LogLogSeries {
                        label: "empty",
                        points: &[],
                        line: true,
                    },
                    LogLogSeries {
                        label: "",
                        points: &nan,
                        line: false,
                    },
                ],
            ),
            (
                "bad",
                vec![LogLogSeries {
                    label: "bad",
                    points: &only_bad,
                    line: false,
                }],
            ),
            (
                "single",
                vec![LogLogSeries {
                    label: "one",
                    points: &single,
                    line: true,
                }],
            ),
            ("none", vec![]),
        ];
        for (name, series) in &cases {
            let path = dir.path().join(format!("{name}.png"));
            let r = loglog_png(&path, name, "x", "y", series, &lines);
            eprintln!("{name}: {r:?}");
            match r {
                Ok(()) => assert_eq!(png_size(&path), CHART_SIZE),
                Err(e) => assert!(e.contains(&path.display().to_string()), "{e}"),
            }
        }
        // Lots of series: colours and markers cycle.
        let many: Vec<Vec<(f64, f64)>> = (1..30)
            .map(|k| vec![(1.0, k as f64), (10.0, 2.0 * k as f64)])
            .collect();
        let labels: Vec<String> = (1..30).map(|k| format!("s{k}")).collect();
        let s: Vec<LogLogSeries> = many
            .iter()
            .zip(&labels)
            .enumerate()
            .map(|(k, (p, l))| LogLogSeries {
                label: l,
                points: p,
                line: k % 2 == 0,
            })
            .collect();
        loglog_png(&dir.path().join("many.png"), "many", "x", "y", &s, &[]).unwrap();
        // Tiny and huge magnitudes.
        let ext = [(1e-300, 1e300), (1e300, 1e-300), (1.0, 1.0)];
        let p = dir.path().join("extreme.png");
        let r = loglog_png(
            &p,
            "",
            "",
            "",
            &[LogLogSeries {
                label: "e",
                points: &ext,
                line: true,
            }],
            &[],
        );
        eprintln!("extreme: {r:?}");
        match r {
            Ok(()) => assert_eq!(png_size(&p), CHART_SIZE),
            Err(e) => assert!(e.contains(&p.display().to_string()), "{e}"),
        }
    }

    #[test]
    fn lines_png_writes_chart_and_handles_degenerate_data() {
        let dir = tempfile::tempdir().unwrap();
        let prof: Vec<(f64, f64)> = (0..64)
            .map(|i| (i as f64 / 63.0, (i as f64 / 10.0).sin()))
            .collect();
        let flat = [
            (0.0, 0.5),
            (1.0, 0.5),
            (f64::NAN, 0.2),
            (2.0, f64::INFINITY),
        ];
        let path = dir.path().join("lines.png");
        lines_png(
            &path,
            "profile",
            "y",
            "c",
            &[
                LogLogSeries {
                    label: "t = 1",
                    points: &prof,
                    line: true,
                },
                LogLogSeries {
                    label: "flat",
                    points: &flat,
                    line: false,
                },
            ],
        )
        .unwrap();
        assert_eq!(png_size(&path), CHART_SIZE);
        for (name, pts) in [
            ("empty", &[][..]),
            ("point", &[(0.0, 0.0)][..]),
            ("nan", &[(f64::NAN, f64::NAN)][..]),
        ] {
            let p = dir.path().join(format!("{name}.png"));
            lines_png(
                &p,
                name,
                "x",
                "y",
                &[LogLogSeries {
                    label: name,
                    points: pts,
                    line: true,
                }],
            )
            .unwrap();
            assert_eq!(png_size(&p), CHART_SIZE);
        }
        lines_png(&dir.path().join("noseries.png"), "", "", "", &[]).unwrap();
        let huge = [(-1e308, -1e308), (1e308, 1e308), (0.0, 5e-324)];
        let p = dir.path().join("huge.png");
        let r = lines_png(
            &p,
            "huge",
            "x",
            "y",
            &[LogLogSeries {
                label: "h",
                points: &huge,
                line: true,
            }],
        );
        if r.is_ok() {
            assert_eq!(png_size(&p), CHART_SIZE);
        }
    }

    #[test]
    fn loglog_png_draws_each_series_where_its_data_is() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("curves.png");
        // No labels, so no legend box repeats the colours.
        let a: Vec<(f64, f64)> = (1..50)
            .map(|i| (i as f64, (i as f64).powf(1.0 / 3.0)))
            .collect();
        let b: Vec<(f64, f64)> = (1..10)
            .map(|i| (10.0 * i as f64, 0.5 * (i as f64)))
            .collect();
        let skipped = || PowerLaw {
            label: "",
            slope: f64::NAN,
            through: (1.0, 1.0),
            span: None,
        };
        // The third reference line (its colour is its position in the list): y = 30/x.
        let law = PowerLaw {
            label: "",
            slope: -1.0,
            through: (10.0, 3.0),
            span: None,
        };
        // The fourth, y = 0.2 over x in [3, 200], which the data clip to [3, 90].
        let short = PowerLaw {
            label: "",
            slope: 0.0,
            through: (1.0, 0.2),
            span: Some((3.0, 200.0)),
        };
        let area = loglog_chart(
            &path,
            "curves",
            "t",
            "L",
            &[
                LogLogSeries {
                    label: "",
                    points: &a,
                    line: true,
                },
                LogLogSeries {
                    label: "",
                    points: &b,
                    line: false,
                },
            ],
            &[skipped(), skipped(), law, short],
        )
        .unwrap();
        let (w, h, rgb) = read_rgb(&path);
        assert_eq!((w as u32, h as u32), CHART_SIZE);
        assert!(area.log);
        // The axes cover the data and the line (y from 30/90 to 30) with a margin.
        let (x0, x1, y0, y1) = area.range;
        assert!(
            x0 < 1.0 && x1 > 90.0 && y0 < 30.0 / 90.0 && y1 > 30.0,
            "{:?}",
            area.range
        );
        let img = (w, &rgb[..]);
        // A line of 49 points (more than 25: no markers), drawn over its whole length; where
        // the markers or the reference line cross it they cover a few of its pixels.
        assert_curve("line a", &area, img, COLORS[0], &a, 3.0, 0.95);
        assert_markers("markers b", &area, img, COLORS[1], &b, 7.5);
        // Dashed 10 on, 6 off, over the data's x range.
        let law_pts = [(1.0, 30.0), (90.0, 30.0 / 90.0)];
        assert_curve("power law", &area, img, REF_COLORS[2], &law_pts, 3.0, 0.5);
        let short_pts = [(3.0, 0.2), (90.0, 0.2)];
        assert_curve(
            "spanned law",
            &area,
            img,
            REF_COLORS[3],
            &short_pts,
            3.0,
            0.5,
        );
    }

    #[test]
    fn lines_png_draws_each_series_where_its_data_is() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("profile.png");
        let prof: Vec<(f64, f64)> = (0..64)
            .map(|i| (i as f64 / 63.0, (i as f64 / 10.0).sin()))
            .collect();
        // Non-finite points are skipped, so only the two markers at c = 0.5 remain.
        let flat = [
            (0.0, 0.5),
            (1.0, 0.5),
            (f64::NAN, 0.2),
            (2.0, f64::INFINITY),
        ];
        let area = lines_chart(
            &path,
            "profile",
            "y",
            "c",
            &[
                LogLogSeries {
                    label: "",
                    points: &prof,
                    line: true,
                },
                LogLogSeries {
                    label: "",
                    points: &flat,
                    line: false,
                },
            ],
        )
        .unwrap();
        let (w, _, rgb) = read_rgb(&path);
        assert!(!area.log);
        let (x0, x1, y0, y1) = area.range;
        assert!(x0 < 0.0 && x1 > 1.0 && x1 < 2.0, "{:?}", area.range);
        assert!(y0 < -1.0 + 1e-3 && y1 > 1.0 - 1e-3, "{:?}", area.range);
        let img = (w, &rgb[..]);
        assert_curve("profile", &area, img, COLORS[0], &prof, 3.0, 0.95);
        assert_markers("flat", &area, img, COLORS[1], &flat[..2], 7.5);
    }

    #[test]
    fn tick_helpers() {
        assert_eq!(fmt_num(0.0), "0");
        assert_eq!(fmt_num(0.30000000000000004), "0.3");
        assert_eq!(fmt_num(1000.0), "1000");
        assert_eq!(fmt_num(-2.5), "-2.5");
        assert_eq!(fmt_num(1e-5), "1e-5");
        assert_eq!(fmt_num(1e-61), "1e-61");
        assert_eq!(fmt_num(2.5e6), "2.5e6");
        assert_eq!(fmt_num(f64::NAN), "");
        let (bold, light) = log_ticks(0.9, 1100.0);
        assert_eq!(bold, vec![1.0, 10.0, 100.0, 1000.0]);
        assert!(light.contains(&20.0) && !light.contains(&10.0));
        let (bold, _) = log_ticks(3.0, 40.0);
        assert_eq!(bold, vec![5.0, 10.0, 20.0]);
        let (bold, _) = log_ticks(0.45, 0.55);
        assert!(
            bold.len() >= 3 && bold.iter().all(|v| (0.45..=0.55).contains(v)),
            "{bold:?}"
        );
        let (bold, light) = log_ticks(1e-40, 1e40);
        assert!(bold.len() <= 11 && light.is_empty(), "{bold:?}");
        let (a, b) = log_range(Some((5.0, 5.0)));
        assert!(a < 5.0 && b > 5.0);
        let (a, b) = lin_range(Some((0.0, 0.0)));
        assert!(a < 0.0 && b > 0.0);
    }
}
