//! Analytic flows beyond the paper, which catch errors the cavity hides (physics_notes (g)):
//! the Taylor-Green vortex (periodic box, viscous decay) and body-force Poiseuille flow between
//! plates (transient series and steady profile). Each returns error norms; `ladder` runs a
//! resolution ladder and gives the observed order of convergence.

use crate::backend::{Backend, Diagnostics, Snapshot};
use crate::scene::Scene;
use crate::solver::{self, RunOptions};
use anyhow::{bail, Result};
use serde::Serialize;
use std::f64::consts::PI;

pub const TAYLOR_GREEN: &str = include_str!("../../cases/taylor_green.toml");
pub const POISEUILLE: &str = include_str!("../../cases/poiseuille.toml");
pub const HYDROSTATIC: &str = include_str!("../../cases/hydrostatic.toml");

/// Start of the window over which the Taylor-Green decay rate is fitted (s = L/U): after the
/// acoustic start-up transient of the weakly-compressible start from uniform pressure.
pub const TG_FIT_FROM: f64 = 0.4;

/// Error figures of one run.
#[derive(Clone, Debug, Serialize)]
pub struct CaseErrors {
    pub case: String,
    pub resolution: u32,
    pub particles: u64,
    /// The headline error of the case (TG: relative decay-rate error; Poiseuille: steady L2).
    pub error: f64,
    /// Secondary figures, by name.
    pub details: Vec<(String, f64)>,
    pub wall_seconds: f64,
    pub steps: u64,
    pub backend: String,
    pub block_size: Option<u32>,
}

/// The validations' fits use the solver's least-squares slope (its steady-state test does too).
pub use crate::solver::least_squares_slope;

/// Taylor-Green at `resolution` particles across the unit box: relative error of the energy
/// decay rate (fit of ln E over t >= 0.4) against 2b = -16 pi^2 nu / L^2, plus the L2 velocity
/// error at t_end relative to the analytic amplitude.
pub fn taylor_green(resolution: u32, sets: &[String], opts: &RunOptions) -> Result<CaseErrors> {
    let sc = Scene::from_toml(TAYLOR_GREEN, "cases/taylor_green.toml")?
        .with_overrides(sets)?
        .with_overrides(&[format!("particles.resolution={resolution}"), "output.vtk=false".into()])?;
    let l = sc.domain.size[0];
    let nu = sc.phases[0].viscosity / sc.phases[0].density;
    let u0 = sc.initial_velocity.amplitude;
    let b = -8.0 * PI * PI * nu / (l * l);
    let mut t = Vec::new();
    let mut lnk = Vec::new();
    let res = solver::run_observed(&sc, opts, |d: &Diagnostics, _be: &mut dyn Backend| {
        if d.t >= TG_FIT_FROM - 1e-9 && d.kinetic_energy > 0.0 {
            t.push(d.t);
            lnk.push(d.kinetic_energy.ln());
        }
        Ok(())
    })?;
    if t.len() < 3 {
        bail!("Taylor-Green: fewer than 3 samples after t = {TG_FIT_FROM}: raise time.t_end");
    }
    let rate = least_squares_slope(&t, &lnk);
    let exact = 2.0 * b;
    let s = &res.last;
    let tt = s.time;
    let k = 2.0 * PI / l;
    let amp = u0 * (b * tt).exp();
    let mut e2 = 0.0;
    for i in 0..s.len() {
        let (x, y) = (s.pos[2 * i] as f64, s.pos[2 * i + 1] as f64);
        let ue = -amp * (k * x).cos() * (k * y).sin();
        let ve = amp * (k * x).sin() * (k * y).cos();
        e2 += (s.vel[2 * i] as f64 - ue).powi(2) + (s.vel[2 * i + 1] as f64 - ve).powi(2);
    }
    let l2 = (e2 / s.len() as f64).sqrt() / amp;
    let e_end = res.history.last().map_or(0.0, |d| d.kinetic_energy);
    let e_exact = 0.25 * u0 * u0 * sc.phases[0].density * l * l * (2.0 * b * tt).exp();
    Ok(CaseErrors {
        case: "taylor-green".into(),
        resolution,
        particles: res.summary.particles,
        error: (rate - exact).abs() / exact.abs(),
        details: vec![
            ("decay_rate".into(), rate),
            ("decay_rate_exact".into(), exact),
            ("velocity_l2_rel_at_t_end".into(), l2),
            ("energy_ratio_at_t_end".into(), e_end / e_exact),
        ],
        wall_seconds: res.summary.wall_seconds,
        steps: res.summary.steps,
        backend: res.summary.backend.kind.clone(),
        block_size: res.summary.backend.block_size,
    })
}

