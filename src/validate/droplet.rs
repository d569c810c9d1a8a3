//! Oscillating droplet against Lamb's period (Szewc 2014, section 5.2; physics_notes (f)).
//!
//! The period is measured from the drop's deformation D(t) = (Sxx - Syy) / (Sxx + Syy), with S
//! the second moments of the drop particles about their centroid: the mode-2 oscillation makes
//! D swing through zero twice a period, so T = 2 x the mean spacing of the zero crossings of
//! D - mean(D) over the run (at least 3 periods in the validation). Lamb's inviscid 2D period is
//! T = 2 pi sqrt(R^3 (rho_D + rho_G) / (6 sigma)); the (rho_D + rho_G) form is used (the
//! correction is 0.05% at density ratio 1000).

use crate::backend::{Backend, Diagnostics, Snapshot};
use crate::output::{self, csv, plots};
use crate::scene::Scene;
use crate::solver::{self, RunOptions};
use anyhow::{bail, Result};
use serde::Serialize;
use std::path::Path;

/// The case file: the sigma = 1 N/m member of the sweep.
pub const CASE: &str = include_str!("../../cases/droplet.toml");
/// Drop radius over box side.
pub const R_OVER_L: f64 = 0.1875;
/// Capillary number Ca = mu_D u0 / sigma and Ca^2/We = mu_D^2 / (R sigma rho_D) of the paper.
pub const CA: f64 = 0.065;
pub const CA2_OVER_WE: f64 = 0.055;
/// The surface-tension coefficients of the sweep (N/m), as in the paper's Figure 7 (a decade).
pub const SWEEP: [f64; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

/// Lamb's mode-2 period (s) of a 2D drop: 2 pi sqrt(R^3 (rho_D + rho_G) / (6 sigma)).
pub fn lamb_period(r: f64, rho_d: f64, rho_g: f64, sigma: f64) -> f64 {
    2.0 * std::f64::consts::PI * (r * r * r * (rho_d + rho_g) / (6.0 * sigma)).sqrt()
}

/// The droplet scene for surface tension `sigma` (N/m), `resolution` particles across the box,
/// run for `periods` Lamb periods, with every sigma-dependent value scaled as in the case file.
pub fn scene(sigma: f64, resolution: u32, periods: f64) -> Result<Scene> {
    let base = Scene::from_toml(CASE, "cases/droplet.toml")?;
    let l = base.domain.size[0];
    let r = R_OVER_L * l;
    let rho_d = base.phases[1].density;
    let rho_g = base.phases[0].density;
    let mu_d = (CA2_OVER_WE * r * sigma * rho_d).sqrt();
    let u0 = CA * sigma / mu_d;
    let c = (sigma / (rho_d * r * 0.01)).sqrt();
    let t = lamb_period(r, rho_d, rho_g, sigma);
    let sets = [
        format!("surface_tension.coefficient={sigma}"),
        format!("phase.1.viscosity={mu_d}"),
        format!("phase.0.viscosity={}", mu_d / 100.0),
        format!("initial_velocity.amplitude={u0}"),
        format!("eos.sound_speed={c}"),
        format!("particles.resolution={resolution}"),
        format!("time.t_end={}", periods * t),
        format!("output.interval={}", t / 50.0),
        format!("output.vtk_interval={}", t / 4.0),
    ];
    let mut s = base.with_overrides(&sets)?;
    s.name = format!("droplet_sigma{sigma}_n{resolution}");
    Ok(s)
}

/// Shape of the drop (phase `drop`) in a snapshot.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Shape {
    pub t: f64,
    /// (Sxx - Syy) / (Sxx + Syy).
    pub deformation: f64,
    pub centroid: [f64; 2],
    /// Semi-axes of the equivalent uniform ellipse (m), a >= b.
    pub a: f64,
    pub b: f64,
    /// Orientation of the major axis (rad).
    pub angle: f64,
}

pub fn shape(s: &Snapshot, drop: u32) -> Shape {
    let d = s.dim;
    let (mut n, mut cx, mut cy) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..s.len() {
        if s.phase[i] == drop {
            n += 1.0;
            cx += s.pos[i * d] as f64;
            cy += s.pos[i * d + 1] as f64;
        }
    }
    cx /= n.max(1.0);
    cy /= n.max(1.0);
    let (mut sxx, mut syy, mut sxy) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..s.len() {
        if s.phase[i] == drop {
            let x = s.pos[i * d] as f64 - cx;
            let y = s.pos[i * d + 1] as f64 - cy;
            sxx += x * x;
            syy += y * y;
            sxy += x * y;
        }
    }
    let (sxx, syy, sxy) = (sxx / n, syy / n, sxy / n);
    // eigenvalues of the covariance; a uniform ellipse of semi-axes (a, b) has (a^2/4, b^2/4)
    let m = 0.5 * (sxx + syy);
    let q = (0.25 * (sxx - syy) * (sxx - syy) + sxy * sxy).sqrt();
    Shape {
        t: s.time,
        deformation: (sxx - syy) / (sxx + syy),
        centroid: [cx, cy],
        a: 2.0 * (m + q).sqrt(),
        b: 2.0 * (m - q).max(0.0).sqrt(),
        angle: 0.5 * (2.0 * sxy).atan2(sxx - syy),
    }
}

