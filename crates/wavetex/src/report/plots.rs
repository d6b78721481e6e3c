//! The plots of the report, each drawn once to a bitmap (PNG) and once to SVG.
//!
//! - `residual_rmse`: residual RMSE per component vs keep % on a log axis (Figure 11);
//! - `psnr_bytes`: PSNR against input and held-out views vs file bytes (log axis), with any
//!   reference curves and the reflection-model-only level as a dashed line;
//! - with `eval --codec` ([`EvalReport::codecs`]): `codecs_psnr_input`, `codecs_rmse_input` and,
//!   when there are held-out views, `codecs_psnr_heldout`, `codecs_rmse_heldout`: one curve per
//!   residual codec against file bytes.
//!
//! Non-finite values and non-positive x values (which a log axis cannot show) are left out.

use std::collections::BTreeMap;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::font::{ensure_font, FAMILY};
use super::{psnr_from_rmse8, EvalPoint, EvalReport, ImageScore, ReportError, Rgb8Image};

const WIDTH: u32 = 900;
const HEIGHT: u32 = 560;

/// One plot, rendered both ways.
pub(crate) struct RenderedPlot {
    pub png_name: String,
    pub png: Rgb8Image,
    pub svg_name: String,
    pub svg: String,
}

/// A named polyline with its colour.
struct Series {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
    /// Text drawn beside each point (the keep ratio), or none.
    point_labels: Vec<String>,
}

/// Data of one chart, backend independent.
struct Chart {
    caption: String,
    x_desc: String,
    y_desc: String,
    x_format: fn(&f64) -> String,
    series: Vec<Series>,
    /// Horizontal dashed reference line (label, y).
    hline: Option<(String, f64)>,
    /// Default x range when no series has a point.
    default_x: (f64, f64),
    /// Whether the y axis starts at zero (otherwise it is fitted to the data).
    y_from_zero: bool,
    /// Where the legend goes (the corner the curves usually leave empty).
    legend: SeriesLabelPosition,
}

const BLUE_: RGBColor = RGBColor(31, 119, 180);
const ORANGE_: RGBColor = RGBColor(255, 127, 14);
const GREEN_: RGBColor = RGBColor(44, 160, 44);
const REFERENCE_COLORS: [RGBColor; 5] = [
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
];
const CODEC_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
const GREY_: RGBColor = RGBColor(110, 110, 110);

/// Renders both plots of `report`.
pub(crate) fn render_plots(report: &EvalReport) -> Result<Vec<RenderedPlot>, ReportError> {
    ensure_font()?;
    let mut out = vec![
        render("residual_rmse", &residual_chart(report))?,
        render("psnr_bytes", &psnr_chart(report))?,
    ];
    if !report.codecs.is_empty() {
        let held = report
            .codecs
            .iter()
            .any(|c| c.points.iter().any(|p| p.heldout.is_some()));
        for views in [false, true].into_iter().filter(|&h| !h || held) {
            for psnr in [true, false] {
                let chart = codecs_chart(report, views, psnr);
                let stem = format!(
                    "codecs_{}_{}",
                    if psnr { "psnr" } else { "rmse" },
                    if views { "heldout" } else { "input" }
                );
                out.push(render(&stem, &chart)?);
            }
        }
    }
    Ok(out)
}

/// Every codec's curve against file bytes: PSNR or RMSE, of the input or the held-out views.
fn codecs_chart(report: &EvalReport, heldout: bool, psnr: bool) -> Chart {
    let series = report
        .codecs
        .iter()
        .enumerate()
        .map(|(i, c)| Series {
            label: c.codec.clone(),
            color: CODEC_COLORS[i % CODEC_COLORS.len()],
            points: c
                .points
                .iter()
                .filter_map(|p| {
                    let s = if heldout { p.heldout } else { Some(p.input) }?;
                    Some((p.bytes as f64, if psnr { s.psnr } else { s.rmse8 }))
                })
                .collect(),
            point_labels: Vec::new(),
        })
        .collect();
    let views = if heldout { "held-out" } else { "input" };
    Chart {
        caption: format!(
            "{} vs file size, {views} views, per residual codec",
            if psnr { "PSNR" } else { "RMSE" }
        ),
        x_desc: "bytes (log scale)".into(),
        y_desc: if psnr {
            "PSNR (dB, 8-bit sRGB, object pixels)".into()
        } else {
            "RMSE (8-bit sRGB, object pixels)".into()
        },
        x_format: format_bytes,
        series,
        hline: None,
        default_x: (1e3, 1e6),
        y_from_zero: !psnr,
        legend: if psnr {
            SeriesLabelPosition::LowerRight
        } else {
            SeriesLabelPosition::UpperRight
        },
    }
}

