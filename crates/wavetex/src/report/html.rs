//! `index.html`: one self-contained page (inline CSS, relative links only) showing the headline
//! figures, both plots, every figure grid, and a table of all points with every field.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::plots::format_bytes;
use super::{EvalReport, ImageScore};

/// The grid files of one view.
pub(crate) struct GridEntry {
    pub view: String,
    pub fig10: String,
    pub fig12: Option<String>,
}

const CSS: &str = "body{font-family:sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;\
color:#222;background:#fff}h1{margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ccc}\
.cards{display:flex;flex-wrap:wrap;gap:.8em}.card{border:1px solid #ccc;border-radius:6px;\
padding:.6em .9em;background:#f7f9fc}.card b{display:block;font-size:1.1em}\
table{border-collapse:collapse;font-size:.9em}th,td{border:1px solid #ccc;padding:.3em .5em;\
text-align:right;vertical-align:top}th{background:#eef2f7}td.l{text-align:left}\
img{max-width:100%;border:1px solid #ddd}figure{margin:1em 0}figcaption{color:#555}\
pre{background:#f4f4f4;padding:.8em;overflow:auto}.muted{color:#777}";

/// Escapes text for HTML element content and attribute values.
pub(crate) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

fn num(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "n/a".into()
    }
}

fn score(s: Option<&ImageScore>) -> (String, String) {
    match s {
        Some(s) => (num(s.rmse8, 3), num(s.psnr, 2)),
        None => ("—".into(), "—".into()),
    }
}

fn map_list<V>(m: &BTreeMap<String, V>, fmt: impl Fn(&V) -> String) -> String {
    if m.is_empty() {
        return "—".into();
    }
    m.iter()
        .map(|(k, v)| format!("{}: {}", escape(k), fmt(v)))
        .collect::<Vec<_>>()
        .join("<br>")
}

/// Builds the page. `plot_files` are the plot file names (PNG and SVG pairs, in that order).
pub(crate) fn index_html(report: &EvalReport, plot_files: &[&str], grids: &[GridEntry]) -> String {
    let mut h = String::new();
    let capture = escape(&report.capture);
    // `write!` to a String cannot fail; results are ignored deliberately.
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>wavetex evaluation: {capture}</title><style>{CSS}</style></head><body>\n\
         <h1>wavetex evaluation report</h1>\n<p>Capture: <code>{capture}</code> · \
         data: <a href=\"report.json\">report.json</a></p>\n"
    );

    if !report.warnings.is_empty() {
        h.push_str("<h2>Capture warnings</h2>\n<ul class=\"warnings\">\n");
        for w in &report.warnings {
            let _ = writeln!(h, "<li>{}</li>", escape(w));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("<h2>Headline figures</h2>\n<div class=\"cards\">\n");
    if let Some(m) = &report.model_only {
        let _ = writeln!(
            h,
            "<div class=\"card\">reflection model only<b>{} dB</b>RMSE {} (8-bit)</div>",
            num(m.psnr, 2),
            num(m.rmse8, 3)
        );
    }
    for p in &report.points {
        let held = p
            .heldout
            .map(|s| format!("<br>held-out {} dB", num(s.psnr, 2)))
            .unwrap_or_default();
        let _ = writeln!(
            h,
            "<div class=\"card\">keep {}%<b>{} dB</b>{} · {}:1{held}</div>",
            p.keep,
            num(p.input.psnr, 2),
            format_bytes(&(p.bytes as f64)),
            num(p.ratio, 1),
        );
    }
    if report.points.is_empty() {
        h.push_str("<p class=\"muted\">No points were measured.</p>\n");
    }
    h.push_str("</div>\n");

    h.push_str("<h2>Plots</h2>\n");
    let captions = [
        "Residual RMSE per component vs keep ratio (Figure 11)",
        "Image PSNR vs file size",
        "Every codec: PSNR vs file size, input views",
        "Every codec: RMSE vs file size, input views",
        "Every codec: PSNR vs file size, held-out views",
        "Every codec: RMSE vs file size, held-out views",
    ];
    for (i, pair) in plot_files.chunks(2).enumerate() {
        let png = escape(pair[0]);
        let svg = pair.get(1).map(|s| escape(s)).unwrap_or_default();
        let cap = captions.get(i).copied().unwrap_or("plot");
        let _ = writeln!(
            h,
            "<figure><img src=\"{png}\" alt=\"{cap}\"><figcaption>{cap} · \
             <a href=\"{png}\">PNG</a> · <a href=\"{svg}\">SVG</a></figcaption></figure>"
        );
    }

    h.push_str(
        "<h2>All points</h2>\n<table>\n<tr><th>keep %</th><th>bytes</th><th>ratio</th>\
        <th>bits / coef.</th><th>residual RMSE diffuse</th><th>residual RMSE specular</th>\
        <th>input RMSE (8-bit)</th><th>input PSNR (dB)</th><th>held-out RMSE (8-bit)</th>\
        <th>held-out PSNR (dB)</th><th>novel RMSE (8-bit)</th><th>relit RMSE (8-bit)</th>\
        <th>seconds</th><th>section bytes</th></tr>\n",
    );
    for p in &report.points {
        let (irm, ips) = score(Some(&p.input));
        let (hrm, hps) = score(p.heldout.as_ref());
        let (nrm, _) = score(p.heldout_novel.as_ref());
        let (rrm, _) = score(p.heldout_relit.as_ref());
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{irm}</td><td>{ips}</td><td>{hrm}</td><td>{hps}</td><td>{nrm}</td>\
             <td>{rrm}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>",
            num(p.keep, 3),
            p.bytes,
            num(p.ratio, 2),
            num(p.bits_per_coefficient, 3),
            num(p.residual_rmse.diffuse, 3),
            num(p.residual_rmse.specular, 3),
            map_list(&p.seconds, |v| num(*v, 3)),
            map_list(&p.sections, |v| v.to_string()),
        );
    }
    h.push_str("</table>\n");

    if !report.reference.is_empty() {
        h.push_str(
            "<h2>Reference curves</h2>\n<table>\n<tr><th>label</th><th>bytes</th>\
            <th>RMSE (8-bit)</th></tr>\n",
        );
        for r in &report.reference {
            let _ = writeln!(
                h,
                "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td></tr>",
                escape(&r.label),
                r.bytes,
                num(r.rmse8, 3)
            );
        }
        h.push_str("</table>\n");
    }

    if !grids.is_empty() {
        h.push_str("<h2>Views</h2>\n");
    }
    for g in grids {
        let view = escape(&g.view);
        let _ = writeln!(
            h,
            "<h3>{view}</h3>\n<figure><img src=\"{f}\" alt=\"{view}: model only, \
             Wavelet-Texture, input\"><figcaption>Reflection model only | Wavelet-Texture | input \
             (Figure 10)</figcaption></figure>",
            f = escape(&g.fig10)
        );
        if let Some(f12) = &g.fig12 {
            let _ = writeln!(
                h,
                "<figure><img src=\"{f}\" alt=\"{view} across keep ratios\"><figcaption>\
                 {view} across keep ratios (Figure 12)</figcaption></figure>",
                f = escape(f12)
            );
        }
    }

    let summary =
        serde_json::to_string_pretty(&report.summary).unwrap_or_else(|e| format!("({e})"));
    let _ = write!(
        h,
        "<h2>Capture summary</h2>\n<pre>{}</pre>\n</body></html>\n",
        escape(&summary)
    );
    h
}
