//! Fitness against environment steps as a PNG (plotters, bitmap backend): one line per run (the
//! best fitness reached so far) and, for evolution runs, a dashed line of the deterministic
//! evaluation of each generation's best species (its mean action); runs that differ only by their
//! `-s<seed>` suffix share a color and a legend entry. A run's line goes on through its final
//! training (the design taken home, trained with the rest of the budget), so runs compare at the
//! whole budget they used; the final design's mean action is a dot at the run's end, not joined to
//! the search's dashed line (nothing is evaluated in between). Evolution runs and `nge train` folders can be mixed. Text uses the DejaVu
//! Sans font of Debian's `fonts-dejavu-core` (installed by scripts/setup.sh).

use super::error::{VizError, file_error};
use crate::evolve::RunDir;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// (environment steps, value).
type Point = (f64, f64);

/// One run's curve.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend group (the run's folder name without a `-s<seed>` suffix).
    pub group: String,
    /// (environment steps, best fitness so far).
    pub points: Vec<(f64, f64)>,
    /// (environment steps, mean-action return of the generation's best species), when recorded.
    pub eval: Vec<(f64, f64)>,
    /// (environment steps, mean-action return of the final design) after the final training.
    pub final_eval: Option<(f64, f64)>,
}

/// Fonts tried, in order.
const FONTS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

fn group_of(dir: &Path) -> String {
    let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    match name.rfind("-s") {
        Some(i) if name[i + 2..].chars().all(|c| c.is_ascii_digit()) && i + 2 < name.len() => name[..i].to_string(),
        _ => name,
    }
}

fn running_max(raw: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let mut best = f64::NEG_INFINITY;
    raw.filter(|p| p.1.is_finite())
        .map(|(x, y)| {
            best = best.max(y);
            (x, best)
        })
        .collect()
}

/// The curve of a run directory or a `nge train` folder.
pub fn curve(dir: &Path) -> Result<Curve, VizError> {
    let run = RunDir::new(dir);
    let mut eval = Vec::new();
    let mut final_eval = None;
    let points = if run.config_path().is_file() {
        let gens = run.complete_generations();
        let recs: Vec<_> = gens.iter().map(|&g| run.read_generation(g)).collect::<Result<_, _>>()?;
        eval = recs
            .iter()
            .filter_map(|r| r.best_eval.as_ref().map(|e| (r.steps_total as f64, e.mean_return)))
            .filter(|p| p.1.is_finite())
            .collect();
        let search =
            recs.iter().map(|r| (r.steps_total as f64, r.fitnesses().into_iter().fold(f64::NEG_INFINITY, f64::max)));
        let (train, last) = final_training(&run, recs.last().map_or(0, |r| r.steps_total));
        final_eval = last;
        running_max(search.chain(train))
    } else {
        let p = dir.join("metrics.jsonl");
        let text = std::fs::read_to_string(&p)
            .map_err(|e| file_error(&p, format!("{e} (neither a run nor a train folder)")))?;
        running_max(returns(&text))
    };
    if points.is_empty() {
        return Err(VizError::Nothing { path: dir.to_path_buf(), message: "no fitness yet".into() });
    }
    Ok(Curve { group: group_of(dir), points, eval, final_eval })
}

/// The final training's returns, at steps counted from the start of the run (after the search and
/// any screening), and its design's mean-action evaluation at the end.
fn final_training(run: &RunDir, search_steps: u64) -> (Vec<Point>, Option<Point>) {
    let Some(rec) = crate::evolve::finish::read_final(run) else { return (vec![], None) };
    let base = (search_steps + rec.screen_steps() as u64) as f64;
    // metrics.jsonl has every chunk's updates, with steps counted from the final training's start.
    let p = crate::evolve::finish::final_dir(run).join("metrics.jsonl");
    let train = returns(&std::fs::read_to_string(p).unwrap_or_default()).map(|(x, y)| (base + x, y)).collect();
    (train, rec.eval.map(|e| (base + rec.steps as f64, e.mean_return)).filter(|p| p.1.is_finite()))
}

/// (steps, mean return) of each PPO update line of a `train.jsonl` / `metrics.jsonl`.
fn returns(text: &str) -> impl Iterator<Item = (f64, f64)> + '_ {
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| Some((v["steps"].as_f64()?, v["mean_return"].as_f64()?)))
}

fn load_font(output: &Path) -> Result<(), VizError> {
    let fail = |message: String| VizError::Plot { path: output.to_path_buf(), message };
    for f in FONTS {
        if let Ok(bytes) = std::fs::read(f) {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            return plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| fail(format!("{f} is not a usable font")));
        }
    }
    Err(fail("no font found: install fonts-dejavu-core (scripts/setup.sh does)".into()))
}

/// Draws the curves into a PNG.
pub fn plot(curves: &[Curve], title: &str, output: &PathBuf) -> Result<(), VizError> {
    load_font(output)?;
    let e = |x: &dyn std::fmt::Display| VizError::Plot { path: output.clone(), message: x.to_string() };
    let xmax = curves.iter().flat_map(|c| c.points.iter().map(|p| p.0)).fold(1.0, f64::max);
    let ys: Vec<f64> =
        curves.iter().flat_map(|c| c.points.iter().chain(&c.eval).chain(&c.final_eval).map(|p| p.1)).collect();
    let (lo, hi) =
        (ys.iter().cloned().fold(f64::INFINITY, f64::min), ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
    let pad = ((hi - lo) * 0.08).max(1e-3);
    let root = BitMapBackend::new(output, (960, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..xmax, (lo - pad)..(hi + pad))
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("best fitness so far (dashed: best's mean action; dot: the final design's)")
        .x_label_formatter(&|x| format!("{:.0}k", x / 1000.0))
        .draw()
        .map_err(|x| e(&x))?;
    let mut groups: Vec<&str> = curves.iter().map(|c| c.group.as_str()).collect();
    groups.dedup();
    groups.sort_unstable();
    groups.dedup();
    for (gi, g) in groups.iter().enumerate() {
        let color = Palette99::pick(gi).to_rgba();
        for (k, c) in curves.iter().filter(|c| c.group == *g).enumerate() {
            if !c.eval.is_empty() {
                let dashed = DashedLineSeries::new(c.eval.clone(), 6, 4, color.stroke_width(1));
                chart.draw_series(dashed).map_err(|x| e(&x))?;
            }
            if let Some(p) = c.final_eval {
                chart.draw_series(std::iter::once(Circle::new(p, 5, color.filled()))).map_err(|x| e(&x))?;
            }
            let s = chart.draw_series(LineSeries::new(c.points.clone(), color.stroke_width(2))).map_err(|x| e(&x))?;
            if k == 0 {
                s.label(g.to_string())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}