fn residual_chart(report: &EvalReport) -> Chart {
    let diffuse = report
        .points
        .iter()
        .map(|p| (p.keep, p.residual_rmse.diffuse))
        .collect();
    let specular = report
        .points
        .iter()
        .map(|p| (p.keep, p.residual_rmse.specular))
        .collect();
    Chart {
        caption: "Residual RMSE vs keep ratio (Figure 11)".into(),
        x_desc: "coefficients kept (%, log scale)".into(),
        y_desc: "residual RMSE (8-bit units)".into(),
        x_format: format_percent,
        series: vec![
            Series {
                label: "diffuse".into(),
                color: BLUE_,
                points: diffuse,
                point_labels: Vec::new(),
            },
            Series {
                label: "specular".into(),
                color: ORANGE_,
                points: specular,
                point_labels: Vec::new(),
            },
        ],
        hline: None,
        default_x: (0.1, 100.0),
        y_from_zero: true,
        legend: SeriesLabelPosition::UpperRight,
    }
}

fn psnr_chart(report: &EvalReport) -> Chart {
    let mut series = vec![Series {
        label: "Wavelet-Texture vs input views".into(),
        color: BLUE_,
        points: report
            .points
            .iter()
            .map(|p| (p.bytes as f64, p.input.psnr))
            .collect(),
        // Each point labelled with its keep ratio (the other curves share the file sizes).
        point_labels: report
            .points
            .iter()
            .map(|p| format!("keep {}", format_percent(&p.keep)))
            .collect(),
    }];
    // Novel and relit views apart (a model predicts them differently); reports without the
    // split have the held-out views together.
    let held = |label: &str, color, f: &dyn Fn(&EvalPoint) -> Option<ImageScore>| {
        let points: Vec<(f64, f64)> = report
            .points
            .iter()
            .filter_map(|p| f(p).map(|h| (p.bytes as f64, h.psnr)))
            .collect();
        (!points.is_empty()).then(|| Series {
            label: label.into(),
            color,
            points,
            point_labels: Vec::new(),
        })
    };
    let novel = held("Wavelet-Texture vs novel views", GREEN_, &|p| {
        p.heldout_novel
    });
    let relit = held("Wavelet-Texture vs relit views", ORANGE_, &|p| {
        p.heldout_relit
    });
    if novel.is_none() && relit.is_none() {
        series.extend(held("Wavelet-Texture vs held-out views", GREEN_, &|p| {
            p.heldout
        }));
    }
    series.extend(novel);
    series.extend(relit);
    let mut by_label: BTreeMap<&str, Vec<(f64, f64)>> = BTreeMap::new();
    for r in &report.reference {
        by_label
            .entry(r.label.as_str())
            .or_default()
            .push((r.bytes as f64, psnr_from_rmse8(r.rmse8)));
    }
    for (i, (label, mut pts)) in by_label.into_iter().enumerate() {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        series.push(Series {
            label: label.to_string(),
            color: REFERENCE_COLORS[i % REFERENCE_COLORS.len()],
            points: pts,
            point_labels: Vec::new(),
        });
    }
    Chart {
        caption: "Image PSNR vs file size".into(),
        x_desc: "bytes (log scale)".into(),
        y_desc: "PSNR (dB, 8-bit sRGB, object pixels)".into(),
        x_format: format_bytes,
        series,
        hline: report
            .model_only
            .map(|m| ("reflection model only vs input".to_string(), m.psnr)),
        default_x: (1e3, 1e6),
        y_from_zero: false,
        legend: SeriesLabelPosition::UpperLeft,
    }
}

fn render(stem: &str, chart: &Chart) -> Result<RenderedPlot, ReportError> {
    let mut buf = vec![255u8; WIDTH as usize * HEIGHT as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (WIDTH, HEIGHT)).into_drawing_area();
        draw_chart(&root, chart).map_err(|e| plot_err(stem, "png", e))?;
        root.present().map_err(|e| plot_err(stem, "png", e))?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        draw_chart(&root, chart).map_err(|e| plot_err(stem, "svg", e))?;
        root.present().map_err(|e| plot_err(stem, "svg", e))?;
    }
    Ok(RenderedPlot {
        png_name: format!("{stem}.png"),
        png: Rgb8Image {
            width: WIDTH,
            height: HEIGHT,
            data: buf,
        },
        svg_name: format!("{stem}.svg"),
        svg,
    })
}

fn plot_err(stem: &str, kind: &str, e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot {
        what: format!("{stem}.{kind}: {e}"),
    }
}

