//! The droplet's reference history: the linearised initial-value problem of a viscous 2D drop
//! started by the paper's eq. 18 field, solved to plotting accuracy.
//!
//! Why: the viscous normal mode ([`super::droplet::viscous_mode`]) gives a period and a decay
//! rate, but the eq. 18 field is not that mode (its vorticity sits at r0 = R/4, deep inside the
//! drop), so the deformation D(t) it starts also holds the aperiodic, vortical part of the
//! response. This module computes the whole D(t) of linear theory for the scene's own numbers,
//! so that the SPH history can be compared with it sample by sample and its clock measured
//! against it ([`fit_time_scale`]), with no model of the signal's shape to choose.
//!
//! The model: a drop of radius R, density rho, viscosity mu and surface tension sigma, the outer
//! fluid left out (the gas's 1/1000 density and 1/100 viscosity lengthen the normal mode's
//! period by 0.3%: docs/validation.md), linearised about rest. The eq. 18 field is pure mode 2,
//! psi = f(r, t) sin 2 theta with u_r = (1/r) d psi/d theta and u_theta = -d psi/dr, and it stays
//! so. With g = L f, L = d^2/dr^2 + (1/r) d/dr - 4/r^2 (minus the vorticity's amplitude):
//! - in the drop, dg/dt = nu L g (the vorticity diffuses);
//! - at r = 0, f = g = 0 (regularity);
//! - at r = R, no tangential stress: f'' - f'/R + 4 f/R^2 = 0, i.e. g = 2 f'/R - 8 f/R^2;
//! - at r = R, the normal stress balances the capillary pressure of the surface
//!   r = R + eta cos 2 theta: p - 2 mu du_r/dr = 3 sigma eta / R^2, with the pressure from the
//!   theta momentum equation, p = (R/2)(mu g' - rho df'/dt) (the cos 2 theta amplitudes);
//! - the surface moves with the fluid: d eta/dt = 2 f(R)/R.
//!
//! The deformation of the validation is D = 2 eta / R to first order. Inviscid, this is Lamb's
//! omega^2 = 6 sigma / (rho R^3); viscous, its oscillating root is the normal mode of
//! `viscous_mode` (a unit test checks both).
//!
//! Numerics: second-order central differences on a uniform radial grid (one-sided at r = R),
//! (f, g) at every node plus eta, a differential-algebraic system M dx/dt = K x integrated by
//! BDF2 (L-stable: the eq. 18 field does not meet the stress-free condition, and the first steps
//! absorb that) started by backward-Euler substeps. At [`RADIAL_NODES`] and [`STEPS_PER_LAMB`]
//! the history is converged to about 1e-4 of its peak (unit test).

use anyhow::{bail, Result};

/// Radial grid intervals over the drop's radius.
pub const RADIAL_NODES: usize = 200;
/// Time steps per Lamb period.
pub const STEPS_PER_LAMB: usize = 800;

/// The drop and its start: eq. 18's field psi = u0 r^2 e^(-r/r0) / (2 r0) sin 2 theta.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearDrop {
    /// Radius R (m).
    pub radius: f64,
    /// Density rho (kg/m^3).
    pub density: f64,
    /// Dynamic viscosity mu (Pa s).
    pub viscosity: f64,
    /// Surface tension sigma (N/m).
    pub sigma: f64,
    /// Amplitude u0 (m/s) and decay length r0 (m) of eq. 18.
    pub u0: f64,
    pub r0: f64,
}

/// A reference history: D at t_k = k dt, k = 0, 1, ...
#[derive(Clone, Debug, PartialEq)]
pub struct History {
    pub dt: f64,
    pub d: Vec<f64>,
}

impl History {
    /// D at time `t` (s), linearly interpolated; NaN outside the computed span.
    pub fn eval(&self, t: f64) -> f64 {
        let x = t / self.dt;
        if !(x >= 0.0) || x > (self.d.len() - 1) as f64 {
            return f64::NAN;
        }
        let k = (x.floor() as usize).min(self.d.len() - 2);
        let w = x - k as f64;
        self.d[k] * (1.0 - w) + self.d[k + 1] * w
    }
    /// The end of the computed span (s).
    pub fn t_end(&self) -> f64 {
        self.dt * (self.d.len() - 1) as f64
    }
    /// The largest |D|.
    pub fn peak(&self) -> f64 {
        self.d.iter().fold(0.0, |a: f64, b| a.max(b.abs()))
    }
}

