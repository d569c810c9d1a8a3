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
//! period. That is the reference period; the error against Lamb is reported beside it.
//!
//! Since session 29 the verdict compares the whole history with linear theory's from the same
//! start ([`super::linear_drop`]): the linear drop of the same start whose history best matches
//! the SPH's, D(t) ~ A D_lin[m mu](t / s) + c ([`linear_clock`]), is the SPH drop's effective
//! surface tension and viscosity, and its normal mode's period is the SPH period, with the
//! start's aperiodic part modelled instead of skipped. The damped-sine fits are still reported:
//! on linear theory's own history they find T_visc to 0.06% (docs/validation.md).

use super::linear_drop;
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

/// Fit starts (in Lamb periods) of the clock fit against the linear reference: the first judges,
/// the range over all three is [`DropletResult::window_spread_linear`]. From t = 0, since the
/// reference holds the start.
pub const LINEAR_FIT_STARTS: [f64; 3] = [0.0, 0.25, 0.5];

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
    scene_with(sigma, resolution, periods, &Numbers::default())
}

/// The dimensionless numbers that set the drop's viscosity and initial velocity for a given
/// sigma: Ca = mu_D u0 / sigma and Ca^2/We = mu_D^2 / (R sigma rho_D) = Oh^2.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Numbers {
    pub capillary: f64,
    pub ca2_over_we: f64,
}

impl Default for Numbers {
    /// The paper's: Ca = 0.065, Ca^2/We = 0.055 (Oh = 0.235).
    fn default() -> Numbers {
        Numbers { capillary: CA, ca2_over_we: CA2_OVER_WE }
    }
}

impl Numbers {
    /// Check both are positive and finite, naming the flag to fix.
    pub fn check(&self) -> Result<()> {
        if !(self.capillary > 0.0 && self.capillary.is_finite()) {
            bail!(
                "--ca {}: the capillary number mu_D u0 / sigma must be positive (the paper's is 0.065)",
                self.capillary
            );
        }
        if !(self.ca2_over_we > 0.0 && self.ca2_over_we.is_finite()) {
            bail!(
                "--ca2-over-we {}: Ca^2/We = mu_D^2 / (R sigma rho_D) must be positive (the paper's is 0.055)",
                self.ca2_over_we
            );
        }
        Ok(())
    }
}

/// [`scene`] at other dimensionless numbers (the drop's viscosity from Ca^2/We, the gas's a
/// hundredth of it, u0 from Ca).
pub fn scene_with(sigma: f64, resolution: u32, periods: f64, n: &Numbers) -> Result<Scene> {
    n.check()?;
    let base = Scene::from_toml(CASE, "cases/droplet.toml")?;
    let l = base.domain.size[0];
    let r = R_OVER_L * l;
    let rho_d = base.phases[1].density;
    let rho_g = base.phases[0].density;
    let mu_d = (n.ca2_over_we * r * sigma * rho_d).sqrt();
    let u0 = n.capillary * sigma / mu_d;
    let c = (sigma / (rho_d * r * 0.01)).sqrt();
    let mut sets = vec![
        format!("surface_tension.coefficient={sigma}"),
        format!("phase.1.viscosity={mu_d}"),
        format!("phase.0.viscosity={}", mu_d / 100.0),
        format!("initial_velocity.amplitude={u0}"),
        format!("eos.sound_speed={c}"),
        format!("particles.resolution={resolution}"),
    ];
    // a start pressure (the drop's Laplace pressure sigma / R) scales with sigma, as B does
    let sigma_case = base.surface_tension.coefficient;
    for (k, ph) in base.phases.iter().enumerate() {
        if ph.initial_pressure != 0.0 {
            sets.push(format!("phase.{k}.initial_pressure={}", ph.initial_pressure * sigma / sigma_case));
        }
    }
    let s = base.with_overrides(&sets)?;
    // the run's length and sampling in periods of the drop as built ([`drop_radius`]), whose
    // references the validation compares with
    let t_built = lamb_period(drop_radius(&s)?, rho_d, rho_g, sigma);
    let mut s = s.with_overrides(&[
        format!("time.t_end={}", periods * t_built),
        format!("output.interval={}", t_built / 50.0),
        format!("output.vtk_interval={}", t_built / 4.0),
    ])?;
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

/// What rides on the damped mode in [`fit_damped_with`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offset {
    /// A constant c (the validation's model, [`fit_damped`]).
    Constant,
    /// c + d e^(-beta (t - t0)): a constant plus a relaxing, non-oscillatory part (the lattice
    /// start's shape settling; the viscous initial-value problem also has an aperiodic part beside
    /// the normal mode, Prosperetti 1980).
    Relaxing,
}

/// A fitted damped oscillation (see [`fit_damped_with`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DampedFit {
    /// 2 pi / omega (s).
    pub period: f64,
    /// Amplitude decay rate gamma (1/s).
    pub decay: f64,
    /// Rate beta of the relaxing offset (1/s); 0 for [`Offset::Constant`].
    pub relax_rate: f64,
    /// Root-mean-square residual of the fit (units of D).
    pub rms: f64,
    /// The fit's start t0 (s) and its amplitudes (a, b, c, d): see [`DampedFit::eval`].
    pub t0: f64,
    pub amplitudes: [f64; 4],
}

