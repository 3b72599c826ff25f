//! SVG figures of a Monte Carlo, like the paper's figures 3 to 13: the estimate of each
//! parameter run by run for each method, the truth as a line and each method's mean predicted
//! ±3σ as a band around it.
//!
//! One figure per parameter group (bias b1..b3 in nT, scale factors D11..D33, non-orthogonality
//! D12, D13, D23), one panel per parameter. Written by a small SVG builder: a `viewBox`, axes
//! with ticks and labels, a legend, XML-escaped text. Pure: returns the documents as strings.

use std::fmt::Write as _;

use crate::calibration::PARAMETER_NAMES;

use super::montecarlo::{METHODS, MethodStatus, MonteCarlo};
use super::report::Report;

/// A parameter group: one figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Group {
    /// File-name part, e.g. `bias`.
    pub key: &'static str,
    /// Title, e.g. `bias`.
    pub title: &'static str,
    /// Indices into the parameter order.
    pub parameters: [usize; 3],
    /// Unit label of the values.
    pub unit: &'static str,
}

/// The three groups: bias, scale factors, non-orthogonality.
pub const GROUPS: [Group; 3] = [
    Group {
        key: "bias",
        title: "bias",
        parameters: [0, 1, 2],
        unit: "nT",
    },
    Group {
        key: "scale",
        title: "scale factors",
        parameters: [3, 4, 5],
        unit: "",
    },
    Group {
        key: "nonorthogonality",
        title: "non-orthogonality",
        parameters: [6, 7, 8],
        unit: "",
    },
];

/// A finished figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Suggested file name, e.g. `orbit-bias.svg`.
    pub file_name: String,
    /// The SVG document.
    pub svg: String,
}

/// Colours of centered, twostep, consistent.
const COLORS: [&str; 3] = ["#1f77b4", "#d62728", "#2ca02c"];

const WIDTH: f64 = 900.0;
const LEFT: f64 = 90.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 80.0;
const PANEL_HEIGHT: f64 = 220.0;
const PANEL_GAP: f64 = 60.0;

/// The figures of the groups the fit estimates (a bias fit has only the bias figure).
pub fn figures(report: &Report, mc: &MonteCarlo) -> Vec<Figure> {
    let estimated = mc.settings.fit.parameter_count();
    GROUPS
        .iter()
        .filter(|g| g.parameters.iter().all(|&i| i < estimated))
        .map(|g| Figure {
            file_name: format!("{}-{}.svg", report.profile, g.key),
            svg: figure(report, mc, g),
        })
        .collect()
}

/// One panel's data: per method the estimate of each run (None: the run failed) and the band.
struct Series {
    values: Vec<Option<f64>>,
    band: Option<f64>,
}

fn figure(report: &Report, mc: &MonteCarlo, group: &Group) -> String {
    let height = TOP + 3.0 * (PANEL_HEIGHT + PANEL_GAP);
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" viewBox="0 0 {WIDTH} {height}" font-family="sans-serif" font-size="12">"#
    );
    let title = format!(
        "{} profile: {}, estimate per run over {} runs (seed {})",
        match report.profile {
            super::ProfileKind::Orbit => "Orbital",
            super::ProfileKind::Spherical => "Spherical",
        },
        group.title,
        mc.runs.len(),
        report.seed
    );
    let _ = writeln!(svg, "<title>{}</title>", escape(&title));
    let _ = writeln!(
        svg,
        r#"<rect x="0" y="0" width="{WIDTH}" height="{height}" fill="white"/>"#
    );
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="24" text-anchor="middle" font-size="16">{}</text>"#,
        WIDTH / 2.0,
        escape(&title)
    );
    legend(&mut svg, report);
    let truth = mc.truth.to_p9();
    for (k, &i) in group.parameters.iter().enumerate() {
        let series: Vec<Series> = (0..METHODS.len())
            .map(|m| {
                let summary = report.methods()[m];
                let usable = !matches!(
                    summary.status,
                    MethodStatus::Degenerate | MethodStatus::Failed
                );
                Series {
                    values: mc
                        .outcomes(m)
                        .map(|o| o.as_ref().ok().map(|r| r.estimate[i]))
                        .collect(),
                    band: usable
                        .then(|| summary.parameters.get(i).map(|p| p.predicted_sigma3))
                        .flatten(),
                }
            })
            .collect();
        let top = TOP + k as f64 * (PANEL_HEIGHT + PANEL_GAP);
        let label = if group.unit.is_empty() {
            PARAMETER_NAMES[i].to_string()
        } else {
            format!("{} [{}]", PARAMETER_NAMES[i], group.unit)
        };
        panel(&mut svg, top, &label, truth[i], &series, mc.runs.len(), k);
    }
    svg.push_str("</svg>\n");
    svg
}

