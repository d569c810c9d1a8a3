//! Oscillating droplet against Lamb's period (Szewc 2014, section 5.2; physics_notes (f)) and
//! against the viscous normal mode of the same drop.
//!
//! The period is measured from the drop's deformation D(t) = (Sxx - Syy) / (Sxx + Syy), with S
//! the second moments of the drop particles about their centroid, which the mode-2 oscillation
//! makes swing about (nearly) zero: a damped cosine about an offset is fitted to D from a
//! quarter period on (see [`fit_damped`]), which gives the period and the decay rate. Lamb's
//! inviscid 2D period is
//! T = 2 pi sqrt(R^3 (rho_D + rho_G) / (6 sigma)); the (rho_D + rho_G) form is used (the
//! correction is 0.05% at density ratio 1000).
//!
//! The case has Ohnesorge number Oh = mu_D / sqrt(rho_D sigma R) = sqrt(0.055) = 0.235, where
//! viscosity is not a small correction: the mode-2 normal mode of a viscous 2D drop
//! ([`viscous_mode`]) has a period 7.9% longer than Lamb's and loses 85% of its amplitude per
//! period. That is the reference the solver is validated against; the error against Lamb is
//! reported beside it.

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
/// The period fit skips the first quarter Lamb period, the non-modal start of the eq. 18 field.
pub const FIT_START: f64 = 0.25;
/// Further fit starts (in Lamb periods) whose periods give [`DropletResult::window_spread`]: how
/// much the period depends on how much of the start-up transient the fit sees.
pub const FIT_STARTS_SPREAD: [f64; 2] = [0.5, 0.75];

/// Lamb's mode-2 period (s) of a 2D drop: 2 pi sqrt(R^3 (rho_D + rho_G) / (6 sigma)).
pub fn lamb_period(r: f64, rho_d: f64, rho_g: f64, sigma: f64) -> f64 {
    2.0 * std::f64::consts::PI * (r * r * r * (rho_d + rho_g) / (6.0 * sigma)).sqrt()
}

/// Minimal complex arithmetic for [`viscous_mode`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct C(f64, f64);
impl std::ops::Add for C {
    type Output = C;
    fn add(self, o: C) -> C {
        C(self.0 + o.0, self.1 + o.1)
    }
}
impl std::ops::Sub for C {
    type Output = C;
    fn sub(self, o: C) -> C {
        C(self.0 - o.0, self.1 - o.1)
    }
}
impl std::ops::Mul for C {
    type Output = C;
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
}
impl std::ops::Div for C {
    type Output = C;
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
    }
}
impl C {
    fn re(x: f64) -> C {
        C(x, 0.0)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    /// Principal square root.
    fn sqrt(self) -> C {
        let m = self.abs();
        let re = (0.5 * (m + self.0)).sqrt();
        let im = (0.5 * (m - self.0)).sqrt();
        C(re, if self.1 < 0.0 { -im } else { im })
    }
}

/// Modified Bessel function I_n(z) of complex argument by its power series (|z| of a few here).
fn bessel_i(n: u32, z: C) -> C {
    let h = z * C::re(0.5);
    let h2 = h * h;
    let mut term = C::re(1.0);
    for k in 1..=n {
        term = term * h / C::re(k as f64);
    }
    let mut sum = term;
    for m in 1..200 {
        term = term * h2 / C::re((m * (m + n as usize)) as f64);
        sum = sum + term;
        if term.abs() < 1e-17 * sum.abs() {
            break;
        }
    }
    sum
}

/// Determinant of the linearised boundary conditions of mode n of a viscous 2D drop (no outer
/// fluid) at complex growth rate s: inside, u = grad(A r^n cos n theta) + curl(B I_n(k r) sin n
/// theta e_z) with k^2 = s/nu, surface r = R + eps cos n theta; kinematic condition, zero
/// tangential stress and the normal-stress balance with surface tension.
fn mode_det(s: C, n: u32, r: f64, rho: f64, mu: f64, sigma: f64) -> C {
    let nf = n as f64;
    let k = (s * C::re(rho / mu)).sqrt();
    let x = k * C::re(r);
    let i_n = bessel_i(n, x);
    let ip = (bessel_i(n - 1, x) + bessel_i(n + 1, x)) * C::re(0.5); // I_n'(x)
    let ipp = (C::re(1.0) + C::re(nf * nf) / (x * x)) * i_n - ip / x; // Bessel's equation
    let rn = |e: i32| r.powi(e);
    // rows: [A, B, eps]
    let a = [C::re(-nf * rn(n as i32 - 1)), C::re(-nf / r) * i_n, s];
    let b = [
        C::re(-nf * (nf - 2.0) * rn(n as i32 - 2) - nf * nf * rn(n as i32 - 2)),
        C::re(0.0) - (k * k * ipp - k * ip / C::re(r)) - C::re(nf * nf / (r * r)) * i_n,
        C::re(0.0),
    ];
    let c = [
        s * C::re(rho * rn(n as i32)) + C::re(2.0 * mu * nf * (nf - 1.0) * rn(n as i32 - 2)),
        C::re(2.0 * mu * nf) * (k * ip / C::re(r) - i_n / C::re(r * r)),
        C::re(sigma * (nf * nf - 1.0) / (r * r)),
    ];
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0])
}