/// Transient Poiseuille velocity (series of physics_notes (g), `terms` terms).
pub fn poiseuille_u(y: f64, t: f64, f: f64, l: f64, nu: f64, terms: usize) -> f64 {
    let mut u = f * y * (l - y) / (2.0 * nu);
    for n in 0..terms {
        let m = (2 * n + 1) as f64;
        u -= 4.0 * f * l * l / (nu * PI.powi(3) * m.powi(3))
            * (m * PI * y / l).sin()
            * (-(m * m) * PI * PI * nu * t / (l * l)).exp();
    }
    u
}

fn poiseuille_l2(s: &Snapshot, f: f64, l: f64, nu: f64) -> f64 {
    let umax = f * l * l / (8.0 * nu);
    let mut e2 = 0.0;
    for i in 0..s.len() {
        let y = s.pos[2 * i + 1] as f64;
        let ue = poiseuille_u(y, s.time, f, l, nu, 200);
        e2 += (s.vel[2 * i] as f64 - ue).powi(2) + (s.vel[2 * i + 1] as f64).powi(2);
    }
    (e2 / s.len() as f64).sqrt() / umax
}

/// Poiseuille with `resolution` particles across the channel: L2 error of the particle
/// velocities against the steady profile at t_end (~10 diffusion times) and against the
/// transient series at t = 0.05 s, both relative to u_max.
pub fn poiseuille(resolution: u32, sets: &[String], opts: &RunOptions) -> Result<CaseErrors> {
    let base = Scene::from_toml(POISEUILLE, "cases/poiseuille.toml")?.with_overrides(sets)?;
    // resolution counts particles across the channel (y); the scene's counts along x
    let rx = (resolution as f64 * base.domain.size[0] / base.domain.size[1]).round() as u32;
    let sc = base.with_overrides(&[format!("particles.resolution={rx}"), "output.vtk=false".into()])?;
    let l = sc.domain.size[1];
    let nu = sc.phases[0].viscosity / sc.phases[0].density;
    let f = sc.gravity[0];
    let mut transient = None;
    let res = solver::run_observed(&sc, opts, |d: &Diagnostics, be: &mut dyn Backend| {
        if transient.is_none() && d.t >= 0.05 - 1e-9 {
            transient = Some(poiseuille_l2(&be.snapshot()?, f, l, nu));
        }
        Ok(())
    })?;
    let steady = poiseuille_l2(&res.last, f, l, nu);
    Ok(CaseErrors {
        case: "poiseuille".into(),
        resolution,
        particles: res.summary.particles,
        error: steady,
        details: vec![("transient_l2_rel_at_t0.05".into(), transient.unwrap_or(f64::NAN))],
        wall_seconds: res.summary.wall_seconds,
        steps: res.summary.steps,
        backend: res.summary.backend.kind.clone(),
        block_size: res.summary.backend.block_size,
    })
}