fn legend(svg: &mut String, report: &Report) {
    let y = 50.0;
    let mut x = LEFT;
    let _ = writeln!(
        svg,
        r#"<line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="black" stroke-width="1.5"/>"#,
        y - 4.0,
        x + 18.0,
        y - 4.0
    );
    let _ = writeln!(svg, r#"<text x="{:.1}" y="{y:.1}">truth</text>"#, x + 24.0);
    x += 24.0 + 6.5 * 5.0 + 24.0;
    for (m, summary) in report.methods().iter().enumerate() {
        let usable = !matches!(
            summary.status,
            MethodStatus::Degenerate | MethodStatus::Failed
        );
        let text = if usable {
            summary.method.to_string()
        } else {
            format!(
                "{}: {}, no estimates",
                summary.method,
                summary.status.as_str()
            )
        };
        let color = if usable { COLORS[m] } else { "#999999" };
        let _ = writeln!(
            svg,
            r#"<rect x="{x:.1}" y="{:.1}" width="18" height="10" fill="{color}" fill-opacity="0.25" stroke="{color}"/>"#,
            y - 9.0
        );
        let _ = writeln!(
            svg,
            r#"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{color}"/>"#,
            x + 9.0,
            y - 4.0
        );
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{y:.1}">{}</text>"#,
            x + 24.0,
            escape(&text)
        );
        x += 24.0 + 6.5 * text.chars().count() as f64 + 24.0;
    }
    let _ = writeln!(
        svg,
        r##"<text x="{LEFT:.1}" y="{:.1}" font-size="11" fill="#555555">dots: the estimate of each run; shaded band with dashed edges: truth ± the method's mean predicted 3σ</text>"##,
        y + 17.0
    );
}

