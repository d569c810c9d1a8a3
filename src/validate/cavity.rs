//! Lid-driven cavity against Ghia, Ghia & Shin (1982), Tables I and II.
//!
//! Profiles: u on the vertical centre line x = L/2 and v on the horizontal centre line y = L/2,
//! by SPH (Shepard) interpolation of the particle velocities with wall ghosts included
//! ([`super::interp`]), in lid-speed units. Errors are taken at Ghia's interior stations; the wall
//! stations (u = 0 and 1, v = 0) hold by construction of the ghosts and are left out, as are
//! the table entries flagged as probable misprints in `data/ghia1982_*.csv`.

use super::interp;
use crate::backend::Snapshot;
use crate::output::{self, csv, plots};
use crate::params::Params;
use anyhow::{anyhow, bail, Result};
use serde::Serialize;
use std::path::Path;

const GHIA_U: &str = include_str!("../../data/ghia1982_u_vertical_centerline.csv");
const GHIA_V: &str = include_str!("../../data/ghia1982_v_horizontal_centerline.csv");

/// Ghia entries treated as misprints (Re, profile, coordinate): see the data files' headers.
pub const MISPRINTS: [(u32, char, f64); 3] = [(3200, 'u', 0.4531), (10000, 'u', 0.5), (400, 'v', 0.9063)];

/// One profile of Ghia's table for one Reynolds number: (coordinate, velocity) pairs.
#[derive(Clone, Debug, Serialize)]
pub struct GhiaProfile {
    pub re: u32,
    pub points: Vec<(f64, f64)>,
    /// Entries left out of the error norms, with the reason.
    pub excluded: Vec<String>,
}

fn parse_table(text: &str, re: u32, which: char) -> Result<GhiaProfile> {
    let mut lines = text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let header = lines.next().ok_or_else(|| anyhow!("Ghia table is empty"))?;
    let col = header
        .split(',')
        .position(|h| h.trim() == format!("Re{re}"))
        .ok_or_else(|| anyhow!("Ghia et al. tabulate Re 100, 400, 1000, 3200, 5000, 7500, 10000; no Re {re}"))?;
    let mut points = Vec::new();
    let mut excluded = Vec::new();
    for l in lines {
        let f: Vec<f64> = l.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>()?;
        let (c, v) = (f[0], f[col]);
        if MISPRINTS.iter().any(|&(r, w, x)| r == re && w == which && (x - c).abs() < 1e-4) {
            excluded.push(format!("{which}({c:.4}) = {v} at Re {re}: probable misprint in the published table"));
            continue;
        }
        points.push((c, v));
    }
    Ok(GhiaProfile { re, points, excluded })
}

/// Ghia's u(y) on x = 0.5 for Reynolds number `re`.
pub fn ghia_u(re: u32) -> Result<GhiaProfile> {
    parse_table(GHIA_U, re, 'u')
}

/// Ghia's v(x) on y = 0.5 for Reynolds number `re`.
pub fn ghia_v(re: u32) -> Result<GhiaProfile> {
    parse_table(GHIA_V, re, 'v')
}

/// Error figures of one cavity run, in lid-speed units.
#[derive(Clone, Debug, Serialize)]
pub struct CavityErrors {
    pub re: u32,
    pub rms_u: f64,
    pub max_u: f64,
    pub rms_v: f64,
    pub max_v: f64,
    /// Interior stations compared per profile.
    pub stations_u: usize,
    pub stations_v: usize,
    pub excluded: Vec<String>,
}

/// (coordinate, velocity) samples of one profile.
pub type Profile = Vec<(f64, f64)>;

/// Interpolated centre-line profiles: u(y) at x = L/2 and v(x) at y = L/2, sampled at `coords`
/// (fractions of the side), in lid-speed units.
pub fn profiles(p: &Params, s: &Snapshot, lid_speed: f64, coords: &[f64]) -> (Profile, Profile) {
    let lx = p.box_hi[0] as f64;
    let ly = p.box_hi[1] as f64;
    let mid = |k: usize| if s.dim == 3 { 0.5 * p.box_hi[k] as f64 } else { 0.0 };
    let pu: Vec<[f64; 3]> = coords.iter().map(|&c| [0.5 * lx, c * ly, mid(2)]).collect();
    let pv: Vec<[f64; 3]> = coords.iter().map(|&c| [c * lx, 0.5 * ly, mid(2)]).collect();
    let u = interp::velocity_at(p, s, &pu);
    let v = interp::velocity_at(p, s, &pv);
    (
        coords.iter().zip(&u).map(|(&c, u)| (c, u[0] / lid_speed)).collect(),
        coords.iter().zip(&v).map(|(&c, v)| (c, v[1] / lid_speed)).collect(),
    )
}

