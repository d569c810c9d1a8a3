//! The droplet's reference history: the linearised initial-value problem of a viscous 2D drop
//! started by the paper's eq. 18 field, solved to plotting accuracy.
//!
//! Why: the viscous normal mode ([`super::droplet::viscous_mode`]) gives a period and a decay
//! rate, but the eq. 18 field is not that mode (its vorticity sits at r0 = R/4, deep inside the
//! drop), so the deformation D(t) it starts also holds the aperiodic, vortical part of the
//! response. This module computes the whole D(t) of linear theory for the scene's own numbers,
//! so that the SPH history can be compared with it sample by sample, and the linear drop of the
//! same start that best reproduces it found ([`fit_drop`]: viscosity and time scale fitted,
//! whose normal mode is then the SPH drop's), with no model of the signal's shape to choose.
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
        if self.d.len() < 2 || !(x >= 0.0) || x > (self.d.len() - 1) as f64 {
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
        super::droplet::lamb_period(self.radius, self.density, 0.0, self.sigma)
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
        // M has at most 3 entries a row: keep them, in column order, for the products M x
        let m_rows: Vec<Vec<(usize, f64)>> = (0..size)
            .map(|i| (0..size).filter(|&j| m[i * size + j] != 0.0).map(|j| (j, m[i * size + j])).collect())
            .collect();
        let mv = |x: &[f64]| -> Vec<f64> { m_rows.iter().map(|r| r.iter().map(|&(j, v)| v * x[j]).sum()).collect() };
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

/// A history's clock against one reference: D(t) ~ A D_lin(t / s) + c over the samples with
/// t0 <= t (see [`fit_time_scale`]; the verdict's fit, [`fit_drop`], also fits the reference's
/// viscosity, since s alone mixes period and damping).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleFit {
    /// The time scale s: the history runs s times slower than the reference.
    pub scale: f64,
    /// Amplitude A and offset c of the fit.
    pub amplitude: f64,
    pub offset: f64,
    /// RMS residual (units of D).
    pub rms: f64,
}

/// Fit D(t) ~ A D_lin(t / s) + c to the samples (`t`, `d`) with t >= `t0`: for each s the model
/// is linear in (A, c); s is scanned over [`SCALE_RANGE`] in steps of 0.005 and the best point
/// refined by golden-section search. None when fewer than 4 samples lie in the window, when the
/// reference does not reach t / s for the slowest scale, or when the best scan point is an end
/// of the range (the fit would be pinned there, not found).
pub fn fit_time_scale(t: &[f64], d: &[f64], t0: f64, reference: &History) -> Option<ScaleFit> {
    let pts: Vec<(f64, f64)> = t.iter().zip(d).filter(|(t, _)| **t >= t0).map(|(t, d)| (*t, *d)).collect();
    if pts.len() < 4 || reference.d.len() < 2 || pts.iter().any(|(t, _)| reference_span(*t) > reference.t_end()) {
        return None;
    }
    // (residual, A, c) of min |A D_lin(t / s) + c - D|^2 at the time scale s
    let resid = |s: f64| -> (f64, f64, f64) {
        super::droplet::least_squares(&pts, 2, |k| [reference.eval(pts[k].0 / s), 1.0, 0.0, 0.0])
            .map_or((f64::INFINITY, 0.0, 0.0), |(x, r2)| (r2, x[0], x[1]))
    };
    const STEP: f64 = 0.005;
    let steps = ((SCALE_RANGE.1 - SCALE_RANGE.0) / STEP).round() as usize;
    let grid = |k: usize| SCALE_RANGE.0 + STEP * k as f64;
    let r2: Vec<f64> = (0..=steps).map(|k| resid(grid(k)).0).collect();
    let best = (0..=steps).min_by(|&a, &b| r2[a].total_cmp(&r2[b]))?;
    if best == 0 || best == steps || !r2[best].is_finite() {
        return None;
    }
    let s = golden(grid(best - 1), grid(best + 1), 40, |s| resid(s).0);
    let (r2, amplitude, offset) = resid(s);
    r2.is_finite().then(|| ScaleFit { scale: s, amplitude, offset, rms: (r2 / pts.len() as f64).sqrt() })
}

/// The minimum of `f` on [lo, hi] by golden-section search: `iters` evaluations after the first
/// two, each shrinking the bracket by 0.618.
fn golden(mut lo: f64, mut hi: f64, iters: usize, mut f: impl FnMut(f64) -> f64) -> f64 {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut fa, mut fb) = (f(a), f(b));
    for _ in 0..iters {
        if fa < fb {
            hi = b;
            (b, fb) = (a, fa);
            a = hi - g * (hi - lo);
            fa = f(a);
        } else {
            lo = a;
            (a, fa) = (b, fb);
            b = lo + g * (hi - lo);
            fb = f(b);
        }
    }
    0.5 * (lo + hi)
}

/// The time scales [`fit_time_scale`] searches.
pub const SCALE_RANGE: (f64, f64) = (0.7, 1.4);

/// How far a reference must reach for a history ending at `t_end` (s): t_end over the slowest
/// scale the fits search, with a margin.
pub fn reference_span(t_end: f64) -> f64 {
    t_end / SCALE_RANGE.0 * 1.001
}