/// Mode-2 normal mode of a viscous 2D drop of radius `r`, density `rho`, dynamic viscosity `mu`
/// and surface tension `sigma` (outer fluid neglected): (period (s), amplitude decay rate (1/s)).
/// The root s = -gamma + i omega of the dispersion relation, by the secant method from the
/// weak-damping estimate gamma = 4 nu / R^2 (Lamb). Inviscid limit: Lamb's period.
///
/// At this case's Oh^2 = 0.055: T = 1.0789 T_Lamb, gamma = 8.53 / s for sigma = 1 N/m. A
/// two-fluid version of the same relation (outer density rho/1000 and viscosity mu/100, outside
/// the solver) gives 1.0823 T_Lamb: the gas adds 0.3%.
pub fn viscous_mode(r: f64, rho: f64, mu: f64, sigma: f64) -> Option<(f64, f64)> {
    let w0 = (6.0 * sigma / (rho * r * r * r)).sqrt();
    let g0 = 4.0 * mu / (rho * r * r);
    let mut s0 = C(-g0, (w0 * w0 - g0 * g0).max(0.25 * w0 * w0).sqrt());
    let mut s1 = s0 * C::re(1.01);
    let f = |s: C| mode_det(s, 2, r, rho, mu, sigma);
    let (mut f0, mut f1) = (f(s0), f(s1));
    for _ in 0..100 {
        let d = f1 - f0;
        if d.abs() == 0.0 {
            break;
        }
        let s2 = s1 - f1 * (s1 - s0) / d;
        s0 = s1;
        f0 = f1;
        s1 = s2;
        f1 = f(s1);
        if (s1 - s0).abs() < 1e-13 * s1.abs() {
            break;
        }
    }
    (s1.1 > 0.0 && s1.0.is_finite()).then(|| (2.0 * std::f64::consts::PI / s1.1, -s1.0))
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

/// Least-squares fit of a damped oscillation about an offset,
/// D(t) ~ e^(-gamma t) (a cos omega t + b sin omega t) + c, to the samples with t >= `t0`:
/// (period 2 pi / omega, decay rate gamma), or None when no oscillation fits. For each (omega,
/// gamma) the model is linear in (a, b, c), so the fit scans omega and gamma on a grid around the
/// guess `omega0` (0.4 to 2.5 omega0, gamma 0 to 3 omega0), solving the 3 x 3 normal equations
/// at each point, then refines the best point twice on finer grids.
///
/// A fit, not zero crossings or extrema: the case is strongly damped (the amplitude falls 85%
/// a period), the drop keeps a small offset of D at coarse resolution (D ~ -0.004 at 40 x 40),
/// and the first half period is the non-modal start of the eq. 18 field; crossings of D - mean(D)
/// (the old estimator) moved by up to 11% on a synthetic damped sine with this case's decay.
pub fn fit_damped(t: &[f64], d: &[f64], t0: f64, omega0: f64) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = t.iter().zip(d).filter(|(t, _)| **t >= t0).map(|(t, d)| (*t, *d)).collect();
    if pts.len() < 8 {
        return None;
    }
    let resid = |w: f64, g: f64| -> f64 {
        let mut m = [[0.0f64; 3]; 3];
        let mut v = [0.0f64; 3];
        for &(t, y) in &pts {
            let e = (-g * (t - t0)).exp();
            let f = [e * (w * t).cos(), e * (w * t).sin(), 1.0];
            for i in 0..3 {
                v[i] += f[i] * y;
                for j in 0..3 {
                    m[i][j] += f[i] * f[j];
                }
            }
        }
        let Some(x) = solve3(m, v) else { return f64::INFINITY };
        pts.iter()
            .map(|&(t, y)| {
                let e = (-g * (t - t0)).exp();
                let r = y - e * (x[0] * (w * t).cos() + x[1] * (w * t).sin()) - x[2];
                r * r
            })
            .sum()
    };
    let (mut w_lo, mut w_hi, mut g_lo, mut g_hi) = (0.4 * omega0, 2.5 * omega0, 0.0, 3.0 * omega0);
    let mut best = (f64::INFINITY, omega0, 0.0);
    for _ in 0..3 {
        let nw = 80;
        for iw in 0..=nw {
            let w = w_lo + (w_hi - w_lo) * iw as f64 / nw as f64;
            for ig in 0..=40 {
                let g = g_lo + (g_hi - g_lo) * ig as f64 / 40.0;
                let r = resid(w, g);
                if r < best.0 {
                    best = (r, w, g);
                }
            }
        }
        let (dw, dg) = (2.0 * (w_hi - w_lo) / nw as f64, 2.0 * (g_hi - g_lo) / 40.0);
        (w_lo, w_hi, g_lo, g_hi) = (best.1 - dw, best.1 + dw, (best.2 - dg).max(0.0), best.2 + dg);
    }
    let (_, w, g) = best;
    // a best omega on the edge of the first grid is no oscillation
    (w > 0.41 * omega0 && w < 2.49 * omega0 && best.0.is_finite()).then(|| (2.0 * std::f64::consts::PI / w, g))
}

