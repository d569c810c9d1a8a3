//! Dam break against Martin & Moyce (1952): the surge front of a collapsing water column.
//!
//! The scene's first `[[fill]]` box is the column: width a along x from the wall x = 0, height
//! `n^2 a` along z, gravity along -z. At every output time the front is the leading edge of the
//! liquid on the floor, `x_front = x_(k) + dr/2`, with x_(k) the k-th largest particle x and k the
//! number of particles across the tank's width (a front that is a line across the tank; the k-th
//! rather than the first so that one particle thrown ahead does not count as the front). In the
//! experiment's variables Z = x_front / a, T = t sqrt(2 g / a); Z(T) is compared with the
//! digitised points of Martin & Moyce's Figure 3 (`data/martin_moyce_1952_n2_2.csv`) that lie
//! before the front reaches the far wall.
//!
//! The run also measures the free-surface defect of summation density (Hu & Adams number density)
//! on the initial lattice: particles near the surface miss the neighbours beyond it, so their
//! density reads low and, without `eos.clamp_negative`, the equation of state turns that into
//! tension.

use crate::backend::Snapshot;
use crate::output::{self, csv, plots};
use crate::scene::Scene;
use anyhow::{anyhow, bail, Result};
use serde::Serialize;
use std::path::Path;

const MARTIN_MOYCE: &str = include_str!("../../data/martin_moyce_1952_n2_2.csv");

/// One digitised point of Martin & Moyce's Figure 3.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ExpPoint {
    /// Column width of the series (inches).
    pub a_in: f64,
    /// T = t sqrt(2 g / a).
    pub t: f64,
    /// Z = x / a.
    pub z: f64,
}

/// The digitised points (both series, n^2 = 2).
pub fn martin_moyce() -> Result<Vec<ExpPoint>> {
    let mut out = Vec::new();
    let mut lines = MARTIN_MOYCE.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    lines.next().ok_or_else(|| anyhow!("Martin & Moyce table is empty"))?;
    for l in lines {
        let f: Vec<f64> = l.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>()?;
        out.push(ExpPoint { a_in: f[0], t: f[1], z: f[2] });
    }
    Ok(out)
}

/// The column of a dam-break scene.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Column {
    /// Width a along x (m).
    pub a: f64,
    /// Height along z (m).
    pub height: f64,
    /// |g| (m/s^2).
    pub g: f64,
    /// Tank length along x (m).
    pub tank: f64,
}

impl Column {
    /// Time scale sqrt(a / (2 g)) (s): T = t / this.
    pub fn time_scale(&self) -> f64 {
        (self.a / (2.0 * self.g)).sqrt()
    }
}

/// Read the column from a scene, or say what the scene lacks.
pub fn column(scene: &Scene) -> Result<Column> {
    if scene.dim != 3 {
        bail!("dambreak3d: dim = {}: the dam break is a 3D case (set dim = 3)", scene.dim);
    }
    let g = &scene.gravity;
    if g.len() != 3 || g[0] != 0.0 || g[1] != 0.0 || !(g[2] < 0.0) {
        bail!("dambreak3d: gravity = {g:?}: the case needs gravity along -z, e.g. gravity = [0.0, 0.0, -9.81]");
    }
    let f =
        scene.fill.first().filter(|f| f.radius == 0.0 && f.min.len() == 3).ok_or_else(|| {
            anyhow!("dambreak3d: the first [[fill]] must be the water column, a box with min and max")
        })?;
    if f.min[0] > 0.0 || f.min[2] > 0.0 {
        bail!(
            "dambreak3d: fill[0].min = {:?}: the column must stand on the floor against the wall x = 0 (min x = z = 0)",
            f.min
        );
    }
    let a = f.max[0].min(scene.domain.size[0]);
    Ok(Column { a, height: f.max[2].min(scene.domain.size[2]), g: -g[2], tank: scene.domain.size[0] })
}

/// Leading edge of the liquid (m): the k-th largest x plus half a spacing.
pub fn front(s: &Snapshot, k: usize, dr: f64) -> f64 {
    let mut xs: Vec<f32> = s.pos.chunks(s.dim).map(|x| x[0]).collect();
    let k = k.clamp(1, xs.len());
    let at = xs.len() - k;
    let (_, kth, _) = xs.select_nth_unstable_by(at, |a, b| a.total_cmp(b));
    *kth as f64 + 0.5 * dr
}