impl LinearDrop {
    /// Lamb's inviscid mode-2 period of this drop (s), rho the drop's alone.
    pub fn lamb_period(&self) -> f64 {
        2.0 * std::f64::consts::PI * (self.density * self.radius.powi(3) / (6.0 * self.sigma)).sqrt()
    }

    fn check(&self) -> Result<()> {
        let positive = [self.radius, self.density, self.sigma, self.r0].iter().all(|x| *x > 0.0 && x.is_finite());
        let ok = positive && self.viscosity >= 0.0 && self.viscosity.is_finite() && self.u0.is_finite();
        if !ok {
            bail!(
                "linearised drop: radius, density, surface tension and r0 must be positive and the viscosity \
                 non-negative (got {self:?})"
            );
        }
        Ok(())
    }

    /// D(t) = 2 eta / R from t = 0 to at least `t_end` (s), at [`RADIAL_NODES`] and
    /// [`STEPS_PER_LAMB`].
    pub fn history(&self, t_end: f64) -> Result<History> {
        self.history_at(t_end, RADIAL_NODES, STEPS_PER_LAMB)
    }

    /// [`LinearDrop::history`] on `n` radial intervals with `per_lamb` steps per Lamb period.
    pub fn history_at(&self, t_end: f64, n: usize, per_lamb: usize) -> Result<History> {
        self.check()?;
        if n < 8 || per_lamb < 8 {
            bail!("linearised drop: at least 8 radial intervals and 8 steps per Lamb period (got {n}, {per_lamb})");
        }
        if !(t_end > 0.0 && t_end.is_finite()) {
            bail!("linearised drop: end time {t_end} s must be positive");
        }
        let (r_big, rho, mu, sig) = (self.radius, self.density, self.viscosity, self.sigma);
        let nu = mu / rho;
        let h = r_big / n as f64;
        let nodes = n + 1;
        let size = 2 * nodes + 1;
        let (fi, gi, ei) = (|i: usize| i, |i: usize| nodes + i, 2 * nodes);
        let mut m = vec![0.0; size * size];
        let mut k = vec![0.0; size * size];
        let at = |a: &mut [f64], row: usize, col: usize, v: f64| a[row * size + col] += v;
        // L at interior node i, as (column offset from the base, weight)
        let lap = |i: usize| {
            let r = i as f64 * h;
            [
                (i + 1, 1.0 / (h * h) + 1.0 / (2.0 * h * r)),
                (i, -2.0 / (h * h) - 4.0 / (r * r)),
                (i - 1, 1.0 / (h * h) - 1.0 / (2.0 * h * r)),
            ]
        };
        // one-sided first derivative at r = R
        let d1 = [(n, 1.5 / h), (n - 1, -2.0 / h), (n - 2, 0.5 / h)];
        let mut row = 0;
        at(&mut k, row, fi(0), 1.0);
        row += 1;
        at(&mut k, row, gi(0), 1.0);
        row += 1;
        for i in 1..n {
            // 0 = g_i - (L f)_i
            at(&mut k, row, gi(i), 1.0);
            for (c, w) in lap(i) {
                at(&mut k, row, fi(c), -w);
            }
            row += 1;
            // dg_i/dt = nu (L g)_i
            at(&mut m, row, gi(i), 1.0);
            for (c, w) in lap(i) {
                at(&mut k, row, gi(c), nu * w);
            }
            row += 1;
        }
        // no tangential stress: g_N = 2 f'(R)/R - 8 f_N/R^2
        at(&mut k, row, gi(n), 1.0);
        for (c, w) in d1 {
            at(&mut k, row, fi(c), -2.0 * w / r_big);
        }
        at(&mut k, row, fi(n), 8.0 / (r_big * r_big));
        row += 1;
        // normal stress: (R/2)(mu g' - rho df'/dt) = 2 mu (2 f'/R - 2 f/R^2) + 3 sigma eta / R^2
        for (c, w) in d1 {
            at(&mut m, row, fi(c), rho * r_big / 2.0 * w);
            at(&mut k, row, gi(c), r_big / 2.0 * mu * w);
            at(&mut k, row, fi(c), -4.0 * mu * w / r_big);
        }
        at(&mut k, row, fi(n), 4.0 * mu / (r_big * r_big));
        at(&mut k, row, ei, -3.0 * sig / (r_big * r_big));
        row += 1;
        // kinematic: d eta/dt = 2 f_N / R
        at(&mut m, row, ei, 1.0);
        at(&mut k, row, fi(n), 2.0 / r_big);
        row += 1;
        debug_assert_eq!(row, size);
        // eq. 18: f0 = c r^2 e^(-r/a), g0 = L f0 = c e^(-r/a) r (r/a^2 - 5/a), c = u0 / (2 a)
        let (a, c) = (self.r0, self.u0 / (2.0 * self.r0));
        let mut x0 = vec![0.0; size];
        for i in 0..nodes {
            let r = i as f64 * h;
            let e = (-r / a).exp();
            x0[fi(i)] = c * r * r * e;
            x0[gi(i)] = c * e * r * (r / (a * a) - 5.0 / a);
        }
        let dt = self.lamb_period() / per_lamb as f64;
        let steps = (t_end / dt).ceil() as usize;
        let mv = |x: &[f64]| -> Vec<f64> { (0..size).map(|i| dot(&m[i * size..(i + 1) * size], x)).collect() };
        let shifted =
            |alpha: f64, beta: f64| -> Vec<f64> { m.iter().zip(&k).map(|(m, k)| alpha * m - beta * k).collect() };
        // backward-Euler substeps to t = dt, then BDF2: (3/2 M - dt K) x+ = M (2 x - x-/2)
        const SUB: usize = 20;
        let be = Lu::new(shifted(1.0, dt / SUB as f64), size)?;
        let mut x = x0.clone();
        for _ in 0..SUB {
            x = be.solve(mv(&x));
        }
        let bdf2 = Lu::new(shifted(1.5, dt), size)?;
        let mut d = Vec::with_capacity(steps + 1);
        d.push(2.0 * x0[ei] / r_big);
        d.push(2.0 * x[ei] / r_big);
        let mut prev = x0;
        for _ in 1..steps {
            let rhs: Vec<f64> = x.iter().zip(&prev).map(|(a, b)| 2.0 * a - 0.5 * b).collect();
            let next = bdf2.solve(mv(&rhs));
            prev = std::mem::replace(&mut x, next);
            d.push(2.0 * x[ei] / r_big);
        }
        if d.iter().any(|v| !v.is_finite()) {
            bail!("linearised drop: the integration gave a non-finite deformation ({self:?})");
        }
        Ok(History { dt, d })
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// Dense LU factorisation with partial pivoting (row-major, n x n).
struct Lu {
    n: usize,
    a: Vec<f64>,
    piv: Vec<usize>,
}

impl Lu {
    fn new(mut a: Vec<f64>, n: usize) -> Result<Lu> {
        let mut piv: Vec<usize> = (0..n).collect();
        for col in 0..n {
            let p = (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs())).unwrap_or(col);
            if a[p * n + col] == 0.0 {
                bail!("linearised drop: singular system at column {col}");
            }
            if p != col {
                for j in 0..n {
                    a.swap(p * n + j, col * n + j);
                }
                piv.swap(p, col);
            }
            let d = a[col * n + col];
            for i in col + 1..n {
                let f = a[i * n + col] / d;
                if f != 0.0 {
                    a[i * n + col] = f;
                    for j in col + 1..n {
                        a[i * n + j] -= f * a[col * n + j];
                    }
                }
            }
        }
        Ok(Lu { n, a, piv })
    }

    fn solve(&self, b: Vec<f64>) -> Vec<f64> {
        let n = self.n;
        let mut x: Vec<f64> = self.piv.iter().map(|&p| b[p]).collect();
        for i in 0..n {
            let s = dot(&self.a[i * n..i * n + i], &x[..i]);
            x[i] -= s;
        }
        for i in (0..n).rev() {
            let s = dot(&self.a[i * n + i + 1..(i + 1) * n], &x[i + 1..]);
            x[i] = (x[i] - s) / self.a[i * n + i];
        }
        x
    }
}

/// The SPH history's clock against the reference: D(t) ~ A D_lin(t / s) + c over the samples
/// with t0 <= t (see [`fit_time_scale`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleFit {
    /// The time scale s: the SPH runs s times slower than linear theory, so its period is
    /// s T_visc and s - 1 its period error.
    pub scale: f64,
    /// Amplitude A and offset c of the fit.
    pub amplitude: f64,
    pub offset: f64,
    /// RMS residual (units of D).
    pub rms: f64,
}