fn norms(reference: &[(f64, f64)], got: &[(f64, f64)]) -> (f64, f64, usize) {
    let mut s2 = 0.0;
    let mut mx = 0.0f64;
    let mut n = 0;
    for (&(c, r), &(_, g)) in reference.iter().zip(got) {
        if c <= 1e-9 || c >= 1.0 - 1e-9 {
            continue; // wall stations: exact by construction
        }
        let e = g - r;
        s2 += e * e;
        mx = mx.max(e.abs());
        n += 1;
    }
    ((s2 / n.max(1) as f64).sqrt(), mx, n)
}

/// Errors of given profiles (sampled at Ghia's stations) against Ghia's tables.
pub fn errors(re: u32, su: &[(f64, f64)], sv: &[(f64, f64)]) -> Result<CavityErrors> {
    let gu = ghia_u(re)?;
    let gv = ghia_v(re)?;
    if su.iter().chain(sv).any(|x| !x.1.is_finite()) {
        bail!("centre-line interpolation found no particles near a station: the particle field has voids");
    }
    let (rms_u, max_u, nu) = norms(&gu.points, su);
    let (rms_v, max_v, nv) = norms(&gv.points, sv);
    let mut excluded = gu.excluded.clone();
    excluded.extend(gv.excluded.iter().cloned());
    Ok(CavityErrors { re, rms_u, max_u, rms_v, max_v, stations_u: nu, stations_v: nv, excluded })
}

/// Running mean of the centre-line profiles at Ghia's stations and on a fine 101-point line.
#[derive(Clone, Debug)]
pub struct ProfileAverage {
    pub re: u32,
    pub samples: usize,
    stations_u: Vec<f64>,
    stations_v: Vec<f64>,
    fine: Vec<f64>,
    sum_u: Vec<f64>,
    sum_v: Vec<f64>,
    sum_fu: Vec<f64>,
    sum_fv: Vec<f64>,
}

impl ProfileAverage {
    pub fn new(re: u32) -> Result<Self> {
        let su: Vec<f64> = ghia_u(re)?.points.iter().map(|x| x.0).collect();
        let sv: Vec<f64> = ghia_v(re)?.points.iter().map(|x| x.0).collect();
        let fine: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
        Ok(ProfileAverage {
            re,
            samples: 0,
            sum_u: vec![0.0; su.len()],
            sum_v: vec![0.0; sv.len()],
            sum_fu: vec![0.0; fine.len()],
            sum_fv: vec![0.0; fine.len()],
            stations_u: su,
            stations_v: sv,
            fine,
        })
    }

    pub fn add(&mut self, p: &Params, s: &Snapshot, lid_speed: f64) {
        let (u, _) = profiles(p, s, lid_speed, &self.stations_u);
        let (_, v) = profiles(p, s, lid_speed, &self.stations_v);
        let (fu, fv) = profiles(p, s, lid_speed, &self.fine);
        for (a, b) in self.sum_u.iter_mut().zip(&u) {
            *a += b.1;
        }
        for (a, b) in self.sum_v.iter_mut().zip(&v) {
            *a += b.1;
        }
        for (a, b) in self.sum_fu.iter_mut().zip(&fu) {
            *a += b.1;
        }
        for (a, b) in self.sum_fv.iter_mut().zip(&fv) {
            *a += b.1;
        }
        self.samples += 1;
    }

    fn mean(c: &[f64], s: &[f64], n: usize) -> Profile {
        c.iter().zip(s).map(|(&c, &s)| (c, s / n.max(1) as f64)).collect()
    }

    /// Mean profiles at Ghia's stations (u(y), v(x)).
    pub fn at_stations(&self) -> (Profile, Profile) {
        (
            Self::mean(&self.stations_u, &self.sum_u, self.samples),
            Self::mean(&self.stations_v, &self.sum_v, self.samples),
        )
    }

    /// Mean profiles on the fine line.
    pub fn fine(&self) -> (Profile, Profile) {
        (Self::mean(&self.fine, &self.sum_fu, self.samples), Self::mean(&self.fine, &self.sum_fv, self.samples))
    }

    pub fn errors(&self) -> Result<CavityErrors> {
        let (u, v) = self.at_stations();
        errors(self.re, &u, &v)
    }
}

/// Averaging window of the cavity validation: the last 1 L/U of the run, sampled at every
/// output time (0.1 L/U in the case files), so the profiles are those of the steady flow
/// rather than one noisy particle snapshot.
pub const AVERAGE_WINDOW: f64 = 1.0;

