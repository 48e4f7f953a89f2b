//! Tiny SVG writers: line plots, grouped bar charts and heat maps.

use std::fmt::Write;

const W: f64 = 720.0;
const H: f64 = 360.0;
const ML: f64 = 70.0;
const MR: f64 = 160.0;
const MT: f64 = 40.0;
const MB: f64 = 50.0;
const COLORS: [&str; 6] = [
    "#d62728", "#1f77b4", "#000000", "#c71585", "#2ca02c", "#ff7f0e",
];

fn header(title: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" text-anchor="middle">{title}</text>"#,
        W / 2.0
    );
    s
}

fn nice_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if (hi - lo).abs() < 1e-12 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn axes(s: &mut String, x0: f64, x1: f64, y0: f64, y1: f64, xlabel: &str, ylabel: &str) {
    let (pw, ph) = (W - ML - MR, H - MT - MB);
    let _ = write!(
        s,
        r#"<rect x="{ML}" y="{MT}" width="{pw}" height="{ph}" fill="none" stroke="black"/>"#
    );
    for i in 0..=4 {
        let f = i as f64 / 4.0;
        let xv = x0 + f * (x1 - x0);
        let yv = y0 + f * (y1 - y0);
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{:.3}</text>"#,
            ML + f * pw,
            H - MB + 16.0,
            xv
        );
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="end">{:.3}</text>"#,
            ML - 4.0,
            MT + ph - f * ph + 4.0,
            yv
        );
        let _ = write!(
            s,
            r##"<line x1="{ML}" x2="{}" y1="{y}" y2="{y}" stroke="#ddd"/>"##,
            ML + pw,
            y = MT + ph - f * ph
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{xlabel}</text>"#,
        ML + pw / 2.0,
        H - 10.0
    );
    let _ = write!(
        s,
        r#"<text x="16" y="{}" transform="rotate(-90 16 {})" text-anchor="middle">{ylabel}</text>"#,
        MT + ph / 2.0,
        MT + ph / 2.0
    );
}

/// Line plot of several series `(label, xs, ys, dashed)`.
pub fn lines(
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[(String, Vec<f64>, Vec<f64>, bool)],
) -> String {
    let mut s = header(title);
    let all_x = series.iter().flat_map(|x| x.1.iter().copied());
    let (x0, x1) = all_x.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let all_y = series
        .iter()
        .flat_map(|x| x.2.iter().copied())
        .filter(|v| v.is_finite());
    let (y0, y1) = all_y.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (y0, y1) = nice_range(y0, y1);
    let (x0, x1) = if x1 > x0 { (x0, x1) } else { (0.0, 1.0) };
    axes(&mut s, x0, x1, y0, y1, xlabel, ylabel);
    let (pw, ph) = (W - ML - MR, H - MT - MB);
    for (k, (label, xs, ys, dashed)) in series.iter().enumerate() {
        let c = COLORS[k % COLORS.len()];
        let mut pts = String::new();
        let stride = (xs.len() / 1500).max(1);
        for i in (0..xs.len()).step_by(stride) {
            if ys[i].is_finite() {
                let _ = write!(
                    pts,
                    "{:.1},{:.1} ",
                    ML + (xs[i] - x0) / (x1 - x0) * pw,
                    MT + ph - (ys[i] - y0) / (y1 - y0) * ph
                );
            }
        }
        let dash = if *dashed {
            r#" stroke-dasharray="6,4""#
        } else {
            ""
        };
        let _ = write!(
            s,
            r#"<polyline fill="none" stroke="{c}" stroke-width="1.5"{dash} points="{pts}"/>"#
        );
        let ly = MT + 14.0 + 18.0 * k as f64;
        let _ = write!(
            s,
            r#"<line x1="{}" x2="{}" y1="{ly}" y2="{ly}" stroke="{c}" stroke-width="2"{dash}/><text x="{}" y="{}">{label}</text>"#,
            W - MR + 8.0,
            W - MR + 30.0,
            W - MR + 34.0,
            ly + 4.0
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Grouped bar chart: `groups` on the x axis, one bar per entry of `series`.
pub fn bars(title: &str, ylabel: &str, groups: &[String], series: &[(String, Vec<f64>)]) -> String {
    let mut s = header(title);
    let ymax = series
        .iter()
        .flat_map(|x| x.1.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let ymax = if ymax > 0.0 { ymax * 1.1 } else { 1.0 };
    axes(&mut s, 0.0, groups.len() as f64, 0.0, ymax, "", ylabel);
    let (pw, ph) = (W - ML - MR, H - MT - MB);
    let gw = pw / groups.len() as f64;
    let bw = gw * 0.8 / series.len().max(1) as f64;
    for (g, name) in groups.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{name}</text>"#,
            ML + gw * (g as f64 + 0.5),
            H - MB + 32.0
        );
        for (k, (_, vals)) in series.iter().enumerate() {
            let v = vals[g];
            let hgt = if v.is_finite() { v / ymax * ph } else { 0.0 };
            let _ = write!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{}"/>"#,
                ML + gw * g as f64 + gw * 0.1 + bw * k as f64,
                MT + ph - hgt,
                bw,
                hgt,
                COLORS[(k + 1) % COLORS.len()]
            );
        }
    }
    for (k, (label, _)) in series.iter().enumerate() {
        let ly = MT + 14.0 + 18.0 * k as f64;
        let _ = write!(
            s,
            r#"<rect x="{}" y="{}" width="14" height="10" fill="{}"/><text x="{}" y="{}">{label}</text>"#,
            W - MR + 8.0,
            ly - 6.0,
            COLORS[(k + 1) % COLORS.len()],
            W - MR + 28.0,
            ly + 4.0
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Heat map of a 6x6 matrix of magnitudes with its values printed.
pub fn heatmap(title: &str, m: &[[f64; 6]; 6], vmax: f64) -> String {
    let mut s = String::new();
    let size = 360.0;
    let cell = 48.0;
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{}" font-family="sans-serif" font-size="11"><rect width="100%" height="100%" fill="white"/><text x="{}" y="20" font-size="14" text-anchor="middle">{title}</text>"#,
        size + 20.0,
        size / 2.0
    );
    for (i, row) in m.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let f = (v.abs() / vmax.max(1e-12)).clamp(0.0, 1.0);
            let r = (255.0 * (1.0 - 0.2 * f)) as u8;
            let g = (255.0 * (1.0 - 0.85 * f)) as u8;
            let b = (255.0 * (1.0 - 0.95 * f)) as u8;
            let (x, y) = (30.0 + j as f64 * cell, 40.0 + i as f64 * cell);
            let _ = write!(
                s,
                r##"<rect x="{x}" y="{y}" width="{cell}" height="{cell}" fill="rgb({r},{g},{b})" stroke="#888"/><text x="{}" y="{}" text-anchor="middle">{:.1}</text>"##,
                x + cell / 2.0,
                y + cell / 2.0 + 4.0,
                v.abs()
            );
        }
        let _ = write!(
            s,
            r#"<text x="22" y="{}" text-anchor="end">τ{}</text><text x="{}" y="36" text-anchor="middle">q{}</text>"#,
            40.0 + i as f64 * cell + cell / 2.0 + 4.0,
            i + 1,
            30.0 + i as f64 * cell + cell / 2.0,
            i + 1
        );
    }
    s.push_str("</svg>\n");
    s
}