fn panel(
    svg: &mut String,
    top: f64,
    label: &str,
    truth: f64,
    series: &[Series],
    runs: usize,
    index: usize,
) {
    let (x0, x1) = (LEFT, WIDTH - RIGHT);
    let (y0, y1) = (top, top + PANEL_HEIGHT);
    // Value range: every estimate and every band, padded by 5 %.
    let mut lo = truth;
    let mut hi = truth;
    for s in series {
        for v in s.values.iter().flatten() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        if let Some(b) = s.band {
            lo = lo.min(truth - b);
            hi = hi.max(truth + b);
        }
    }
    if hi <= lo || !(hi - lo).is_finite() {
        let half = if truth == 0.0 {
            1.0
        } else {
            truth.abs() * 0.01
        };
        lo = truth - half;
        hi = truth + half;
    }
    let pad = 0.05 * (hi - lo);
    let (lo, hi) = (lo - pad, hi + pad);
    let runs_max = runs.max(2) as f64;
    let sx = |run: f64| x0 + (run - 1.0) / (runs_max - 1.0) * (x1 - x0);
    let sy = |v: f64| y1 - (v - lo) / (hi - lo) * (y1 - y0);
    let clip = format!("panel{index}");
    let _ = writeln!(
        svg,
        r#"<defs><clipPath id="{clip}"><rect x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{PANEL_HEIGHT:.1}"/></clipPath></defs>"#,
        x1 - x0
    );
    // Axes, grid and ticks.
    let _ = writeln!(
        svg,
        r##"<rect x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{PANEL_HEIGHT:.1}" fill="none" stroke="#333333"/>"##,
        x1 - x0
    );
    let (ticks, decimals) = nice_ticks(lo, hi, 5);
    for t in ticks {
        let y = sy(t);
        let _ = writeln!(
            svg,
            r##"<line x1="{x0:.1}" y1="{y:.2}" x2="{x1:.1}" y2="{y:.2}" stroke="#e0e0e0"/><line x1="{:.1}" y1="{y:.2}" x2="{x0:.1}" y2="{y:.2}" stroke="#333333"/><text x="{:.1}" y="{:.2}" text-anchor="end">{}</text>"##,
            x0 - 5.0,
            x0 - 8.0,
            y + 4.0,
            format_tick(t, decimals)
        );
    }
    let (xticks, _) = nice_ticks(1.0, runs_max, 10);
    for t in xticks.into_iter().filter(|t| *t >= 1.0) {
        let x = sx(t);
        let _ = writeln!(
            svg,
            r##"<line x1="{x:.2}" y1="{y1:.1}" x2="{x:.2}" y2="{:.1}" stroke="#333333"/><text x="{x:.2}" y="{:.1}" text-anchor="middle">{}</text>"##,
            y1 + 5.0,
            y1 + 18.0,
            format_tick(t, 0)
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">run</text>"#,
        (x0 + x1) / 2.0,
        y1 + 34.0
    );
    let _ = writeln!(
        svg,
        r#"<text transform="translate({:.1} {:.1}) rotate(-90)" text-anchor="middle" font-size="13">{}</text>"#,
        20.0,
        (y0 + y1) / 2.0,
        escape(label)
    );
    let _ = writeln!(svg, r#"<g clip-path="url(#{clip})">"#);
    // Bands, then the truth, then the estimates.
    for (m, s) in series.iter().enumerate() {
        if let Some(b) = s.band {
            let (ya, yb) = (sy(truth + b), sy(truth - b));
            let _ = writeln!(
                svg,
                r#"<rect x="{x0:.1}" y="{ya:.2}" width="{:.1}" height="{:.2}" fill="{}" fill-opacity="0.08"/>"#,
                x1 - x0,
                yb - ya,
                COLORS[m]
            );
            for y in [ya, yb] {
                let _ = writeln!(
                    svg,
                    r#"<line x1="{x0:.1}" y1="{y:.2}" x2="{x1:.1}" y2="{y:.2}" stroke="{}" stroke-dasharray="6 4"/>"#,
                    COLORS[m]
                );
            }
        }
    }
    let yt = sy(truth);
    let _ = writeln!(
        svg,
        r#"<line x1="{x0:.1}" y1="{yt:.2}" x2="{x1:.1}" y2="{yt:.2}" stroke="black" stroke-width="1.5"/>"#
    );
    for (m, s) in series.iter().enumerate() {
        let color = COLORS[m];
        let mut segment: Vec<String> = Vec::new();
        let flush = |segment: &mut Vec<String>, svg: &mut String| {
            if segment.len() > 1 {
                let _ = writeln!(
                    svg,
                    r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="0.8" stroke-opacity="0.7"/>"#,
                    segment.join(" ")
                );
            }
            segment.clear();
        };
        for (run, v) in s.values.iter().enumerate() {
            match v {
                Some(v) => segment.push(format!("{:.2},{:.2}", sx(run as f64 + 1.0), sy(*v))),
                None => flush(&mut segment, svg),
            }
        }
        flush(&mut segment, svg);
        for (run, v) in s.values.iter().enumerate() {
            if let Some(v) = v {
                let _ = writeln!(
                    svg,
                    r#"<circle cx="{:.2}" cy="{:.2}" r="2" fill="{color}"/>"#,
                    sx(run as f64 + 1.0),
                    sy(*v)
                );
            }
        }
    }
    svg.push_str("</g>\n");
}

/// About `target` round tick values (1, 2 or 5 × 10^k apart) inside [lo, hi], and the
/// decimals their labels need.
fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, usize) {
    let raw = (hi - lo) / target.max(1) as f64;
    if !(raw > 0.0 && raw.is_finite()) {
        return (vec![lo], 0);
    }
    let magnitude = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * magnitude);
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    let ticks = (first..=last).map(|k| k as f64 * step).collect();
    (ticks, decimals)
}

fn format_tick(v: f64, decimals: usize) -> String {
    let text = format!("{v:.decimals$}");
    // No "-0".
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        text.trim_start_matches('-').to_string()
    } else {
        text
    }
}

/// Escapes text for XML content and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        let (t, d) = nice_ticks(0.7961, 0.8032, 5);
        assert_eq!(d, 3);
        assert!(t.iter().all(|v| (0.7961..=0.8032).contains(v)));
        assert!(t.len() >= 3 && t.len() <= 8, "{t:?}");
        let (t, d) = nice_ticks(1.0, 100.0, 10);
        assert_eq!(
            (d, t.first().copied(), t.last().copied()),
            (0, Some(10.0), Some(100.0))
        );
        assert_eq!(format_tick(-0.0001, 2), "0.00");
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
