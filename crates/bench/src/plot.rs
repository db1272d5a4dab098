//! The report's plots: error and flicker against measured seconds on log
//! axes, one line per integrator, as SVG and PNG (plotters).
//!
//! Text needs a TrueType font: the first of a few common system fonts
//! (DejaVu Sans, Liberation Sans, Noto Sans) is registered; without one the
//! plots are skipped with a message (the CSV and the table still stand).

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

use crate::accuracy::Row;

const FONT_PATHS: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(b) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(b.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

const COLORS: [RGBColor; 4] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

/// (integrator, points sorted by time).
fn series(rows: &[Row], f: impl Fn(&Row) -> f64) -> Vec<(String, Vec<(f64, f64)>)> {
    let mut names: Vec<String> = Vec::new();
    for r in rows {
        if !names.contains(&r.integrator) {
            names.push(r.integrator.clone());
        }
    }
    names
        .into_iter()
        .map(|n| {
            let mut pts: Vec<(f64, f64)> =
                rows.iter().filter(|r| r.integrator == n).map(|r| (r.seconds, f(r))).filter(|p| p.0 > 0.0 && p.1.is_finite()).collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            (n, pts)
        })
        .collect()
}

fn range(v: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v {
        if x.is_finite() && (!log || x > 0.0) {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if !lo.is_finite() {
        return if log { (1e-3, 1.0) } else { (0.0, 1.0) };
    }
    if log {
        (lo / 1.5, hi * 1.5)
    } else {
        (lo.min(0.0), (hi * 1.1).max(1.05))
    }
}

struct Panel<'a> {
    title: String,
    y_label: &'a str,
    log_y: bool,
    lines: Vec<(String, Vec<(f64, f64)>)>,
    /// A dashed horizontal line (the reference's noise floor), if any.
    floor: Option<f64>,
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel<'_>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {e:?}");
    let xs = range(p.lines.iter().flat_map(|(_, v)| v.iter().map(|q| q.0)), true);
    let ys = range(p.lines.iter().flat_map(|(_, v)| v.iter().map(|q| q.1)).chain(p.floor.filter(|f| *f > 0.0)), p.log_y);
    let mut cb = ChartBuilder::on(area);
    cb.caption(&p.title, ("sans-serif", 18)).margin(12).x_label_area_size(38).y_label_area_size(62);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc("measured wall time (s)")
                .y_desc(p.y_label)
                .label_style(("sans-serif", 13))
                .x_label_formatter(&|v| format!("{v:.3}").trim_end_matches('0').trim_end_matches('.').to_string())
                .y_label_formatter(&|v| if p.log_y { format!("{v:.0e}") } else { format!("{v:.2}") })
                .draw()
                .map_err(err)?;
            if let Some(f) = p.floor.filter(|f| *f > 0.0) {
                chart
                    .draw_series(DashedLineSeries::new(vec![(xs.0, f), (xs.1, f)], 6, 4, BLACK.mix(0.5).stroke_width(1)))
                    .map_err(err)?
                    .label("reference noise floor")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.5)));
            }
            for (k, (name, pts)) in p.lines.iter().enumerate() {
                let c = COLORS[k % COLORS.len()];
                chart.draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2))).map_err(err)?
                    .label(name.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
                chart.draw_series(pts.iter().map(|&q| Circle::new(q, 3, c.filled()))).map_err(err)?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.3))
                .label_font(("sans-serif", 13))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(err)?;
        }};
    }
    if p.log_y {
        body!(cb.build_cartesian_2d((xs.0..xs.1).log_scale(), (ys.0..ys.1).log_scale()).map_err(err)?);
    } else {
        body!(cb.build_cartesian_2d((xs.0..xs.1).log_scale(), ys.0..ys.1).map_err(err)?);
    }
    Ok(())
}

fn figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel<'_>]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("plot: {e:?}"))?;
    let areas = root.split_evenly((1, panels.len()));
    for (a, p) in areas.iter().zip(panels) {
        draw_panel(a, p)?;
    }
    root.present().map_err(|e| anyhow!("plot: {e:?}"))?;
    Ok(())
}

fn both(out: &Path, stem: &str, panels: &[Panel<'_>]) -> Result<()> {
    let size = (560 * panels.len() as u32, 420);
    let svg = out.join(format!("{stem}.svg"));
    figure(SVGBackend::new(&svg, size).into_drawing_area(), panels)?;
    let png = out.join(format!("{stem}.png"));
    figure(BitMapBackend::new(&png, size).into_drawing_area(), panels)?;
    Ok(())
}

/// `relmse.svg|png` (relMSE and TVI error) and `flicker.svg|png` (TFE and F)
/// against measured seconds.
pub fn plots(out: &Path, scene: &str, rows: &[Row]) -> Result<()> {
    if rows.is_empty() {
        return Ok(());
    }
    if !font_ready() {
        eprintln!("plots skipped: no TrueType font found (looked for {FONT_PATHS:?})");
        return Ok(());
    }
    let floor = |f: &dyn Fn(&Row) -> f64| {
        let v: Vec<f64> = rows.iter().map(f).filter(|v| *v > 0.0).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    both(
        out,
        "relmse",
        &[
            Panel { title: format!("{scene}: relMSE vs time"), y_label: "relMSE", log_y: true, lines: series(rows, |r| r.relmse), floor: floor(&|r| r.relmse_floor) },
            Panel { title: format!("{scene}: relMSE, top 0.1% px trimmed"), y_label: "trimmed relMSE", log_y: true, lines: series(rows, |r| r.relmse_trimmed), floor: floor(&|r| r.relmse_floor) },
            Panel { title: format!("{scene}: TVI error [Fan06] vs time"), y_label: "TVI-weighted error", log_y: true, lines: series(rows, |r| r.tvi_err), floor: floor(&|r| r.tvi_floor) },
        ],
    )?;
    both(
        out,
        "flicker",
        &[
            Panel { title: format!("{scene}: temporal flicker error"), y_label: "TFE", log_y: true, lines: series(rows, |r| r.tfe), floor: floor(&|r| r.tfe_floor) },
            Panel { title: format!("{scene}: flicker index F"), y_label: "F (1 = frame-independent)", log_y: false, lines: series(rows, |r| r.flicker_index), floor: None },
        ],
    )?;
    Ok(())
}