/// Fit D(t) ~ A D_lin(t / s) + c to the samples (`t`, `d`) with t >= `t0`: for each s the model
/// is linear in (A, c); s is scanned over [`SCALE_RANGE`] in steps of 0.001 and the best point
/// refined by golden-section search. None when fewer than 4 samples lie in the window or the
/// reference does not reach t / s for the slowest scale.
pub fn fit_time_scale(t: &[f64], d: &[f64], t0: f64, reference: &History) -> Option<ScaleFit> {
    let pts: Vec<(f64, f64)> = t.iter().zip(d).filter(|(t, _)| **t >= t0).map(|(t, d)| (*t, *d)).collect();
    if pts.len() < 4 || pts.last().is_some_and(|(t, _)| t / SCALE_RANGE.0 > reference.t_end()) {
        return None;
    }
    let resid = |s: f64| -> (f64, f64, f64) {
        // normal equations of min |A b + c - d|^2
        let (mut bb, mut b1, mut n, mut bd, mut d1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(t, d) in &pts {
            let b = reference.eval(t / s);
            bb += b * b;
            b1 += b;
            n += 1.0;
            bd += b * d;
            d1 += d;
        }
        let det = bb * n - b1 * b1;
        if !(det.abs() > 0.0) {
            return (f64::INFINITY, 0.0, 0.0);
        }
        let amp = (bd * n - b1 * d1) / det;
        let off = (bb * d1 - b1 * bd) / det;
        let r2: f64 = pts.iter().map(|&(t, d)| (amp * reference.eval(t / s) + off - d).powi(2)).sum();
        (r2, amp, off)
    };
    let steps = ((SCALE_RANGE.1 - SCALE_RANGE.0) / 0.001).round() as usize;
    let grid = |k: usize| SCALE_RANGE.0 + 0.001 * k as f64;
    let best = (0..=steps).min_by(|&a, &b| resid(grid(a)).0.total_cmp(&resid(grid(b)).0))?;
    let (mut lo, mut hi) = (grid(best.saturating_sub(1)), grid((best + 1).min(steps)));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if resid(a).0 < resid(b).0 {
            hi = b;
        } else {
            lo = a;
        }
    }
    let s = 0.5 * (lo + hi);
    let (r2, amplitude, offset) = resid(s);
    r2.is_finite().then(|| ScaleFit { scale: s, amplitude, offset, rms: (r2 / pts.len() as f64).sqrt() })
}