/// A cavity run with its time-averaged profiles.
pub struct CavityRun {
    pub errors: CavityErrors,
    pub average: ProfileAverage,
    pub result: crate::solver::RunResult,
    pub params: Params,
}

/// Run a cavity scene and compare the profiles averaged over the last [`AVERAGE_WINDOW`] with Ghia.
pub fn run_case(scene: &crate::scene::Scene, opts: &crate::solver::RunOptions, re: u32) -> Result<CavityRun> {
    let set = crate::setup::particles(scene)?;
    let params = crate::setup::params(scene, set.len())?;
    let lid = scene.max_wall_speed();
    let t0 = scene.time.t_end - AVERAGE_WINDOW;
    let mut avg = ProfileAverage::new(re)?;
    let result = crate::solver::run_observed(scene, opts, |d, be| {
        if d.t >= t0 - 1e-9 {
            avg.add(&params, &be.snapshot()?, lid);
        }
        Ok(())
    })?;
    if avg.samples == 0 {
        avg.add(&params, &result.last, lid);
    }
    Ok(CavityRun { errors: avg.errors()?, average: avg, result, params })
}

/// Write the profile CSV (fine sampling) and the Figure-5 style PNG against Ghia's points.
pub fn write_profiles(dir: &Path, avg: &ProfileAverage, label: &str) -> Result<()> {
    let re = avg.re;
    let (u, v) = avg.fine();
    let rows: Vec<Vec<f64>> = u.iter().zip(&v).map(|(a, b)| vec![a.0, a.1, b.1]).collect();
    output::write_atomic(
        &dir.join("profiles.csv"),
        csv::table(&["coord", "u_at_x0.5", "v_at_y0.5"], &rows).as_bytes(),
    )?;
    let gu = ghia_u(re)?;
    let gv = ghia_v(re)?;
    let chart = |title: &str, xl: &str, yl: &str, sim: Vec<(f64, f64)>, ghia: Vec<(f64, f64)>, legend| plots::Chart {
        title: title.into(),
        x_label: xl.into(),
        y_label: yl.into(),
        log_x: false,
        log_y: false,
        x_range: None,
        y_range: None,
        series: vec![
            plots::Series { label: format!("sphgpu {label}"), points: sim, style: plots::Style::Line },
            plots::Series { label: "Ghia et al. 1982".into(), points: ghia, style: plots::Style::Points },
        ],
        legend,
    };
    // u(y) is drawn with y vertical, as in Ghia's and the paper's figures
    let cu = chart(
        &format!("u on x = 0.5, Re = {re}"),
        "u / U",
        "y / L",
        u.iter().map(|&(c, x)| (x, c)).collect(),
        gu.points.iter().map(|&(c, x)| (x, c)).collect(),
        plots::Legend::LowerRight,
    );
    let cv =
        chart(&format!("v on y = 0.5, Re = {re}"), "x / L", "v / U", v, gv.points.clone(), plots::Legend::LowerLeft);
    plots::panels(&dir.join("profiles.png"), &[cu, cv])
}

/// The paper's Figure 4: the velocity field projected onto a regular `n` x `n` grid by SPH
/// interpolation (ghosts included), drawn as a speed colour map with arrows every few cells.
pub fn write_field_map(dir: &Path, p: &Params, s: &Snapshot, lid_speed: f64, n: usize, title: &str) -> Result<()> {
    let lx = p.box_hi[0] as f64;
    let ly = p.box_hi[1] as f64;
    let pts: Vec<[f64; 3]> = (0..n * n)
        .map(|k| {
            let (ix, iy) = (k % n, k / n);
            [(ix as f64 + 0.5) * lx / n as f64, (iy as f64 + 0.5) * ly / n as f64, 0.5 * p.box_hi[2] as f64]
        })
        .collect();
    let v = interp::velocity_at(p, s, &pts);
    let speed: Vec<f64> = v.iter().map(|u| (u[0] * u[0] + u[1] * u[1]).sqrt() / lid_speed).collect();
    let step = (n / 17).max(1);
    let arrows: Vec<(f64, f64, f64, f64)> = (0..n * n)
        .filter(|k| (k % n) % step == step / 2 && (k / n) % step == step / 2)
        .filter(|&k| v[k][0].is_finite() && v[k][1].is_finite())
        .map(|k| (pts[k][0], pts[k][1], v[k][0], v[k][1]))
        .collect();
    plots::field_map(&dir.join("field.png"), title, n, n, [0.0, lx, 0.0, ly], &speed, "|u| / U", &arrows)
}