/// Free-surface defect of summation density on one snapshot.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct SurfaceStats {
    /// Smallest rho / rho0 of any particle.
    pub min_density_ratio: f64,
    /// Fraction of particles with rho / rho0 < 0.99.
    pub low_density_fraction: f64,
    /// Smallest pressure over rho0 g H (negative: tension).
    pub min_pressure_over_hydrostatic: f64,
    /// Fraction of particles under tension (p < 0).
    pub tension_fraction: f64,
}

pub fn surface_stats(s: &Snapshot, rho0: f64, p_scale: f64) -> SurfaceStats {
    let n = s.len().max(1) as f64;
    let min_r = s.rho.iter().map(|&r| r as f64 / rho0).fold(f64::INFINITY, f64::min);
    let low = s.rho.iter().filter(|&&r| (r as f64) < 0.99 * rho0).count() as f64 / n;
    let min_p = s.p.iter().map(|&p| p as f64).fold(f64::INFINITY, f64::min);
    let tens = s.p.iter().filter(|&&p| p < 0.0).count() as f64 / n;
    SurfaceStats {
        min_density_ratio: min_r,
        low_density_fraction: low,
        min_pressure_over_hydrostatic: min_p / p_scale,
        tension_fraction: tens,
    }
}

/// One compared point: experiment and simulation at the experiment's T.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct FrontPoint {
    pub a_in: f64,
    pub t_exp: f64,
    pub z_exp: f64,
    pub z_sph: f64,
}

/// Front errors against the experiment, in units of a.
#[derive(Clone, Debug, Serialize)]
pub struct FrontErrors {
    pub points: Vec<FrontPoint>,
    pub rms: f64,
    pub max: f64,
    /// Mean of Z_sph - Z_exp (positive: the simulated front leads).
    pub bias: f64,
    /// RMS of (Z_sph - Z_exp) / (Z_exp - 1), the error relative to the distance travelled.
    pub rms_relative: f64,
    /// Surge speed dZ/dT of the experiment: least-squares slope over its points with Z >= 2
    /// (the developed surge; the time origin of the experiment does not enter).
    pub speed_exp: f64,
    /// The simulation's dZ/dT over the same T window.
    pub speed_sph: f64,
}

impl FrontErrors {
    /// Relative error of the surge speed.
    pub fn speed_error(&self) -> f64 {
        self.speed_sph / self.speed_exp - 1.0
    }
}

/// Least-squares slope of the points' y over their x (the solver's fit).
fn slope(pts: &[(f64, f64)]) -> f64 {
    let (x, y): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
    crate::solver::least_squares_slope(&x, &y)
}

/// Z_sph at T by linear interpolation of the front history (T, Z), None outside it.
fn interp(hist: &[(f64, f64)], t: f64) -> Option<f64> {
    let k = hist.windows(2).position(|w| w[0].0 <= t && t <= w[1].0)?;
    let (a, b) = (hist[k], hist[k + 1]);
    let f = if b.0 > a.0 { (t - a.0) / (b.0 - a.0) } else { 0.0 };
    Some(a.1 + f * (b.1 - a.1))
}

/// Compare a front history (T, Z) with the experiment, over the points before the front reaches
/// `z_wall - 0.25` (the far wall at Z = tank / a).
pub fn errors(hist: &[(f64, f64)], z_wall: f64) -> Result<FrontErrors> {
    let mut points = Vec::new();
    for e in martin_moyce()? {
        if e.z > z_wall - 0.25 {
            continue;
        }
        if let Some(z) = interp(hist, e.t) {
            points.push(FrontPoint { a_in: e.a_in, t_exp: e.t, z_exp: e.z, z_sph: z });
        }
    }
    if points.is_empty() {
        bail!(
            "dambreak3d: no experimental point lies within the run (T up to {:.2})",
            hist.last().map_or(0.0, |h| h.0)
        );
    }
    let n = points.len() as f64;
    let d: Vec<f64> = points.iter().map(|p| p.z_sph - p.z_exp).collect();
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let max = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let bias = d.iter().sum::<f64>() / n;
    let rel = (points.iter().map(|p| ((p.z_sph - p.z_exp) / (p.z_exp - 1.0)).powi(2)).sum::<f64>() / n).sqrt();
    let surge: Vec<(f64, f64)> = points.iter().filter(|p| p.z_exp >= 2.0).map(|p| (p.t_exp, p.z_exp)).collect();
    let (t0, t1) = surge.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let sim: Vec<(f64, f64)> = hist.iter().copied().filter(|h| h.0 >= t0 && h.0 <= t1).collect();
    Ok(FrontErrors { points, rms, max, bias, rms_relative: rel, speed_exp: slope(&surge), speed_sph: slope(&sim) })
}