/// Period from the zero crossings of D - mean(D); None with fewer than 3 crossings.
pub fn period_from_series(t: &[f64], d: &[f64]) -> Option<(f64, usize)> {
    if t.len() < 3 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let mut crossings = Vec::new();
    for k in 1..t.len() {
        let (a, b) = (d[k - 1] - mean, d[k] - mean);
        if (a < 0.0 && b >= 0.0) || (a > 0.0 && b <= 0.0) {
            crossings.push(t[k - 1] + (t[k] - t[k - 1]) * a / (a - b));
        }
    }
    if crossings.len() < 3 {
        return None;
    }
    let n = crossings.len();
    Some((2.0 * (crossings[n - 1] - crossings[0]) / (n - 1) as f64, n))
}

/// Gas particles inside the drop and drop particles outside it, judged against the drop's
/// equivalent ellipse with a margin of `margin` (m) on either side of its boundary.
pub fn mixing(s: &Snapshot, sh: &Shape, drop: u32, margin: f64) -> (usize, usize) {
    let d = s.dim;
    let (c, sn) = (sh.angle.cos(), sh.angle.sin());
    let (mut gas_in, mut drop_out) = (0, 0);
    for i in 0..s.len() {
        let x = s.pos[i * d] as f64 - sh.centroid[0];
        let y = s.pos[i * d + 1] as f64 - sh.centroid[1];
        let (u, v) = (c * x + sn * y, -sn * x + c * y);
        let q_in = (u / (sh.a - margin)).powi(2) + (v / (sh.b - margin)).powi(2);
        let q_out = (u / (sh.a + margin)).powi(2) + (v / (sh.b + margin)).powi(2);
        if s.phase[i] != drop && q_in < 1.0 {
            gas_in += 1;
        }
        if s.phase[i] == drop && q_out > 1.0 {
            drop_out += 1;
        }
    }
    (gas_in, drop_out)
}

/// Result of one droplet run.
#[derive(Clone, Debug, Serialize)]
pub struct DropletResult {
    pub sigma: f64,
    pub resolution: u32,
    pub particles: u64,
    pub periods_run: f64,
    pub period_sph: f64,
    pub period_lamb: f64,
    /// (T_sph - T_lamb) / T_lamb.
    pub rel_error: f64,
    pub zero_crossings: usize,
    pub gas_inside_drop: usize,
    pub drop_particles_outside: usize,
    pub drop_particles_start: usize,
    pub drop_particles_end: usize,
    pub wall_seconds: f64,
    pub steps: u64,
    #[serde(skip)]
    pub history: Vec<Shape>,
    #[serde(skip)]
    pub snapshots: Vec<Snapshot>,
}

/// Run one droplet; keeps snapshots at t/T = 0, 0.25, 0.5, 0.75, 1 when `keep_snapshots`.
pub fn run(
    sigma: f64,
    resolution: u32,
    periods: f64,
    opts: &RunOptions,
    keep_snapshots: bool,
) -> Result<DropletResult> {
    run_with(sigma, resolution, periods, &[], opts, keep_snapshots)
}