/// Solve a 3 x 3 system by Cramer's rule; None when singular.
fn solve3(m: [[f64; 3]; 3], v: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    if !(d.abs() > 1e-300) {
        return None;
    }
    let mut x = [0.0; 3];
    for (k, xk) in x.iter_mut().enumerate() {
        let mut a = m;
        for i in 0..3 {
            a[i][k] = v[i];
        }
        *xk = det(a) / d;
    }
    Some(x)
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
    /// Period of the viscous mode-2 normal mode ([`viscous_mode`]) (s).
    pub period_viscous: f64,
    /// (T_sph - T_viscous) / T_viscous: what the validation bounds.
    pub rel_error_viscous: f64,
    /// Range of the fitted period over the fit starts [`FIT_START`] and [`FIT_STARTS_SPREAD`]
    /// (max - min) / T_viscous: an error estimate of the period itself. A strongly damped mode
    /// (this case's amplitude falls to 15% in a period) leaves few cycles above the particle
    /// noise, and a spread above the bound makes the error figure inconclusive.
    pub window_spread: f64,
    /// Fitted amplitude decay rate gamma of the deformation (1/s).
    pub decay_rate: f64,
    /// Decay rate of the viscous normal mode (1/s).
    pub decay_rate_viscous: f64,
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
    let (t_visc, visc_decay) = viscous_mode(r, sc.phases[1].density, sc.phases[1].viscosity, sigma)
        .ok_or_else(|| anyhow::anyhow!("droplet sigma = {sigma}: the viscous mode-2 root was not found"))?;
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
    let Some((period, decay)) = fit_damped(&t, &dd, FIT_START * t_lamb, 2.0 * std::f64::consts::PI / t_lamb) else {
        bail!("droplet sigma = {sigma}: no damped oscillation fits the deformation over {periods} periods");
    };
    let mut periods_fitted = vec![period];
    for f in FIT_STARTS_SPREAD {
        if let Some((p, _)) = fit_damped(&t, &dd, f * t_lamb, 2.0 * std::f64::consts::PI / t_lamb) {
            periods_fitted.push(p);
        }
    }
    let spread = periods_fitted.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
        - periods_fitted.iter().fold(f64::INFINITY, |a, &b| a.min(b));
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
        period_viscous: t_visc,
        rel_error_viscous: (period - t_visc) / t_visc,
        window_spread: spread / t_visc,
        decay_rate: decay,
        decay_rate_viscous: visc_decay,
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
                r.period_viscous,
                r.rel_error_viscous,
                r.decay_rate,
                r.decay_rate_viscous,
                r.gas_inside_drop as f64,
                r.drop_particles_outside as f64,
                r.particles as f64,
                r.wall_seconds,
                r.window_spread,
            ]
        })
        .collect();
    output::write_atomic(
        &dir.join("droplet_sweep.csv"),
        csv::table(
            &[
                "sigma",
                "period_sph",
                "period_lamb",
                "rel_error",
                "period_viscous",
                "rel_error_viscous",
                "decay_rate",
                "decay_rate_viscous",
                "gas_inside",
                "drop_outside",
                "particles",
                "wall_s",
                "window_spread",
            ],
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
                    label: "viscous normal mode (Oh^2 = 0.055)".into(),
                    points: (0..=60)
                        .map(|k| 0.2 * 30f64.powf(k as f64 / 60.0))
                        .filter_map(|s| {
                            let mu = (CA2_OVER_WE * r0 * s).sqrt();
                            viscous_mode(r0, 1.0, mu, s).map(|(t, _)| (s, t))
                        })
                        .collect(),
                    style: plots::Style::Line,
                },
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
    for r in results {
        let rows: Vec<Vec<f64>> = r.history.iter().map(|h| vec![h.t, h.t / r.period_lamb, h.deformation]).collect();
        output::write_atomic(
            &dir.join(format!("droplet_history_sigma{}.csv", r.sigma)),
            csv::table(&["t", "t_over_T_lamb", "deformation"], &rows).as_bytes(),
        )?;
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The fit on synthetic damped sines sampled like the validation (T_Lamb / 50, from a
    /// quarter period on), with no damping, a third of this case's decay and the decay itself
    /// (gamma T = 1.92), with an offset and lattice-like noise.
    #[test]
    fn fit_of_damped_sines() {
        let t_true = 1.0794;
        let w = 2.0 * std::f64::consts::PI / t_true;
        for gamma_t in [0.0, 0.6, 1.92] {
            for (offset, noise) in [(0.0, 0.0), (-0.05, 0.0), (0.02, 5e-3)] {
                let t: Vec<f64> = (0..=125).map(|k| k as f64 / 50.0).collect();
                let d: Vec<f64> = t
                    .iter()
                    .enumerate()
                    .map(|(k, &t)| {
                        (-gamma_t / t_true * t).exp() * (w * t).sin()
                            + offset
                            + noise * if k % 2 == 0 { -1.0 } else { 1.0 }
                    })
                    .collect();
                let (p, g) = fit_damped(&t, &d, 0.25, 2.0 * std::f64::consts::PI).unwrap();
                assert!((p - t_true).abs() < 3e-3 * t_true, "decay {gamma_t}, offset {offset}: period {p}");
                assert!((g - gamma_t / t_true).abs() < 0.02 + 0.02 * gamma_t, "decay {gamma_t}: fitted {g}");
            }
        }
    }

    #[test]
    fn no_oscillation_no_period() {
        let t: Vec<f64> = (0..=125).map(|k| k as f64 / 50.0).collect();
        let d: Vec<f64> = t.iter().map(|&t| 0.01 * (-t).exp()).collect();
        assert!(fit_damped(&t, &d, 0.25, 2.0 * std::f64::consts::PI).is_none());
    }

    #[test]
    fn viscous_mode_limits() {
        let (r, rho, sigma) = (0.1875, 1.0, 1.0);
        let lamb = lamb_period(r, rho, 0.0, sigma);
        // nearly inviscid: Lamb's period and the weak-damping rate 4 nu / R^2
        let mu = 1e-5;
        let (t, g) = viscous_mode(r, rho, mu, sigma).unwrap();
        assert!((t / lamb - 1.0).abs() < 1e-4, "{t} vs {lamb}");
        assert!((g / (4.0 * mu / (rho * r * r)) - 1.0).abs() < 0.05, "decay {g}");
        // this case, Oh^2 = 0.055 (the values of an independent scipy solution of the same relation)
        let mu = (CA2_OVER_WE * r * sigma * rho).sqrt();
        let (t, g) = viscous_mode(r, rho, mu, sigma).unwrap();
        assert!((t / lamb - 1.0794).abs() < 5e-4, "T / T_Lamb = {}", t / lamb);
        assert!((g - 8.5296).abs() < 1e-3, "decay {g}");
    }
}