impl DampedFit {
    /// The fitted model at time `t` (s):
    /// e^(-gamma (t - t0)) (a cos omega t + b sin omega t) + c + d e^(-beta (t - t0)).
    pub fn eval(&self, t: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI / self.period;
        let [a, b, c, d] = self.amplitudes;
        (-self.decay * (t - self.t0)).exp() * (a * (w * t).cos() + b * (w * t).sin())
            + c
            + d * (-self.relax_rate * (t - self.t0)).exp()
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
    fit_damped_with(t, d, t0, omega0, Offset::Constant).map(|f| (f.period, f.decay))
}

/// [`fit_damped`] with a choice of offset model. [`Offset::Relaxing`] adds
/// d e^(-beta (t - t0)) to the constant, linear in d for each beta, so the scan gains a third axis:
/// beta on a logarithmic grid from 0.02 to 3 omega0 (a relaxation over 8 periods down to one
/// over a twentieth of one), refined with omega and gamma. The relaxing model is the one that
/// follows a drop whose mean shape is still settling while it oscillates (the better-conditioned
/// droplet at 100 across, docs/validation.md), where a constant offset misfits and the period
/// then moves with the fit's start.
pub fn fit_damped_with(t: &[f64], d: &[f64], t0: f64, omega0: f64, offset: Offset) -> Option<DampedFit> {
    // a sample at the start itself, up to rounding of the recorded times, is in
    let from = t0 - 1e-6 * t0.abs();
    let pts: Vec<(f64, f64)> = t.iter().zip(d).filter(|(t, _)| **t >= from).map(|(t, d)| (*t, *d)).collect();
    let relaxing = offset == Offset::Relaxing;
    if pts.len() < if relaxing { 10 } else { 8 } {
        return None;
    }
    let n = if relaxing { 4 } else { 3 };
    // Sum of squared residuals of the linear least-squares fit on a grid of (omega, gamma,
    // log(beta / omega0)): the oscillatory columns are computed once per (omega, gamma), the
    // relaxing column once per beta.
    let scan = |ws: &[f64], gs: &[f64], lbs: &[f64]| -> Vec<f64> {
        let relax: Vec<Vec<f64>> =
            lbs.iter().map(|lb| pts.iter().map(|&(t, _)| (-omega0 * lb.exp() * (t - t0)).exp()).collect()).collect();
        let mut out = Vec::with_capacity(ws.len() * gs.len() * lbs.len());
        let mut osc = vec![[0.0f64; 2]; pts.len()];
        for &w in ws {
            for &g in gs {
                for (o, &(t, _)) in osc.iter_mut().zip(&pts) {
                    let e = (-g * (t - t0)).exp();
                    *o = [e * (w * t).cos(), e * (w * t).sin()];
                }
                for rc in &relax {
                    let col = |k: usize| [osc[k][0], osc[k][1], 1.0, if relaxing { rc[k] } else { 0.0 }];
                    out.push(least_squares(&pts, n, col).map_or(f64::INFINITY, |(_, r)| r));
                }
            }
        }
        out
    };
    let axis = |lo: f64, hi: f64, m: usize| -> Vec<f64> {
        if m == 0 {
            vec![lo]
        } else {
            (0..=m).map(|i| lo + (hi - lo) * i as f64 / m as f64).collect()
        }
    };
    // The first grid: omega 0.4 to 2.5 omega0, gamma 0 to 3 omega0, beta 0.02 to 3 omega0 (a
    // relaxation over 8 periods down to one over a twentieth of one).
    let (w_lo, w_hi, g_lo, g_hi) = (0.4 * omega0, 2.5 * omega0, 0.0, 3.0 * omega0);
    let (lb_lo, lb_hi) = if relaxing { ((0.02f64).ln(), 3f64.ln()) } else { (0.0, 0.0) };
    let (nw, ng, nb) = if relaxing { (42, 24, 16) } else { (80, 40, 0) };
    let (ws, gs, lbs) = (axis(w_lo, w_hi, nw), axis(g_lo, g_hi, ng), axis(lb_lo, lb_hi, nb));
    let coarse = scan(&ws, &gs, &lbs);
    let at = |iw: usize, ig: usize, ib: usize| coarse[(iw * gs.len() + ig) * lbs.len() + ib];
    // Starting points: the first grid's best point for the constant model (two dimensions, one
    // basin in practice); for the relaxing model its eight best local minima, as the third axis
    // makes separate basins common (a relaxing offset can trade against the decay).
    let mut starts: Vec<(f64, usize, usize, usize)> = Vec::new();
    for iw in 0..ws.len() {
        for ig in 0..gs.len() {
            for ib in 0..lbs.len() {
                let r = at(iw, ig, ib);
                let is_min = !relaxing
                    || (-1i64..=1).all(|a| {
                        (-1i64..=1).all(|b| {
                            (-1i64..=1).all(|c| {
                                let (jw, jg, jb) = (iw as i64 + a, ig as i64 + b, ib as i64 + c);
                                jw < 0
                                    || jg < 0
                                    || jb < 0
                                    || jw >= ws.len() as i64
                                    || jg >= gs.len() as i64
                                    || jb >= lbs.len() as i64
                                    || (a, b, c) == (0, 0, 0)
                                    || at(jw as usize, jg as usize, jb as usize) >= r
                            })
                        })
                    });
                if r.is_finite() && is_min {
                    starts.push((r, iw, ig, ib));
                }
            }
        }
    }
    starts.sort_by(|a, b| a.0.total_cmp(&b.0));
    starts.truncate(if relaxing { 16 } else { 1 });
    // (residual, omega, gamma, log beta, inside the first grid's omega range)
    let mut starts: Vec<(f64, f64, f64, f64, bool)> =
        starts.into_iter().map(|(r, iw, ig, ib)| (r, ws[iw], gs[ig], lbs[ib], iw > 0 && iw < nw)).collect();
    if relaxing {
        // and the constant-offset fit, with any beta (d = 0 there): so the relaxing fit is never
        // worse than the constant one, the model it contains
        if let Some(c) = fit_damped_with(t, d, t0, omega0, Offset::Constant) {
            starts.push((f64::INFINITY, 2.0 * std::f64::consts::PI / c.period, c.decay, 0.5 * (lb_lo + lb_hi), true));
        }
    }
    let (dw0, dg0, db0) =
        ((w_hi - w_lo) / nw as f64, (g_hi - g_lo) / ng as f64, if nb == 0 { 0.0 } else { (lb_hi - lb_lo) / nb as f64 });
    let mut best = (f64::INFINITY, omega0, 0.0, 0.0, false);
    for &(r0, w_s, g_s, lb_s, inside) in &starts {
        let b = if relaxing {
            // a simplex search from the grid point (three nonlinear parameters, the linear ones
            // solved at each point); beta kept inside the first grid's range
            let f = |x: [f64; 3]| {
                if x[1] < 0.0 || x[2] < lb_lo || x[2] > lb_hi {
                    f64::INFINITY
                } else {
                    scan(&[x[0]], &[x[1]], &[x[2]])[0]
                }
            };
            let (x, r) = nelder_mead(f, [w_s, g_s, lb_s], [0.5 * dw0, 0.5 * dg0, 0.5 * db0]);
            (r, x[0], x[1], x[2])
        } else {
            // refine: a finer grid over two cells either side of the best point, twice
            let mut b = (r0, w_s, g_s, lb_s);
            let (mut dw, mut dg) = (dw0, dg0);
            for _ in 0..2 {
                let ws = axis(b.1 - 2.0 * dw, b.1 + 2.0 * dw, nw);
                let gs = axis((b.2 - 2.0 * dg).max(0.0), b.2 + 2.0 * dg, ng);
                let r = scan(&ws, &gs, &lbs);
                for (k, &rk) in r.iter().enumerate() {
                    if rk < b.0 {
                        b = (rk, ws[k / gs.len()], gs[k % gs.len()], lbs[0]);
                    }
                }
                (dw, dg) = ((ws[nw] - ws[0]) / nw as f64, (gs[ng] - gs[0]) / ng as f64);
            }
            b
        };
        if b.0 < best.0 {
            // a start on the edge of the first grid's omega range is no oscillation
            best = (b.0, b.1, b.2, b.3, inside);
        }
    }
    let (r, w, g, lb, inside) = best;
    if !(inside && w > 0.41 * omega0 && w < 2.49 * omega0 && r.is_finite()) {
        return None;
    }
    let beta = if relaxing { omega0 * lb.exp() } else { 0.0 };
    // the amplitudes at the optimum (the scan keeps only residuals)
    let (amplitudes, _) = least_squares(&pts, n, |k| {
        let (t, e) = (pts[k].0, (-g * (pts[k].0 - t0)).exp());
        [e * (w * t).cos(), e * (w * t).sin(), 1.0, (-beta * (t - t0)).exp()]
    })?;
    Some(DampedFit {
        period: 2.0 * std::f64::consts::PI / w,
        decay: g,
        relax_rate: beta,
        rms: (r / pts.len() as f64).sqrt(),
        t0,
        amplitudes,
    })
}

/// Minimise `f` over three parameters by the Nelder-Mead simplex method from `x0` with initial
/// steps `step`, until the simplex's values agree to 1e-12 relative or after 600 evaluations:
/// (argmin, minimum).
fn nelder_mead(f: impl Fn([f64; 3]) -> f64, x0: [f64; 3], step: [f64; 3]) -> ([f64; 3], f64) {
    let mut simplex: Vec<([f64; 3], f64)> = (0..4)
        .map(|k| {
            let mut x = x0;
            if k > 0 {
                x[k - 1] += step[k - 1];
            }
            (x, f(x))
        })
        .collect();
    let mut evals = 4;
    let lerp = |a: [f64; 3], b: [f64; 3], t: f64| {
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]
    };
    while evals < 600 {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (lo, hi) = (simplex[0].1, simplex[3].1);
        if hi.is_finite() && hi - lo <= 1e-12 * lo.abs() {
            break;
        }
        let c = (0..3).fold([0.0; 3], |c, k| lerp(c, simplex[k].0, 1.0 / (k as f64 + 1.0)));
        let worst = simplex[3];
        let xr = lerp(worst.0, c, 2.0);
        let fr = f(xr);
        evals += 1;
        if fr < simplex[0].1 {
            let xe = lerp(worst.0, c, 3.0);
            let fe = f(xe);
            evals += 1;
            simplex[3] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[2].1 {
            simplex[3] = (xr, fr);
        } else {
            let xc = if fr < worst.1 { lerp(worst.0, c, 1.5) } else { lerp(worst.0, c, 0.5) };
            let fc = f(xc);
            evals += 1;
            if fc < worst.1.min(fr) {
                simplex[3] = (xc, fc);
            } else {
                let best = simplex[0].0;
                for v in simplex.iter_mut().skip(1) {
                    v.0 = lerp(best, v.0, 0.5);
                    v.1 = f(v.0);
                }
                evals += 3;
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex[0]
}

/// Linear least squares of the samples `pts` (t, y) on the first `n` of the columns `col(k)` at
/// sample k, by the normal equations: (coefficients, sum of squared residuals), None when
/// singular.
pub(super) fn least_squares(pts: &[(f64, f64)], n: usize, col: impl Fn(usize) -> [f64; 4]) -> Option<([f64; 4], f64)> {
    let mut m = [[0.0f64; 4]; 4];
    let mut v = [0.0f64; 4];
    for (k, &(_, y)) in pts.iter().enumerate() {
        let f = col(k);
        for i in 0..n {
            v[i] += f[i] * y;
            for j in 0..n {
                m[i][j] += f[i] * f[j];
            }
        }
    }
    let x = solve_small(m, v, n)?;
    let r = pts
        .iter()
        .enumerate()
        .map(|(k, &(_, y))| {
            let f = col(k);
            let r = y - (0..n).map(|i| x[i] * f[i]).sum::<f64>();
            r * r
        })
        .sum();
    Some((x, r))
}

/// Solve the leading `n` x `n` block (n <= 4) of a symmetric system by Gaussian elimination
/// with partial pivoting; None when singular.
fn solve_small(mut m: [[f64; 4]; 4], mut v: [f64; 4], n: usize) -> Option<[f64; 4]> {
    for k in 0..n {
        let p = (k..n).max_by(|&a, &b| m[a][k].abs().total_cmp(&m[b][k].abs()))?;
        if !(m[p][k].abs() > 1e-300) {
            return None;
        }
        m.swap(k, p);
        v.swap(k, p);
        for i in k + 1..n {
            let f = m[i][k] / m[k][k];
            for j in k..n {
                m[i][j] -= f * m[k][j];
            }
            v[i] -= f * v[k];
        }
    }
    let mut x = [0.0; 4];
    for k in (0..n).rev() {
        x[k] = (v[k] - (k + 1..n).map(|j| m[k][j] * x[j]).sum::<f64>()) / m[k][k];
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
    /// Ca and Ca^2/We of the run (before any --set override of the viscosities or u0).
    pub numbers: Numbers,
    pub resolution: u32,
    pub particles: u64,
    pub periods_run: f64,
    pub period_sph: f64,
    /// Radius of the drop as built ([`drop_radius`]) (m), whose periods are the references.
    pub drop_radius: f64,
    pub period_lamb: f64,
    /// (T_sph - T_lamb) / T_lamb.
    pub rel_error: f64,
    /// Period of the viscous mode-2 normal mode ([`viscous_mode`]) (s).
    pub period_viscous: f64,
    /// (T_sph - T_viscous) / T_viscous by the damped-sine fit (constant offset) from a quarter
    /// Lamb period on: the validation's verdict up to session 28, reported beside
    /// [`DropletResult::rel_error_linear`].
    pub rel_error_viscous: f64,
    /// Period error against the viscous mode of the linear drop fitted to the whole history
    /// ([`linear_clock`], [`linear_drop::fit_drop`]): D(t) ~ A D_lin[m mu](t / s) + c, the
    /// linearised initial-value solution of the same start with the viscosity m mu and time
    /// scale s, whose normal mode has the period s T_visc(m mu). The start's aperiodic part is
    /// modelled rather than skipped, and period and damping are fitted separately. What the
    /// validation bounds. NaN where no fit is found.
    pub rel_error_linear: f64,
    /// Range of that error over the fit starts [`LINEAR_FIT_STARTS`] (NaN unless all three fit):
    /// its error estimate; a pass needs it under the bound too.
    pub window_spread_linear: f64,
    /// The fit's time scale s, viscosity factor m and amplitude A. A is relative to the fitted
    /// drop's linear history, D_lin[m mu](t / s), and so holds a factor s besides the start's
    /// amplitude: near 1 when the SPH drop swings as far as that drop.
    pub time_scale: f64,
    pub viscosity_factor: f64,
    pub amplitude_linear: f64,
    /// Decay rate of the fitted drop's normal mode (1/s).
    pub decay_linear: f64,
    /// RMS of D_sph(t) - D_lin(t) with no fit, over the reference's largest |D|: how far the
    /// recorded history lies from linear theory's for the scene's own numbers.
    pub history_error: f64,
    /// Range of the fitted period over the fit starts [`FIT_START`] and [`FIT_STARTS_SPREAD`]
    /// (max - min) / T_viscous: an error estimate of the period itself. A strongly damped mode
    /// (this case's amplitude falls to 15% in a period) leaves few cycles above the particle
    /// noise, and a spread above the bound makes the error figure inconclusive.
    pub window_spread: f64,
    /// RMS residual of the period fit (units of the deformation).
    pub fit_rms: f64,
    /// The same fit with a relaxing offset ([`Offset::Relaxing`]), reported beside the
    /// validation's (which judges by the constant-offset fit): period (s), error against the
    /// viscous mode, spread over the fit starts (over T_visc), relaxation rate (1/s) and RMS
    /// residual; NaN where no oscillation fits.
    pub period_relaxing: f64,
    pub rel_error_viscous_relaxing: f64,
    pub window_spread_relaxing: f64,
    pub relax_rate: f64,
    pub fit_rms_relaxing: f64,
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
    /// The linear reference at the history's times (empty where the scene has none).
    #[serde(skip)]
    pub reference: Vec<f64>,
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
    run_numbers(sigma, resolution, periods, &Numbers::default(), &[], opts, keep_snapshots, None)
}

/// [`run`] at other dimensionless numbers ([`scene_with`]), with extra `key=value` scene
/// overrides applied after the sweep's own. With `history_file`, the deformation history so
/// far is rewritten there (the format of [`write_outputs`]' droplet_history_sigma*.csv, which
/// [`read_history`] and `--refit` read) at every output time, so a run that is stopped or
/// fails leaves what it had measured.
#[allow(clippy::too_many_arguments)]
pub fn run_numbers(
    sigma: f64,
    resolution: u32,
    periods: f64,
    numbers: &Numbers,
    sets: &[String],
    opts: &RunOptions,
    keep_snapshots: bool,
    history_file: Option<&Path>,
) -> Result<DropletResult> {
    let sc = scene_with(sigma, resolution, periods, numbers)?.with_overrides(sets)?;
    let radius = drop_radius(&sc)?;
    let (t_lamb, t_visc, visc_decay) = reference_modes(&sc, radius, sigma)?;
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
        if let Some(f) = history_file {
            output::write_atomic(f, history_csv(&history, t_lamb).as_bytes())?;
        }
        if keep_snapshots && next_snap <= 4 && d.t >= next_snap as f64 * 0.25 * t_lamb - 1e-9 {
            snaps.push(s);
            next_snap += 1;
        }
        Ok(())
    })?;
    let t: Vec<f64> = history.iter().map(|h| h.t).collect();
    let dd: Vec<f64> = history.iter().map(|h| h.deformation).collect();
    let [constant, relaxing] = refit(&t, &dd, t_lamb, t_visc);
    let Some(fit) = constant.fit else {
        bail!("droplet sigma = {sigma}: no damped oscillation fits the deformation over {periods} periods");
    };
    let relaxed = relaxing.fit;
    let (period, decay) = (fit.period, fit.decay);
    let t_last = t.last().copied().unwrap_or(0.0);
    let reference = reference_history(&sc, radius, sigma, t_last)?;
    let clock = match reference_drop(&sc, radius, sigma) {
        Some(drop) => linear_clock(&t, &dd, t_lamb, t_visc, &drop, reference.as_ref())?,
        None => LinearClock::none(),
    };
    let reference = reference.map_or(Vec::new(), |h| t.iter().map(|&t| h.eval(t)).collect());
    let last = &res.last;
    let sh = shape(last, 1);
    let (gas_in, drop_out) = mixing(last, &sh, 1, 1.5 * dr);
    Ok(DropletResult {
        sigma,
        numbers: *numbers,
        resolution,
        particles: res.summary.particles,
        periods_run: periods,
        period_sph: period,
        drop_radius: radius,
        period_lamb: t_lamb,
        rel_error: (period - t_lamb) / t_lamb,
        period_viscous: t_visc,
        rel_error_viscous: (period - t_visc) / t_visc,
        window_spread: constant.window_spread,
        rel_error_linear: clock.rel_error[0],
        window_spread_linear: clock.window_spread,
        time_scale: clock.fit.map_or(f64::NAN, |f| f.clock.scale),
        viscosity_factor: clock.fit.map_or(f64::NAN, |f| f.viscosity_factor),
        amplitude_linear: clock.fit.map_or(f64::NAN, |f| f.clock.amplitude),
        decay_linear: clock.fit.map_or(f64::NAN, |f| f.decay),
        history_error: clock.history_error,
        fit_rms: fit.rms,
        period_relaxing: relaxed.map_or(f64::NAN, |f| f.period),
        rel_error_viscous_relaxing: relaxing.rel_error_viscous[0],
        window_spread_relaxing: relaxing.window_spread,
        relax_rate: relaxed.map_or(f64::NAN, |f| f.relax_rate),
        fit_rms_relaxing: relaxed.map_or(f64::NAN, |f| f.rms),
        decay_rate: decay,
        decay_rate_viscous: visc_decay,
        gas_inside_drop: gas_in,
        drop_particles_outside: drop_out,
        drop_particles_start: drop_start,
        drop_particles_end: last.phase.iter().filter(|&&p| p == 1).count(),
        wall_seconds: res.summary.wall_seconds,
        steps: res.summary.steps,
        history,
        reference,
        snapshots: snaps,
    })
}

/// Fit starts of [`refit`] (in Lamb periods): the validation's, its spread's and one more.
pub const REFIT_STARTS: [f64; 4] = [FIT_START, FIT_STARTS_SPREAD[0], FIT_STARTS_SPREAD[1], 1.0];

/// One offset model's refit of a recorded history ([`refit`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Refit {
    pub offset: Offset,
    /// (T_fit - T_visc) / T_visc from each of [`REFIT_STARTS`] (NaN where no oscillation fits).
    pub rel_error_viscous: [f64; 4],
    /// Range of the periods fitted from the first three starts (those that fit) over T_visc:
    /// the validation's `window_spread`; NaN when the first does not fit.
    pub window_spread: f64,
    /// The fit from the first start, 0.25 T_Lamb (None where no oscillation fits).
    pub fit: Option<DampedFit>,
}

/// Read a deformation history written by [`write_outputs`] (droplet_history_sigma*.csv:
/// t, t_over_T_lamb, deformation): the samples (t, D) and the T_Lamb the run used.
pub fn read_history(text: &str) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    if header.trim() != "t,t_over_T_lamb,deformation" {
        bail!("not a droplet history (header `{header}`, expected `t,t_over_T_lamb,deformation`)");
    }
    let (mut t, mut d, mut t_lamb) = (Vec::new(), Vec::new(), f64::NAN);
    for (k, l) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let c: Vec<f64> = l
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("history line {}: `{l}` is not three numbers", k + 2))?;
        if c.len() != 3 || !c.iter().all(|x| x.is_finite()) {
            bail!("history line {}: `{l}` is not three finite numbers", k + 2);
        }
        if c[1] > 0.0 && t_lamb.is_nan() {
            t_lamb = c[0] / c[1];
        }
        t.push(c[0]);
        d.push(c[2]);
    }
    if t.windows(2).any(|w| !(w[1] > w[0])) {
        bail!("history times do not increase");
    }
    if !(t_lamb > 0.0) {
        bail!("history has no sample after t = 0 to read T_Lamb from");
    }
    Ok((t, d, t_lamb))
}