/// The viscosity factors [`fit_drop`] scans (2^(k/2), k = -4 ..= 3: 0.25 to 2.83).
pub const VISCOSITY_FACTORS: [f64; 8] = {
    use std::f64::consts::{FRAC_1_SQRT_2, SQRT_2};
    [0.25, 0.25 * SQRT_2, 0.5, FRAC_1_SQRT_2, 1.0, SQRT_2, 2.0, 2.0 * SQRT_2]
};

/// The linear drop fitted to a history ([`fit_drop`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DropFit {
    /// Viscosity over the scene's, m: the fitted drop has viscosity m mu.
    pub viscosity_factor: f64,
    /// Its clock fit: D(t) ~ A D_lin[m mu](t / s) + c.
    pub clock: ScaleFit,
    /// The fitted drop's normal mode: period s T_visc(m mu) (s) and decay rate gamma(m mu) / s
    /// (1/s).
    pub period: f64,
    pub decay: f64,
}

/// Fit the linear drop of the same start that best reproduces the history (`t`, `d`) from
/// t >= `t0` (s): D(t) ~ A D_lin[m mu](t / s) + c, with m the drop's viscosity over `drop`'s
/// and s a time scale, and give that drop's normal mode. A drop of other surface tension sigma'
/// and viscosity mu' started the same way has exactly this history with s = sqrt(sigma /
/// sigma') and m = (mu' / mu) sqrt(sigma / sigma'), so the fit reads off the SPH drop's
/// effective sigma and mu, and its period is the viscous mode of those: period and damping
/// separated, where the clock s alone ([`fit_time_scale`]) mixes them (a drop 1.5 times too
/// viscous, period +6.1%, and stretched by 1.03, true +9.3%, shows a clock of +4.1% from t = 0:
/// unit test `the_drop_fit_reads_off_viscosity_and_period`). m is scanned over
/// [`VISCOSITY_FACTORS`] and refined by golden-section search in log m, on references of 64
/// radial intervals and 320 steps a Lamb period (3-7e-4 of the peak off the default's), then
/// the best is fitted once more at the default resolution. `t_end`: the last sample time.
/// None where a fit is pinned at an end of its range or the fitted drop has no oscillating mode.
pub fn fit_drop(t: &[f64], d: &[f64], t0: f64, drop: &LinearDrop, t_end: f64) -> Result<Option<DropFit>> {
    Ok(fit_drop_from(t, d, &[t0], drop, t_end)?.remove(0))
}

/// [`fit_drop`] from each of the fit starts `starts` (s), the references of the scan over
/// [`VISCOSITY_FACTORS`] computed once for all of them.
pub fn fit_drop_from(
    t: &[f64],
    d: &[f64],
    starts: &[f64],
    drop: &LinearDrop,
    t_end: f64,
) -> Result<Vec<Option<DropFit>>> {
    let span = reference_span(t_end);
    let coarse = |m: f64| drop_with(drop, m).history_at(span, 64, 320);
    let grid_refs = VISCOSITY_FACTORS.iter().map(|&m| coarse(m)).collect::<Result<Vec<_>>>()?;
    let mut out = Vec::with_capacity(starts.len());
    for &t0 in starts {
        let score = |h: &History| fit_time_scale(t, d, t0, h).map_or(f64::INFINITY, |f| f.rms);
        let grid: Vec<f64> = grid_refs.iter().map(score).collect();
        let k = (0..grid.len()).min_by(|&a, &b| grid[a].total_cmp(&grid[b])).unwrap_or(0);
        if k == 0 || k == grid.len() - 1 || !grid[k].is_finite() {
            out.push(None);
            continue;
        }
        let (lo, hi) = (VISCOSITY_FACTORS[k - 1].ln(), VISCOSITY_FACTORS[k + 1].ln());
        // golden section in log m; a failed reference scores as no fit
        let m = golden(lo, hi, 14, |x| coarse(x.exp()).map_or(f64::INFINITY, |h| score(&h))).exp();
        let fitted = drop_with(drop, m);
        let clock = fit_time_scale(t, d, t0, &fitted.history(span)?);
        let mode = super::droplet::viscous_mode(drop.radius, drop.density, fitted.viscosity, drop.sigma);
        out.push(match (clock, mode) {
            (Some(clock), Some((tm, gm))) => {
                Some(DropFit { viscosity_factor: m, clock, period: clock.scale * tm, decay: gm / clock.scale })
            }
            _ => None,
        });
    }
    Ok(out)
}