/// A dam-break run with its front history.
pub struct DamBreakRun {
    pub column: Column,
    /// (t, T, Z) at every output time.
    pub history: Vec<(f64, f64, f64)>,
    pub errors: FrontErrors,
    /// Summation-density defect on the initial lattice (t = 0).
    pub initial_surface: SurfaceStats,
    /// The same at T = 1 (after the start-up), with the scene's pressure treatment.
    pub surface_at_t1: SurfaceStats,
    pub result: crate::solver::RunResult,
}

/// Run a dam-break scene and compare its surge front with Martin & Moyce.
pub fn run_case(scene: &Scene, opts: &crate::solver::RunOptions) -> Result<DamBreakRun> {
    scene.validate()?;
    let col = column(scene)?;
    let dr = scene.spacing();
    let k = (scene.domain.size[1] / dr).round() as usize;
    let ts = col.time_scale();
    let rho0 = scene.phases[0].density;
    let p_scale = rho0 * col.g * col.height;
    let mut history = Vec::new();
    let mut initial = None;
    let mut at_t1: Option<SurfaceStats> = None;
    let result = crate::solver::run_observed(scene, opts, |d, be| {
        let s = be.snapshot()?;
        let x = front(&s, k, dr);
        history.push((d.t, d.t / ts, x / col.a));
        if initial.is_none() {
            initial = Some(surface_stats(&s, rho0, p_scale));
        }
        if at_t1.is_none() && d.t / ts >= 1.0 {
            at_t1 = Some(surface_stats(&s, rho0, p_scale));
        }
        Ok(())
    })?;
    let th: Vec<(f64, f64)> = history.iter().map(|h| (h.1, h.2)).collect();
    let errors = errors(&th, col.tank / col.a)?;
    Ok(DamBreakRun {
        column: col,
        history,
        errors,
        initial_surface: initial.unwrap_or_default(),
        surface_at_t1: at_t1.unwrap_or_default(),
        result,
    })
}

/// Write `front.csv` (t, T, Z) and `front.png` (Z against T with the experiment).
pub fn write_outputs(dir: &Path, run: &DamBreakRun, label: &str) -> Result<()> {
    let rows: Vec<Vec<f64>> = run.history.iter().map(|h| vec![h.0, h.1, h.2]).collect();
    output::write_atomic(&dir.join("front.csv"), csv::table(&["t", "T", "Z"], &rows).as_bytes())?;
    let exp = martin_moyce()?;
    let tmax = run.history.last().map_or(1.0, |h| h.1);
    let series_of = |a: f64| -> Vec<(f64, f64)> {
        exp.iter().filter(|e| e.a_in == a && e.t <= tmax * 1.05).map(|e| (e.t, e.z)).collect()
    };
    let chart = plots::Chart {
        title: "Dam break: surge front, Martin & Moyce (1952), n^2 = 2".into(),
        x_label: "T = t sqrt(2g/a)".into(),
        y_label: "Z = x / a".into(),
        series: vec![
            plots::Series {
                label: format!("sphgpu {label}"),
                points: run.history.iter().map(|h| (h.1, h.2)).collect(),
                style: plots::Style::Line,
            },
            plots::Series {
                label: "Martin & Moyce, a = 1.125 in".into(),
                points: series_of(1.125),
                style: plots::Style::Points,
            },
            plots::Series {
                label: "Martin & Moyce, a = 2.25 in".into(),
                points: series_of(2.25),
                style: plots::Style::Points,
            },
            plots::Series {
                label: "far wall".into(),
                points: vec![(0.0, run.column.tank / run.column.a), (tmax, run.column.tank / run.column.a)],
                style: plots::Style::Dashed,
            },
        ],
        legend: plots::Legend::UpperLeft,
        ..Default::default()
    };
    plots::line_chart(&dir.join("front.png"), &chart)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn table_and_interpolation() {
        let e = martin_moyce().unwrap();
        assert_eq!(e.len(), 25);
        assert!(e.iter().all(|p| p.z > 1.0 && p.t > 0.0));
        let h = [(0.0, 1.0), (1.0, 2.0), (2.0, 4.0)];
        assert_eq!(interp(&h, 1.5), Some(3.0));
        assert_eq!(interp(&h, 2.5), None);
    }
}