/// Refit a recorded deformation history with both offset models from each of [`REFIT_STARTS`],
/// against the viscous period `t_visc` (s), with Lamb's `t_lamb` (s) setting the fit's time
/// scale and starts: the estimator of the validation applied after the fact, so that a run's
/// history can be judged with the relaxing offset without rerunning it.
pub fn refit(t: &[f64], d: &[f64], t_lamb: f64, t_visc: f64) -> [Refit; 2] {
    let w0 = 2.0 * std::f64::consts::PI / t_lamb;
    [Offset::Constant, Offset::Relaxing].map(|offset| {
        let fits = REFIT_STARTS.map(|s| fit_damped_with(t, d, s * t_lamb, w0, offset));
        let err = fits.map(|f| f.map_or(f64::NAN, |f| (f.period - t_visc) / t_visc));
        let spread =
            if fits[0].is_some() { range(err[..3].iter().copied().filter(|e| e.is_finite())) } else { f64::NAN };
        Refit { offset, rel_error_viscous: err, window_spread: spread, fit: fits[0] }
    })
}

/// max - min of `values` (-inf for none): the spread of fitted periods over fit starts.
fn range(values: impl Iterator<Item = f64> + Clone) -> f64 {
    values.clone().fold(f64::NEG_INFINITY, f64::max) - values.fold(f64::INFINITY, f64::min)
}