/// Points of a series that a log-x chart can show.
fn usable(points: &[(f64, f64)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    points
        .iter()
        .copied()
        .filter(|&(x, y)| x.is_finite() && x > 0.0 && y.is_finite())
}

fn x_range(chart: &Chart) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &chart.series {
        for (x, _) in usable(&s.points) {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if lo > hi {
        return chart.default_x;
    }
    // A factor 1.6 of margin on each side keeps the end points off the frame.
    (lo / 1.6, hi * 1.6)
}

fn y_range(chart: &Chart) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &chart.series {
        for (_, y) in usable(&s.points) {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if let Some((_, y)) = chart.hline.as_ref().filter(|(_, y)| y.is_finite()) {
        lo = lo.min(*y);
        hi = hi.max(*y);
    }
    if lo > hi {
        return (0.0, 1.0);
    }
    if chart.y_from_zero {
        let top = if hi > 0.0 { hi * 1.15 } else { 1.0 };
        (lo.min(0.0), top)
    } else {
        let pad = ((hi - lo) * 0.1).max(1.0);
        ((lo - pad).max(0.0), hi + pad)
    }
}

fn draw_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &Chart,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (x0, x1) = x_range(chart);
    let (y0, y1) = y_range(chart);
    let mut ctx = ChartBuilder::on(root)
        .caption(&chart.caption, (FAMILY, 26).into_font())
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(72)
        .build_cartesian_2d(
            (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
            y0..y1,
        )?;
    ctx.configure_mesh()
        .x_desc(chart.x_desc.as_str())
        .y_desc(chart.y_desc.as_str())
        .x_label_formatter(&|x: &f64| (chart.x_format)(x))
        .y_label_formatter(&|y: &f64| format!("{y:.1}"))
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()?;

    let mut any_label = false;
    for s in &chart.series {
        let pts: Vec<(f64, f64)> = usable(&s.points).collect();
        if pts.is_empty() {
            continue;
        }
        let color = s.color;
        ctx.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
        ctx.draw_series(pts.iter().map(|&p| Circle::new(p, 5, color.filled())))?;
        let labelled = s
            .points
            .iter()
            .zip(&s.point_labels)
            .filter(|((x, y), _)| x.is_finite() && *x > 0.0 && y.is_finite());
        ctx.draw_series(labelled.map(|(&p, l)| {
            EmptyElement::at(p)
                + Text::new(l.clone(), (8, 6), (FAMILY, 14).into_font().color(&color))
        }))?;
        any_label = true;
    }
    if let Some((label, y)) = chart.hline.as_ref().filter(|(_, y)| y.is_finite()) {
        let style = GREY_.stroke_width(2);
        ctx.draw_series(DashedLineSeries::new(
            vec![(x0, *y), (x1, *y)],
            10,
            6,
            style,
        ))?
        .label(label.as_str())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        any_label = true;
    }
    if any_label {
        ctx.configure_series_labels()
            .position(chart.legend.clone())
            .label_font((FAMILY, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    Ok(())
}

fn format_percent(v: &f64) -> String {
    if *v >= 10.0 {
        format!("{v:.0}%")
    } else if *v >= 1.0 {
        format!("{v:.1}%")
    } else {
        format!("{v:.2}%")
    }
}

/// Tick positions of a log axis over `[lo, hi]`: every `m x 10^k` with `m` in {1, 2, 5} (labels
/// that never collide), or with `m` in 1..=9 where the range holds fewer than two of those (a
/// narrow range, e.g. two keeps close together), so an axis always has labelled ticks.
pub(crate) fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
        return Vec::new();
    }
    let k0 = lo.log10().floor() as i32;
    let k1 = hi.log10().ceil() as i32;
    let with = |ms: &[f64]| -> Vec<f64> {
        (k0..=k1)
            .flat_map(|k| ms.iter().map(move |m| m * 10f64.powi(k)))
            .filter(|v| *v >= lo && *v <= hi)
            .collect()
    };
    let coarse = with(&[1.0, 2.0, 5.0]);
    if coarse.len() >= 2 {
        coarse
    } else {
        with(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    }
}

/// Human-readable byte counts (decimal units).
pub(crate) fn format_bytes(v: &f64) -> String {
    let v = *v;
    if v >= 1e9 {
        format!("{:.1} GB", v / 1e9)
    } else if v >= 1e6 {
        format!("{:.1} MB", v / 1e6)
    } else if v >= 1e3 {
        format!("{:.1} kB", v / 1e3)
    } else {
        format!("{v:.0} B")
    }
}

#[cfg(test)]
mod tick_tests {
    use super::log_ticks;

    #[test]
    fn log_axes_always_have_labelled_ticks() {
        // A wide range: 1, 2, 5 per decade.
        assert_eq!(
            log_ticks(8e3, 1.2e6),
            vec![1e4, 2e4, 5e4, 1e5, 2e5, 5e5, 1e6]
        );
        // `eval --keep 1,5`: 28 and 81 kB, padded by 1.6 -> two 1-2-5 ticks, 20k and 50k, 100k.
        assert_eq!(log_ticks(28e3 / 1.6, 81e3 * 1.6), vec![2e4, 5e4, 1e5]);
        // Narrower than two 1-2-5 ticks: every integer mantissa.
        assert_eq!(log_ticks(31e3, 48e3), vec![4e4]);
        assert_eq!(log_ticks(21e3, 48e3), vec![3e4, 4e4]);
        // Nothing to draw for an empty or invalid range.
        assert!(log_ticks(0.0, 10.0).is_empty());
        // The labels are distinct (no "100.0 kB" twice).
        let t = log_ticks(1e3, 1e7);
        let labels: Vec<String> = t.iter().map(super::format_bytes).collect();
        let mut d = labels.clone();
        d.dedup();
        assert_eq!(d, labels);
    }
}