fn drop_with(drop: &LinearDrop, m: f64) -> LinearDrop {
    LinearDrop { viscosity: drop.viscosity * m, ..*drop }
}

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
        // the coarse references of fit_drop's search (64 intervals, 320 steps a Lamb period)
        for m in [0.5, 1.0, 2.0] {
            let q = drop_with(&p, m);
            let (fine, coarse) = (q.history(t_end).unwrap(), q.history_at(t_end, 64, 320).unwrap());
            let off =
                (0..fine.d.len()).map(|k| (fine.d[k] - coarse.eval(k as f64 * fine.dt)).abs()).fold(0.0, f64::max);
            eprintln!("m {m}: the coarse reference is {:.2e} of the peak off", off / fine.peak());
            assert!(off < 1e-3 * fine.peak(), "m {m}: coarse reference {off:.3e} off");
        }
    }

    /// The known drop of the fit tests: the issue's drop with 1.5 times the viscosity, its
    /// history, the sample times (every T_Lamb / 50 over 3 periods), the issue's and this
    /// drop's viscous modes, and the true period error of its history stretched by 1.03.
    struct Known {
        p: LinearDrop,
        tl: f64,
        h: History,
        t: Vec<f64>,
        tv: f64,
        tt: f64,
        gt: f64,
        want: f64,
    }

    fn known_drop() -> Known {
        let p = issue_drop();
        let tl = p.lamb_period();
        let truth = LinearDrop { viscosity: 1.5 * p.viscosity, ..p };
        let h = truth.history(4.0 * tl).unwrap();
        let t = (0..=150).map(|k| k as f64 * tl / 50.0).collect();
        let (tv, _) = droplet::viscous_mode(p.radius, p.density, p.viscosity, p.sigma).unwrap();
        let (tt, gt) = droplet::viscous_mode(p.radius, p.density, truth.viscosity, p.sigma).unwrap();
        Known { p, tl, h, t, tv, tt, gt, want: 1.03 * tt / tv - 1.0 }
    }

    /// The drop fit separates period and damping: a history of the same start with 1.5 times the
    /// viscosity (its normal mode 6.1% slower), stretched in time by 1.03, amplitude 0.9, an
    /// offset and alternating noise, is read back as that drop, from t = 0 and from 0.5 T_Lamb.
    /// The clock alone ([`fit_time_scale`] against the scene's own viscosity) reads it as
    /// about +4% from t = 0, not the true +9.3%.
    #[test]
    fn the_drop_fit_reads_off_viscosity_and_period() {
        let Known { p, tl, h, t, tv, gt, want, .. } = known_drop();
        let d: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, &t)| 0.9 * h.eval(t / 1.03) + 3e-4 + if k % 2 == 0 { 5e-5 } else { -5e-5 })
            .collect();
        for t0 in [0.0, 0.5 * tl] {
            let f = fit_drop(&t, &d, t0, &p, *t.last().unwrap()).unwrap().unwrap();
            eprintln!("from {t0:.3}: {f:?}; period error {:+.4} (true {want:+.4})", f.period / tv - 1.0);
            assert!((f.viscosity_factor / 1.5 - 1.0).abs() < 0.03, "{f:?}");
            assert!((f.period / tv - 1.0 - want).abs() < 3e-3, "period error {} vs {want}", f.period / tv - 1.0);
            assert!((f.decay / (gt / 1.03) - 1.0).abs() < 0.03, "{f:?}");
            assert!((f.clock.amplitude - 0.9).abs() < 0.02, "{f:?}");
        }
        let own = p.history(5.0 * tl).unwrap();
        let clock = fit_time_scale(&t, &d, 0.0, &own).unwrap();
        eprintln!("clock alone: {:+.4}", clock.scale - 1.0);
        assert!(clock.scale - 1.0 < want - 0.03, "the clock alone {} is close to the truth {want}", clock.scale - 1.0);
    }

    /// What the spread over fit starts does not show: smooth disturbances of a few percent of the
    /// peak move the fitted period by more than the spread. On the drop 1.5 times too viscous
    /// (period +9.3% with the 1.03 stretch), a drift of 3% of the peak per Lamb period, or an
    /// undamped sine of 3% of the peak at the mode's frequency, shifts the figure by more than
    /// a point while the spread stays under it. So the spread is a lower bound of the error
    /// (docs/validation.md says so).
    #[test]
    fn smooth_disturbances_move_the_fit_more_than_its_spread() {
        let Known { p, tl, h, t, tv, tt, want, .. } = known_drop();
        let peak = h.peak();
        let w = 2.0 * std::f64::consts::PI / tt;
        let drift = |t: f64| 0.03 * peak * t / tl;
        let wave = |t: f64| 0.03 * peak * (w * t).sin();
        for (name, dist) in [("drift", &drift as &dyn Fn(f64) -> f64), ("sine", &wave)] {
            let d: Vec<f64> = t.iter().map(|&t| 0.9 * h.eval(t / 1.03) + dist(t)).collect();
            let e: Vec<f64> = [0.0, 0.25, 0.5]
                .iter()
                .map(|&s| fit_drop(&t, &d, s * tl, &p, *t.last().unwrap()).unwrap().unwrap().period / tv - 1.0)
                .collect();
            let spread = e.iter().fold(f64::MIN, |a, &b| a.max(b)) - e.iter().fold(f64::MAX, |a, &b| a.min(b));
            eprintln!("{name}: errors {e:+.4?} (true {want:+.4}), spread {spread:.4}");
            assert!((e[0] - want).abs() > 0.01, "{name}: the fit from 0 is within a point of the truth");
            assert!(spread < (e[0] - want).abs(), "{name}: the spread {spread} covers the error");
        }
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