/// Hydrostatic tank with `resolution` particles across: relative error of the pressure gradient
/// (least-squares slope of p against y over the particles between 0.1 H and 0.9 H) against
/// -rho g with the particles' mean density, and the largest residual speed over sqrt(g H).
pub fn hydrostatic(resolution: u32, sets: &[String], opts: &RunOptions) -> Result<CaseErrors> {
    let sc = Scene::from_toml(HYDROSTATIC, "cases/hydrostatic.toml")?
        .with_overrides(sets)?
        .with_overrides(&[format!("particles.resolution={resolution}"), "output.vtk=false".into()])?;
    let g = -sc.gravity[1];
    let hgt = sc.domain.size[1];
    let res = solver::run(&sc, opts)?;
    let s = &res.last;
    let (mut ys, mut ps, mut rho_sum) = (Vec::new(), Vec::new(), 0.0);
    for i in 0..s.len() {
        let y = s.pos[2 * i + 1] as f64;
        rho_sum += s.rho[i] as f64;
        if y > 0.1 * hgt && y < 0.9 * hgt {
            ys.push(y);
            ps.push(s.p[i] as f64);
        }
    }
    let rho_mean = rho_sum / s.len() as f64;
    let slope = least_squares_slope(&ys, &ps);
    let exact = -rho_mean * g;
    let vmax = res.history.last().map_or(0.0, |d| d.max_speed) / (g * hgt).sqrt();
    Ok(CaseErrors {
        case: "hydrostatic".into(),
        resolution,
        particles: res.summary.particles,
        error: (slope - exact).abs() / exact.abs(),
        details: vec![("dp_dy".into(), slope), ("dp_dy_exact".into(), exact), ("max_speed_over_sqrt_gH".into(), vmax)],
        wall_seconds: res.summary.wall_seconds,
        steps: res.summary.steps,
        backend: res.summary.backend.kind.clone(),
        block_size: res.summary.backend.block_size,
    })
}

/// Observed order of convergence: -slope of ln(error) against ln(resolution).
pub fn observed_order(rows: &[CaseErrors]) -> f64 {
    let x: Vec<f64> = rows.iter().map(|r| (r.resolution as f64).ln()).collect();
    let y: Vec<f64> = rows.iter().map(|r| r.error.max(1e-300).ln()).collect();
    -least_squares_slope(&x, &y)
}

/// Indices of the Pareto-optimal points (no other point is both faster and more accurate).
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            !points.iter().enumerate().any(|(j, q)| {
                j != i && q.0 <= points[i].0 && q.1 <= points[i].1 && (q.0 < points[i].0 || q.1 < points[i].1)
            })
        })
        .collect()
}

/// Marks the Pareto front over every point of `series` (an accuracy-against-speed chart: x the
/// time, y the error): a dashed "Pareto front" series through the front's points in x order, or,
/// when one point dominates all others (a line of one point is not drawn, and a marker on top
/// would hide that run's own), " (the Pareto front)" on the label of the series holding it.
pub fn mark_pareto_front(series: &mut Vec<crate::output::plots::Series>) {
    use crate::output::plots::{Series, Style};
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.points.iter().copied()).collect();
    let mut front: Vec<(f64, f64)> = pareto_front(&all).into_iter().map(|i| all[i]).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    front.dedup();
    if let [only] = front[..] {
        if let Some(s) = series.iter_mut().find(|s| s.points.contains(&only)) {
            s.label.push_str(" (the Pareto front)");
        }
    } else if !front.is_empty() {
        series.push(Series { label: "Pareto front".into(), points: front, style: Style::Dashed });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn poiseuille_series_starts_at_rest_and_reaches_the_parabola() {
        let (f, l, nu) = (8.0, 1.0, 1.0);
        for &y in &[0.1, 0.3, 0.5, 0.9] {
            assert!(poiseuille_u(y, 0.0, f, l, nu, 2000).abs() < 1e-6, "u(y={y}, 0)");
            let steady = f * y * (l - y) / (2.0 * nu);
            assert!((poiseuille_u(y, 5.0, f, l, nu, 50) - steady).abs() < 1e-12);
        }
    }
    #[test]
    fn pareto_front_keeps_non_dominated_points() {
        let pts = [(1.0, 0.1), (2.0, 0.05), (3.0, 0.2), (0.5, 0.3)];
        assert_eq!(pareto_front(&pts), vec![0, 1, 3]);
    }
    #[test]
    fn order_of_a_second_order_ladder_is_two() {
        let rows: Vec<CaseErrors> = [16u32, 32, 64]
            .iter()
            .map(|&n| CaseErrors {
                case: "x".into(),
                resolution: n,
                particles: 0,
                error: 1.0 / (n as f64 * n as f64),
                details: vec![],
                wall_seconds: 0.0,
                steps: 0,
                backend: "cpu".into(),
                block_size: None,
            })
            .collect();
        assert!((observed_order(&rows) - 2.0).abs() < 1e-12);
    }
}
