//! The SVG plots of a run folder: the formation (from the rows kept by
//! `sim`, or trajectory.csv read back for a loop run) and the latency
//! percentiles (from the `.hgrm` files). Rendering is `crate::plot`'s
//! (pure); this module reads and writes the files.

use crate::model::SailState;
use crate::plot::{LinePlot, Series};
use crate::scenario::Scenario;
use anyhow::Context;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

/// The histograms of a loop run that [`latency_plot`] draws.
pub const LATENCY_TAGS: [&str; 4] = ["round_trip", "state_one_way", "sail_compute", "tick_lateness"];

/// One output row kept for the plots.
#[derive(Debug, Clone)]
pub struct Row {
    /// Time [s].
    pub t_s: f64,
    /// States.
    pub states: Vec<SailState>,
    /// Controls.
    pub ctrl: Vec<Vector3<f64>>,
}

/// Read trajectory.csv back into rows for the plots.
///
/// # Errors
/// When the file cannot be read.
pub fn read_rows(path: &Path, n: usize) -> anyhow::Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut rows: Vec<Row> = Vec::new();
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').filter_map(|x| x.parse().ok()).collect();
        if v.len() != 11 {
            continue;
        }
        let (t, i) = (v[0], v[1] as usize);
        if i == 0 {
            rows.push(Row { t_s: t, states: Vec::with_capacity(n), ctrl: Vec::with_capacity(n) });
        }
        if let Some(r) = rows.last_mut() {
            r.states.push(SailState::new([v[2], v[3], v[4]], [v[5], v[6], v[7]]));
            r.ctrl.push(Vector3::new(v[8], v[9], v[10]));
        }
    }
    rows.retain(|r| r.states.len() == n);
    Ok(rows)
}

/// Percentile plot (x: 1/(1−p), log) of the `.hgrm` files `tags` of a run,
/// written to latency.svg.
///
/// # Errors
/// When the plot cannot be written.
pub fn latency_plot(dir: &Path, tags: &[&str]) -> anyhow::Result<PathBuf> {
    let mut p = LinePlot::new("Loop latency percentiles", "percentile", "latency [µs]");
    p.log_x = true;
    p.x_ticks = [
        (1.0, "0%"),
        (2.0, "50%"),
        (10.0, "90%"),
        (100.0, "99%"),
        (1000.0, "99.9%"),
        (10000.0, "99.99%"),
        (100000.0, "99.999%"),
    ]
    .iter()
    .map(|(x, l)| (*x, (*l).to_string()))
    .collect();
    for tag in tags {
        let path = dir.join(format!("{tag}.hgrm"));
        let Ok(text) = std::fs::read_to_string(&path) else { continue };
        let pts: Vec<(f64, f64)> = text
            .lines()
            .filter_map(|l| {
                let c: Vec<&str> = l.split_whitespace().collect();
                let v: f64 = c.first()?.parse().ok()?;
                let q: f64 = c.get(1)?.parse().ok()?;
                (q < 1.0).then(|| (1.0 / (1.0 - q), v))
            })
            .collect();
        if !pts.is_empty() {
            p.add(Series::new(*tag, pts));
        }
    }
    let out = dir.join("latency.svg");
    std::fs::write(&out, p.render()).with_context(|| format!("cannot write {}", out.display()))?;
    Ok(out)
}

/// The SVG plots of a run: formation along z, side view, pair distances,
/// control over time.
///
/// # Errors
/// When a file cannot be written.
pub fn write_plots(dir: &Path, s: &Scenario, rows: &[Row], targets: &[Vector3<f64>]) -> anyhow::Result<Vec<PathBuf>> {
    let n = s.sail.count;
    let hours = |t: f64| t / 3600.0;
    let mut files = Vec::new();
    let mut save = |name: &str, p: &LinePlot| -> anyhow::Result<()> {
        let path = dir.join(name);
        std::fs::write(&path, p.render()).with_context(|| format!("cannot write {}", path.display()))?;
        files.push(path);
        Ok(())
    };
    let mut xy = LinePlot::new("Formation seen along z (oxyz)", "x [m]", "y [m]");
    xy.equal_aspect = true;
    xy.size_px = (700.0, 620.0);
    for i in 0..n {
        xy.add(Series::new(format!("sail {i}"), rows.iter().map(|r| (r.states[i].r_m.x, r.states[i].r_m.y)).collect()));
    }
    xy.add(Series::new("targets", targets.iter().map(|x| (x.x, x.y)).collect()).markers());
    save("formation_xy.svg", &xy)?;

    let mut side = LinePlot::new("Side view with the asteroid (x–z)", "x [m]", "z [m]");
    side.equal_aspect = true;
    for i in 0..n {
        side.add(Series::new(
            format!("sail {i}"),
            rows.iter().map(|r| (r.states[i].r_m.x, r.states[i].r_m.z)).collect(),
        ));
    }
    let rad = s.mission.radius_m;
    side.add(Series::new(
        "asteroid",
        (0..=72).map(|k| f64::from(k) * std::f64::consts::TAU / 72.0).map(|a| (rad * a.cos(), rad * a.sin())).collect(),
    ));
    save("formation_side.svg", &side)?;

    let mut pd = LinePlot::new("Pair distances", "t [h]", "distance [m]");
    for i in 0..n {
        for j in i + 1..n {
            pd.add(Series::new(
                format!("{i}–{j}"),
                rows.iter().map(|r| (hours(r.t_s), (r.states[i].r_m - r.states[j].r_m).norm())).collect(),
            ));
        }
    }
    if let Some(last) = rows.last() {
        pd.add(
            Series::new("L", vec![(0.0, s.controller.loose.l_m), (hours(last.t_s), s.controller.loose.l_m)]).dashed(),
        );
    }
    save("pair_distances.svg", &pd)?;

    let mut ctrl = LinePlot::new("Control acceleration f_z", "t [h]", "f_z [m/s²]");
    for i in 0..n {
        ctrl.add(Series::new(format!("sail {i}"), rows.iter().map(|r| (hours(r.t_s), r.ctrl[i].z)).collect()));
    }
    save("control.svg", &ctrl)?;
    Ok(files)
}