/// The references of a droplet scene `sc` at surface tension `sigma` for its drop as built, of
/// radius `r` ([`drop_radius`]): Lamb's period, the viscous mode's period (s) and its decay rate
/// (1/s).
pub fn reference_modes(sc: &Scene, r: f64, sigma: f64) -> Result<(f64, f64, f64)> {
    let t_lamb = lamb_period(r, sc.phases[1].density, sc.phases[0].density, sigma);
    let (t_visc, decay) = viscous_mode(r, sc.phases[1].density, sc.phases[1].viscosity, sigma)
        .ok_or_else(|| anyhow::anyhow!("droplet sigma = {sigma}: the viscous mode-2 root was not found"))?;
    Ok((t_lamb, t_visc, decay))
}

/// The linear drop ([`super::linear_drop`]) of a droplet scene at surface tension `sigma`: its
/// drop phase as built (radius `radius`, [`drop_radius`]) and eq. 18 start; None when the scene
/// does not start from eq. 18 (a drop at rest has no history to compare).
pub fn reference_drop(sc: &Scene, radius: f64, sigma: f64) -> Option<linear_drop::LinearDrop> {
    let iv = &sc.initial_velocity;
    (iv.kind == "drop_mode2").then(|| linear_drop::LinearDrop {
        radius,
        density: sc.phases[1].density,
        viscosity: sc.phases[1].viscosity,
        sigma,
        u0: iv.amplitude,
        r0: iv.r0,
    })
}