/// [`run`] with extra `key=value` scene overrides applied after the sweep's own.
pub fn run_with(
    sigma: f64,
    resolution: u32,
    periods: f64,
    sets: &[String],
    opts: &RunOptions,
    keep_snapshots: bool,
) -> Result<DropletResult> {
    let sc = scene(sigma, resolution, periods)?.with_overrides(sets)?;
    let r = R_OVER_L * sc.domain.size[0];
    let t_lamb = lamb_period(r, sc.phases[1].density, sc.phases[0].density, sigma);
    let dr = sc.spacing();
    let mut history = Vec::new();
    let mut snaps = Vec::new();
    let mut next_snap = 0usize;
    let mut drop_start = 0usize;
    let res = solver::run_observed(&sc, opts, |d: &Diagnostics, be: &mut dyn Backend| {
        let s = be.snapshot()?;
        if d.step == 0 {
            drop_start = s.phase.iter().filter(|&&p| p == 1).count();
        }
        history.push(shape(&s, 1));
        if keep_snapshots && next_snap <= 4 && d.t >= next_snap as f64 * 0.25 * t_lamb - 1e-9 {
            snaps.push(s);
            next_snap += 1;
        }
        Ok(())
    })?;
    let t: Vec<f64> = history.iter().map(|h| h.t).collect();
    let dd: Vec<f64> = history.iter().map(|h| h.deformation).collect();
    let Some((period, nc)) = period_from_series(&t, &dd) else {
        bail!("droplet sigma = {sigma}: the deformation did not oscillate (fewer than 3 zero crossings in {periods} periods)");
    };
    let last = &res.last;
    let sh = shape(last, 1);
    let (gas_in, drop_out) = mixing(last, &sh, 1, 1.5 * dr);
    Ok(DropletResult {
        sigma,
        resolution,
        particles: res.summary.particles,
        periods_run: periods,
        period_sph: period,
        period_lamb: t_lamb,
        rel_error: (period - t_lamb) / t_lamb,
        zero_crossings: nc,
        gas_inside_drop: gas_in,
        drop_particles_outside: drop_out,
        drop_particles_start: drop_start,
        drop_particles_end: last.phase.iter().filter(|&&p| p == 1).count(),
        wall_seconds: res.summary.wall_seconds,
        steps: res.summary.steps,
        history,
        snapshots: snaps,
    })
}

/// Write the sweep table, the period-vs-sigma chart, deformation histories and the snapshots.
pub fn write_outputs(dir: &Path, results: &[DropletResult]) -> Result<()> {
    output::prepare_dir(dir)?;
    let rows: Vec<Vec<f64>> = results
        .iter()
        .map(|r| {
            vec![
                r.sigma,
                r.period_sph,
                r.period_lamb,
                r.rel_error,
                r.gas_inside_drop as f64,
                r.drop_particles_outside as f64,
                r.particles as f64,
                r.wall_seconds,
            ]
        })
        .collect();
    output::write_atomic(
        &dir.join("droplet_sweep.csv"),
        csv::table(
            &["sigma", "period_sph", "period_lamb", "rel_error", "gas_inside", "drop_outside", "particles", "wall_s"],
            &rows,
        )
        .as_bytes(),
    )?;
    output::write_atomic(&dir.join("droplet_sweep.json"), serde_json::to_string_pretty(results)?.as_bytes())?;
    let r0 = results.first().map_or(R_OVER_L, |_| R_OVER_L);
    let lamb: Vec<(f64, f64)> =
        (0..=60).map(|k| 0.2 * 30f64.powf(k as f64 / 60.0)).map(|s| (s, lamb_period(r0, 1.0, 0.001, s))).collect();
    plots::line_chart(
        &dir.join("droplet_period.png"),
        &plots::Chart {
            title: "Droplet oscillation period (paper Fig. 7)".into(),
            x_label: "surface tension sigma (N/m)".into(),
            y_label: "period T (s)".into(),
            log_x: true,
            log_y: true,
            series: vec![
                plots::Series { label: "Lamb (1932), mode 2".into(), points: lamb, style: plots::Style::Line },
                plots::Series {
                    label: "sphgpu".into(),
                    points: results.iter().map(|r| (r.sigma, r.period_sph)).collect(),
                    style: plots::Style::Points,
                },
            ],
            ..Default::default()
        },
    )?;
    let series: Vec<plots::Series> = results
        .iter()
        .map(|r| plots::Series {
            label: format!("sigma = {}", r.sigma),
            points: r.history.iter().map(|h| (h.t / r.period_lamb, h.deformation)).collect(),
            style: plots::Style::Line,
        })
        .collect();
    plots::line_chart(
        &dir.join("droplet_deformation.png"),
        &plots::Chart {
            title: "Drop deformation (Sxx - Syy)/(Sxx + Syy)".into(),
            x_label: "t / T_Lamb".into(),
            y_label: "deformation".into(),
            series,
            ..Default::default()
        },
    )?;
    if let Some(r) = results.iter().find(|r| !r.snapshots.is_empty()) {
        let rr = R_OVER_L;
        for (k, s) in r.snapshots.iter().enumerate() {
            let pts: Vec<(f64, f64, u32)> = (0..s.len())
                .map(|i| (((s.pos[2 * i] as f64) - 0.5) / rr, ((s.pos[2 * i + 1] as f64) - 0.5) / rr, s.phase[i]))
                .collect();
            plots::scatter_classes(
                &dir.join(format!("droplet_t{:03}.png", k * 25)),
                &format!("sigma = {}, t/T = {:.2}", r.sigma, s.time / r.period_lamb),
                [-1.6, 1.6, -1.6, 1.6],
                &pts,
                &["gas", "drop"],
            )?;
        }
    }
    Ok(())
}