/// The time scales [`fit_time_scale`] searches.
pub const SCALE_RANGE: (f64, f64) = (0.7, 1.4);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::droplet;

    /// The issue's drop at sigma = 1 N/m (cases/droplet.toml).
    fn issue_drop() -> LinearDrop {
        LinearDrop { radius: 0.1875, density: 1.0, viscosity: 0.10155048, sigma: 1.0, u0: 0.64007579, r0: 0.046875 }
    }

    /// The linear history's oscillation is the viscous normal mode of `viscous_mode`: a damped
    /// sine on a relaxing offset (the aperiodic vortical part), fitted from half a Lamb period
    /// on, gives its period to 0.03% and its decay rate to 0.3% (measured: 3e-5 and 1e-5), at the issue's Oh 0.235 and at the
    /// better-conditioned Oh 0.059. Two derivations (a 3 x 3 dispersion relation in Bessel
    /// functions, a finite-difference initial-value problem) meet here.
    #[test]
    fn the_linear_history_oscillates_in_the_viscous_normal_mode() {
        for mu in [0.10155048, 0.02538762] {
            let p = LinearDrop { viscosity: mu, ..issue_drop() };
            let tl = p.lamb_period();
            let h = p.history(3.0 * tl).unwrap();
            let t: Vec<f64> = (0..=150).map(|k| k as f64 * tl / 50.0).collect();
            let d: Vec<f64> = t.iter().map(|&t| h.eval(t)).collect();
            let w0 = 2.0 * std::f64::consts::PI / tl;
            let f = droplet::fit_damped_with(&t, &d, 0.5 * tl, w0, droplet::Offset::Relaxing).unwrap();
            let (period, decay) = (f.period, f.decay);
            let (tv, gv) = droplet::viscous_mode(p.radius, p.density, mu, p.sigma).unwrap();
            eprintln!("mu {mu}: period {period:.6} vs {tv:.6}, decay {decay:.4} vs {gv:.4}");
            assert!((period / tv - 1.0).abs() < 3e-4, "mu {mu}: period {period} vs the normal mode's {tv}");
            assert!((decay / gv - 1.0).abs() < 3e-3, "mu {mu}: decay {decay} vs the normal mode's {gv}");
        }
    }

    /// Inviscid, the drop keeps its energy and swings at Lamb's period: the zero crossings of D
    /// lie half a Lamb period apart (the eq. 18 field is then a steady vortex plus the mode).
    #[test]
    fn inviscid_limit_is_lamb() {
        let p = LinearDrop { viscosity: 0.0, ..issue_drop() };
        let tl = p.lamb_period();
        let h = p.history(3.0 * tl).unwrap();
        let mean = h.d.iter().sum::<f64>() / h.d.len() as f64;
        let crossings: Vec<f64> = (1..h.d.len())
            .filter(|&k| (h.d[k - 1] - mean) * (h.d[k] - mean) < 0.0)
            .map(|k| {
                let (a, b) = (h.d[k - 1] - mean, h.d[k] - mean);
                h.dt * ((k - 1) as f64 + a / (a - b))
            })
            .collect();
        assert!(crossings.len() >= 5, "{} crossings", crossings.len());
        let half = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        assert!((2.0 * half / tl - 1.0).abs() < 2e-3, "period {} vs Lamb's {tl}", 2.0 * half);
        let (lo, hi) = h.d.iter().fold((0.0f64, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        let late = h.d[h.d.len() * 2 / 3..].iter().fold(0.0f64, |a, &x| a.max((x - mean).abs()));
        assert!(late > 0.95 * 0.5 * (hi - lo), "the inviscid swing decays: {late} of {}", 0.5 * (hi - lo));
    }

    /// Halving the radial spacing and the time step moves the issue's history by less than 2e-4
    /// of its peak, so the reference is far finer than any comparison made with it.
    #[test]
    fn the_reference_is_converged() {
        let p = issue_drop();
        let t_end = 2.5 * p.lamb_period();
        let a = p.history(t_end).unwrap();
        let b = p.history_at(t_end, 2 * RADIAL_NODES, 2 * STEPS_PER_LAMB).unwrap();
        let worst = (0..a.d.len()).map(|k| (a.d[k] - b.eval(k as f64 * a.dt)).abs()).fold(0.0, f64::max);
        eprintln!("peak {:.5e}, largest change {worst:.2e}", a.peak());
        assert!(worst < 2e-4 * a.peak(), "largest change {worst:.3e} of a peak {:.3e}", a.peak());
        // the first peak of the eq. 18 start, 1.58% at 0.24 T_Lamb (docs/validation.md)
        assert!((a.peak() - 0.01577).abs() < 1e-4, "peak {}", a.peak());
    }

    /// Impossible drops are refused with a message, not integrated into NaN.
    #[test]
    fn bad_drops_are_refused() {
        for bad in [
            LinearDrop { radius: -1.0, ..issue_drop() },
            LinearDrop { viscosity: f64::NAN, ..issue_drop() },
            LinearDrop { r0: 0.0, ..issue_drop() },
        ] {
            let e = bad.history(0.1).unwrap_err().to_string();
            assert!(e.contains("must be positive"), "{e}");
        }
        assert!(issue_drop().history(-1.0).is_err());
        assert!(issue_drop().history_at(0.1, 4, 800).is_err());
    }

    /// The scale fit recovers a known clock, amplitude and offset from a stretched reference
    /// with alternating noise, from t = 0 and from a quarter period on.
    #[test]
    fn the_scale_fit_recovers_a_stretched_history() {
        let p = issue_drop();
        let tl = p.lamb_period();
        let h = p.history(5.0 * tl).unwrap();
        for s in [0.93, 1.0, 1.05] {
            let t: Vec<f64> = (0..=150).map(|k| k as f64 * tl / 50.0).collect();
            let d: Vec<f64> = t
                .iter()
                .enumerate()
                .map(|(k, &t)| 0.9 * h.eval(t / s) - 4e-4 + if k % 2 == 0 { 1e-4 } else { -1e-4 })
                .collect();
            for t0 in [0.0, 0.25 * tl] {
                let f = fit_time_scale(&t, &d, t0, &h).unwrap();
                assert!((f.scale / s - 1.0).abs() < 2e-3, "s {s}, from {t0}: {f:?}");
                assert!((f.amplitude - 0.9).abs() < 0.02 && (f.offset + 4e-4).abs() < 5e-5, "{f:?}");
            }
        }
        assert!(fit_time_scale(&[0.0, 1.0], &[0.0, 0.0], 0.0, &h).is_none());
    }
}