/// The radius (m) of the drop the scene builds: that of the circle with the drop phase's area,
/// n dr^2 for its n lattice particles (each starts with the volume dr^2, and the phase keeps its
/// particles and mass). The references are that drop's. The lattice disk of the nominal radius
/// R = 0.1875 L holds from 2.7% less area than pi R^2 (40 across) to 1.3% more (80 across), which
/// moves Lamb's period, proportional to R^1.5, by up to 2% (docs/validation.md). It builds the
/// scene's particles, so a caller computes it once and hands it to the `reference_*` functions.
pub fn drop_radius(sc: &Scene) -> Result<f64> {
    if sc.dim != 2 || sc.phases.len() < 2 {
        bail!(
            "the droplet references need a 2D scene with a drop phase (phase 1), not {}D with {} phase(s)",
            sc.dim,
            sc.phases.len()
        );
    }
    let n = crate::setup::particles(sc)?.phase.iter().filter(|&&p| p == 1).count();
    if n == 0 {
        bail!(
            "the droplet scene builds no drop particle (phase 1): its drop is thinner than one spacing dr = {}",
            sc.spacing()
        );
    }
    Ok(sc.spacing() * (n as f64 / std::f64::consts::PI).sqrt())
}

/// Linear theory's history for a droplet scene ([`reference_drop`], drop radius `radius`) to
/// `t_end` (s) over the slowest clock the fits search; None without an eq. 18 start.
pub fn reference_history(sc: &Scene, radius: f64, sigma: f64, t_end: f64) -> Result<Option<linear_drop::History>> {
    match reference_drop(sc, radius, sigma) {
        Some(d) if t_end > 0.0 => d.history(linear_drop::reference_span(t_end)).map(Some),
        _ => Ok(None),
    }
}

/// The linear-drop fit of a history ([`linear_clock`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearClock {
    /// (T_fit - T_visc) / T_visc from each of [`LINEAR_FIT_STARTS`] (NaN where none fits), T_fit
    /// the fitted drop's normal-mode period.
    pub rel_error: [f64; 3],
    /// Range of those (NaN unless all three fit).
    pub window_spread: f64,
    /// The fit from t = 0.
    pub fit: Option<linear_drop::DropFit>,
    /// RMS of D - D_lin with no fit, over max |D_lin| (see [`DropletResult::history_error`]).
    pub history_error: f64,
}

impl LinearClock {
    fn none() -> LinearClock {
        LinearClock { rel_error: [f64::NAN; 3], window_spread: f64::NAN, fit: None, history_error: f64::NAN }
    }

    /// One row of droplet_refit_linear.csv ([`LinearClock::COLUMNS`]; NaN where no fit).
    pub fn row(&self) -> [f64; 11] {
        let f = |g: fn(&linear_drop::DropFit) -> f64| self.fit.as_ref().map_or(f64::NAN, g);
        [
            self.rel_error[0],
            self.rel_error[1],
            self.rel_error[2],
            self.window_spread,
            f(|f| f.clock.scale),
            f(|f| f.viscosity_factor),
            f(|f| f.clock.amplitude),
            f(|f| f.clock.offset),
            f(|f| f.clock.rms),
            f(|f| f.decay),
            self.history_error,
        ]
    }

    /// The names of [`LinearClock::row`]'s entries.
    pub const COLUMNS: [&'static str; 11] = [
        "err_0",
        "err_025",
        "err_05",
        "spread",
        "time_scale",
        "viscosity_factor",
        "amplitude",
        "offset",
        "rms",
        "decay",
        "history_error",
    ];
}

/// Fit the linear drop of `drop`'s start to the history (`t`, `d`) from each of
/// [`LINEAR_FIT_STARTS`] (in units of `t_lamb`) and compare its period with `t_visc`; `reference`
/// (the scene's own linear history, if computed) gives [`LinearClock::history_error`].
pub fn linear_clock(
    t: &[f64],
    d: &[f64],
    t_lamb: f64,
    t_visc: f64,
    drop: &linear_drop::LinearDrop,
    reference: Option<&linear_drop::History>,
) -> Result<LinearClock> {
    let t_end = t.last().copied().unwrap_or(0.0);
    let starts = LINEAR_FIT_STARTS.map(|s| s * t_lamb);
    let fits = linear_drop::fit_drop_from(t, d, &starts, drop, t_end)?;
    let rel_error: [f64; 3] = std::array::from_fn(|i| fits[i].map_or(f64::NAN, |f| f.period / t_visc - 1.0));
    let window_spread =
        if rel_error.iter().all(|e| e.is_finite()) { range(rel_error.iter().copied()) } else { f64::NAN };
    let history_error = reference.map_or(f64::NAN, |h| {
        let sq: Vec<f64> = t.iter().zip(d).map(|(&t, &d)| (d - h.eval(t)).powi(2)).collect();
        if sq.iter().all(|x| x.is_finite()) && !sq.is_empty() && h.peak() > 0.0 {
            (sq.iter().sum::<f64>() / sq.len() as f64).sqrt() / h.peak()
        } else {
            f64::NAN
        }
    });
    Ok(LinearClock { rel_error, window_spread, fit: fits[0], history_error })
}

/// A deformation history as droplet_history_sigma*.csv holds it: t, t/T_Lamb, deformation.
fn history_csv(history: &[Shape], t_lamb: f64) -> String {
    let rows: Vec<Vec<f64>> = history.iter().map(|h| vec![h.t, h.t / t_lamb, h.deformation]).collect();
    csv::table(&["t", "t_over_T_lamb", "deformation"], &rows)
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
                r.fit_rms,
                r.period_relaxing,
                r.rel_error_viscous_relaxing,
                r.window_spread_relaxing,
                r.relax_rate,
                r.fit_rms_relaxing,
                r.rel_error_linear,
                r.window_spread_linear,
                r.time_scale,
                r.viscosity_factor,
                r.amplitude_linear,
                r.decay_linear,
                r.history_error,
                r.drop_radius,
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
                "fit_rms",
                "period_relaxing",
                "rel_error_viscous_relaxing",
                "window_spread_relaxing",
                "relax_rate",
                "fit_rms_relaxing",
                "rel_error_linear",
                "window_spread_linear",
                "time_scale",
                "viscosity_factor",
                "amplitude_linear",
                "decay_linear",
                "history_error",
                "drop_radius",
            ],
            &rows,
        )
        .as_bytes(),
    )?;
    output::write_atomic(&dir.join("droplet_sweep.json"), serde_json::to_string_pretty(results)?.as_bytes())?;
    // the curves of the drop as built (the runs of a sweep share its lattice), its viscosity
    // from the case's Oh^2 at the nominal radius as the scene sets it
    let r0 = results.first().map_or(R_OVER_L, |r| r.drop_radius);
    let oh2 = results.first().map_or(CA2_OVER_WE, |r| r.numbers.ca2_over_we);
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
                    label: format!("viscous normal mode (Oh^2 = {oh2})"),
                    points: (0..=60)
                        .map(|k| 0.2 * 30f64.powf(k as f64 / 60.0))
                        .filter_map(|s| {
                            let mu = (oh2 * R_OVER_L * s).sqrt();
                            viscous_mode(r0, 1.0, mu, s).map(|(t, _)| (s, t))
                        })
                        .collect(),
                    style: plots::Style::Line,
                },
                plots::Series {
                    label: "sphgpu: the fitted linear drop's period".into(),
                    points: results
                        .iter()
                        .filter(|r| r.rel_error_linear.is_finite())
                        .map(|r| (r.sigma, (1.0 + r.rel_error_linear) * r.period_viscous))
                        .collect(),
                    style: plots::Style::Points,
                },
                plots::Series {
                    label: "sphgpu: damped-sine fit".into(),
                    points: results.iter().map(|r| (r.sigma, r.period_sph)).collect(),
                    style: plots::Style::Points,
                },
            ]
            .into_iter()
            .filter(|s| !s.points.is_empty())
            .collect(),
            ..Default::default()
        },
    )?;
    let mut series: Vec<plots::Series> = results
        .iter()
        .map(|r| plots::Series {
            label: format!("sigma = {}", r.sigma),
            points: r.history.iter().map(|h| (h.t / r.period_lamb, h.deformation)).collect(),
            style: plots::Style::Line,
        })
        .collect();
    // one reference curve: every sigma of a sweep is the same flow in other units
    if let Some(r) = results.iter().find(|r| !r.reference.is_empty()) {
        series.push(plots::Series {
            label: "linear theory (same start)".into(),
            points: r.history.iter().zip(&r.reference).map(|(h, d)| (h.t / r.period_lamb, *d)).collect(),
            style: plots::Style::Dashed,
        });
    }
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
        output::write_atomic(
            &dir.join(format!("droplet_history_sigma{}.csv", r.sigma)),
            history_csv(&r.history, r.period_lamb).as_bytes(),
        )?;
        if !r.reference.is_empty() {
            // the same format, so `--refit` reads it too (and finds s = 1)
            let lin: Vec<Shape> =
                r.history.iter().zip(&r.reference).map(|(h, d)| Shape { deformation: *d, ..*h }).collect();
            output::write_atomic(
                &dir.join(format!("droplet_reference_sigma{}.csv", r.sigma)),
                history_csv(&lin, r.period_lamb).as_bytes(),
            )?;
        }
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

    /// The built drop's radius is the circle of its lattice particles' area, counted here from
    /// the lattice points (i + 1/2, j + 1/2) dr inside R in integers: 172 of them at 40 across
    /// (R = 7.5 dr), 1576 at the paper's 120 (R = 22.5 dr), so R_eff / R = 0.98657 and 0.99545.
    #[test]
    fn the_built_drop_has_the_area_of_its_particles() {
        for (n, count, ratio) in [(40u32, 172usize, 0.98657), (80, 716, 1.00645), (120, 1576, 0.99545)] {
            let sc = scene(1.0, n, 1.0).unwrap();
            // (2i + 1 - n)^2 + (2j + 1 - n)^2 <= (2 R n)^2 with R n = 0.1875 n lattice spacings
            let r2 = (2.0 * R_OVER_L * n as f64).powi(2);
            let lattice = (0..n as i64)
                .flat_map(|i| (0..n as i64).map(move |j| (i, j)))
                .filter(|&(i, j)| (((2 * i + 1 - n as i64).pow(2) + (2 * j + 1 - n as i64).pow(2)) as f64) <= r2)
                .count();
            assert_eq!(lattice, count, "{n} across");
            let r = drop_radius(&sc).unwrap();
            let dr = 1.0 / n as f64;
            assert!((std::f64::consts::PI * r * r / (count as f64 * dr * dr) - 1.0).abs() < 1e-12);
            assert!((r / R_OVER_L - ratio).abs() < 1e-5, "{n} across: R_eff / R = {}", r / R_OVER_L);
            // the references are that drop's: Lamb's period scales with R^1.5
            let (t_lamb, _, _) = reference_modes(&sc, r, 1.0).unwrap();
            assert!((t_lamb / lamb_period(R_OVER_L, 1.0, 0.001, 1.0) - ratio.powf(1.5)).abs() < 1e-5);
        }
    }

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

    /// A damped sine riding on a relaxing offset (0.4 of the first amplitude, relaxing at
    /// 0.3 omega, this case's decay, lattice-like noise): the relaxing model recovers the period
    /// and the relaxation rate; the constant model, which cannot follow the offset, misses the
    /// period by more than the bound (so the signal tells the models apart).
    #[test]
    fn fit_of_a_damped_sine_on_a_relaxing_offset() {
        let t_true = 1.0794;
        let w = 2.0 * std::f64::consts::PI / t_true;
        let (gamma, beta) = (1.92 / t_true, 0.3 * w);
        let t: Vec<f64> = (0..=125).map(|k| k as f64 / 50.0).collect();
        let d: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, &t)| {
                (-gamma * t).exp() * (w * t).sin() + 0.4 * (-beta * t).exp() - 0.02
                    + 2e-3 * if k % 2 == 0 { -1.0 } else { 1.0 }
            })
            .collect();
        let w0 = 2.0 * std::f64::consts::PI;
        let f = fit_damped_with(&t, &d, 0.25, w0, Offset::Relaxing).unwrap();
        assert!((f.period / t_true - 1.0).abs() < 3e-3, "relaxing: period {}", f.period);
        assert!((f.decay / gamma - 1.0).abs() < 0.05, "relaxing: decay {} vs {gamma}", f.decay);
        assert!((f.relax_rate / beta - 1.0).abs() < 0.1, "relaxing: rate {} vs {beta}", f.relax_rate);
        assert!(f.rms < 2.5e-3, "relaxing: rms {}", f.rms);
        // the returned amplitudes reproduce the fit's residual
        let pts: Vec<(f64, f64)> = t.iter().zip(&d).filter(|(t, _)| **t >= 0.25).map(|(t, d)| (*t, *d)).collect();
        let rms = (pts.iter().map(|&(t, y)| (y - f.eval(t)).powi(2)).sum::<f64>() / pts.len() as f64).sqrt();
        assert!((rms / f.rms - 1.0).abs() < 1e-6, "eval rms {rms} vs {}", f.rms);
        let c = fit_damped_with(&t, &d, 0.25, w0, Offset::Constant).unwrap();
        assert!((c.period / t_true - 1.0).abs() > 0.03, "constant: period {}", c.period);
        assert!(c.rms > 3.0 * f.rms, "constant: rms {} vs {}", c.rms, f.rms);
    }

    /// The relaxing-offset fit against an independent one: scipy's least_squares from 84
    /// starting points (scripts/droplet/refit_offset.py, model "relax") on the four recorded CPU
    /// histories of the better-conditioned drop (40-100 across), fitted from 0.25, 0.5 and 0.75
    /// T_Lamb. Four of those twelve fits are left out: there the script's free beta came out
    /// negative (-17 to -44 1/s, a growing term on the run's last samples), which this fit
    /// excludes (beta stays in 0.02-3 omega0), and it finds a different minimum. The constant
    /// model is checked against the script's "const" rows, the validation's own periods.
    #[test]
    fn relaxing_fit_repeats_the_scipy_refit_of_the_recorded_histories() {
        let (t_lamb, t_visc) = (0.20836424, 0.21083968);
        let refit = include_str!("../../docs/results/droplet-conditioning-interface-refit-cpu.csv");
        let reference = |run: &str, model: &str, col: usize| -> f64 {
            let row = refit.lines().find(|l| l.starts_with(&format!("{run},{model},"))).unwrap();
            row.split(',').nth(col).unwrap().parse().unwrap()
        };
        for (n, text) in [
            ("40", include_str!("../../docs/results/droplet-conditioning-interface-history-40-cpu.csv")),
            ("60", include_str!("../../docs/results/droplet-conditioning-interface-history-60-cpu.csv")),
            ("80", include_str!("../../docs/results/droplet-conditioning-interface-history-80-cpu.csv")),
            ("100", include_str!("../../docs/results/droplet-conditioning-interface-history-100-cpu.csv")),
        ] {
            let (t, d, _) = read_history(text).unwrap();
            let w0 = 2.0 * std::f64::consts::PI / t_lamb;
            for (k, start) in [(2, 0.25), (3, 0.5), (4, 0.75)] {
                for (model, offset) in [("relax", Offset::Relaxing), ("const", Offset::Constant)] {
                    // the fits where the script's beta came out negative
                    if model == "relax" && matches!((n, k), ("80", 3) | ("40" | "60" | "80", 4)) {
                        continue;
                    }
                    let f = fit_damped_with(&t, &d, start * t_lamb, w0, offset).unwrap();
                    let (err, want) = (f.period / t_visc - 1.0, reference(n, model, k));
                    assert!(
                        (err - want).abs() < 5e-4,
                        "{n} across, {model} from {start} T: {err:+.5} vs scipy {want:+.5}"
                    );
                }
            }
            let f = fit_damped_with(&t, &d, 0.25 * t_lamb, w0, Offset::Relaxing).unwrap();
            let rms = reference(n, "relax", 8);
            assert!((f.rms / rms - 1.0).abs() < 1e-3, "{n} across: rms {} vs scipy {rms}", f.rms);
        }
    }

    /// The better-conditioned case as numbers (Ca x 3/4, Ca^2/We / 16) is the case the recorded
    /// runs set by hand (u0 = 1.92022737, mu_D = 0.02538762, mu_G = 0.0002538762 at sigma = 1),
    /// and both scale with sqrt(sigma) as those runs' sweep scaled them.
    #[test]
    fn conditioned_numbers_give_the_hand_set_case() {
        let n = Numbers { capillary: 0.75 * CA, ca2_over_we: CA2_OVER_WE / 16.0 };
        for sigma in [1.0, 4.0] {
            let sc = scene_with(sigma, 40, 1.0, &n).unwrap();
            let k = f64::sqrt(sigma);
            // to the eight digits the runs gave them with
            let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-7;
            assert!(close(sc.initial_velocity.amplitude, 1.92022737 * k), "u0 {}", sc.initial_velocity.amplitude);
            assert!(close(sc.phases[1].viscosity, 0.02538762 * k), "mu_D {}", sc.phases[1].viscosity);
            assert!(close(sc.phases[0].viscosity, 0.0002538762 * k), "mu_G {}", sc.phases[0].viscosity);
        }
        assert!(Numbers { capillary: 0.0, ca2_over_we: 0.055 }.check().is_err());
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
