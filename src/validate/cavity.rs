//! Lid-driven cavity against a published table: Ghia, Ghia & Shin (1982), Tables I and II (2D, and
//! the spanwise-periodic 3D box, whose steady flow at Re 100 is the 2D one), or Albensoeder &
//! Kuhlmann (2005), Tables 5 and 6 (the 3D cube with rigid walls, Re 1000).
//!
//! Profiles, by SPH (Shepard) interpolation of the particle velocities with wall ghosts included
//! ([`super::interp`]), in lid-speed units:
//! - 2D (lid y = L moving in x): u on the vertical centre line x = L/2 and v on the horizontal
//!   centre line y = L/2;
//! - 3D (lid z = L moving in x): in the mid-plane y = L/2, u on the vertical line x = L/2 and w
//!   on the horizontal line z = L/2.
//!
//! Errors are taken at the table's interior stations; the wall stations (u = 0 and 1, v = w = 0)
//! hold by construction of the ghosts and are left out, as are the table entries flagged as
//! probable misprints in `data/ghia1982_*.csv`. The second profile's figures are called `v`
//! throughout (`rms_v`, ...): v in 2D, w in 3D.

use super::interp;
use crate::backend::Snapshot;
use crate::output::{self, csv, plots};
use crate::params::Params;
use anyhow::{anyhow, bail, Result};
use serde::Serialize;
use std::path::Path;

const GHIA_U: &str = include_str!("../../data/ghia1982_u_vertical_centerline.csv");
const GHIA_V: &str = include_str!("../../data/ghia1982_v_horizontal_centerline.csv");
const AK_U: &str = include_str!("../../data/albensoeder2005_u_vertical_centerline.csv");
const AK_W: &str = include_str!("../../data/albensoeder2005_w_horizontal_centerline.csv");

/// The published table a cavity case is compared with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Reference {
    /// Ghia, Ghia & Shin (1982): 2D, Re 100 ... 10000.
    Ghia1982,
    /// Albensoeder & Kuhlmann (2005): the cube with rigid walls, Re 1000.
    Albensoeder2005,
}

impl Reference {
    /// Legend label of the reference points.
    pub fn label(self) -> &'static str {
        match self {
            Reference::Ghia1982 => "Ghia et al. 1982",
            Reference::Albensoeder2005 => "Albensoeder & Kuhlmann 2005",
        }
    }
    /// The reference's (vertical-line u, horizontal-line v or w) profiles at Reynolds number `re`.
    pub fn tables(self, re: u32) -> Result<(GhiaProfile, GhiaProfile)> {
        match self {
            Reference::Ghia1982 => Ok((ghia_u(re)?, ghia_v(re)?)),
            Reference::Albensoeder2005 => Ok((
                parse_table(AK_U, re, 'u', "Albensoeder & Kuhlmann tabulate the cube at Re 1000 only")?,
                parse_table(AK_W, re, 'w', "Albensoeder & Kuhlmann tabulate the cube at Re 1000 only")?,
            )),
        }
    }
}

/// Ghia entries treated as misprints (Re, profile, coordinate): see the data files' headers.
pub const MISPRINTS: [(u32, char, f64); 3] = [(3200, 'u', 0.4531), (10000, 'u', 0.5), (400, 'v', 0.9063)];

/// One profile of a reference table (Ghia's or another in the same layout) for one Reynolds
/// number: (coordinate, velocity) pairs.
#[derive(Clone, Debug, Serialize)]
pub struct GhiaProfile {
    pub re: u32,
    pub points: Vec<(f64, f64)>,
    /// Entries left out of the error norms, with the reason.
    pub excluded: Vec<String>,
}

fn parse_table(text: &str, re: u32, which: char, which_re: &str) -> Result<GhiaProfile> {
    let mut lines = text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let header = lines.next().ok_or_else(|| anyhow!("reference table is empty"))?;
    let col = header
        .split(',')
        .position(|h| h.trim() == format!("Re{re}"))
        .ok_or_else(|| anyhow!("{which_re}; no Re {re}"))?;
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
    parse_table(GHIA_U, re, 'u', GHIA_RES)
}

const GHIA_RES: &str = "Ghia et al. tabulate Re 100, 400, 1000, 3200, 5000, 7500, 10000";

/// Ghia's v(x) on y = 0.5 for Reynolds number `re`.
pub fn ghia_v(re: u32) -> Result<GhiaProfile> {
    parse_table(GHIA_V, re, 'v', GHIA_RES)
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

/// The vertical axis of a cavity: y in 2D, z in 3D (the lid is its upper wall).
pub fn vertical_axis(dim: usize) -> usize {
    dim - 1
}

/// Interpolated centre-line profiles, sampled at `coords` (fractions of the side), in lid-speed
/// units: in 2D u(y) at x = L/2 and v(x) at y = L/2; in 3D, in the mid-plane y = L/2, u(z) at
/// x = L/2 and w(x) at z = L/2.
pub fn profiles(p: &Params, s: &Snapshot, lid_speed: f64, coords: &[f64]) -> (Profile, Profile) {
    (line(p, s, lid_speed, coords, true), line(p, s, lid_speed, coords, false))
}

/// One of the two lines of [`profiles`]: u on the vertical centre line (`vertical`), or the
/// second component (v, or w in 3D) on the horizontal one.
fn line(p: &Params, s: &Snapshot, lid_speed: f64, coords: &[f64], vertical: bool) -> Profile {
    let vert = vertical_axis(s.dim);
    let side = |k: usize| p.box_hi[k] as f64;
    let point = |x: f64, z: f64| {
        let mut q = [0.0f64; 3];
        q[0] = x;
        q[vert] = z;
        if s.dim == 3 {
            q[1] = 0.5 * side(1); // the mid-plane
        }
        q
    };
    let (pts, comp): (Vec<[f64; 3]>, usize) = if vertical {
        (coords.iter().map(|&c| point(0.5 * side(0), c * side(vert))).collect(), 0)
    } else {
        (coords.iter().map(|&c| point(c * side(0), 0.5 * side(vert))).collect(), vert)
    };
    let vel = interp::velocity_at(p, s, &pts);
    coords.iter().zip(&vel).map(|(&c, u)| (c, u[comp] / lid_speed)).collect()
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
    errors_against(Reference::Ghia1982, re, su, sv)
}

/// Errors of given profiles (sampled at the reference's stations) against a reference table.
pub fn errors_against(reference: Reference, re: u32, su: &[(f64, f64)], sv: &[(f64, f64)]) -> Result<CavityErrors> {
    let (gu, gv) = reference.tables(re)?;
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
    pub reference: Reference,
    /// Dimension of the runs (2 or 3): names the axes and components.
    pub dim: usize,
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
        Self::against(Reference::Ghia1982, re, 2)
    }

    /// Averages for a run of dimension `dim` compared with `reference` at Reynolds number `re`.
    pub fn against(reference: Reference, re: u32, dim: usize) -> Result<Self> {
        let (tu, tv) = reference.tables(re)?;
        let su: Vec<f64> = tu.points.iter().map(|x| x.0).collect();
        let sv: Vec<f64> = tv.points.iter().map(|x| x.0).collect();
        let fine: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
        Ok(ProfileAverage {
            re,
            reference,
            dim,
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
        let (fu, fv) = profiles(p, s, lid_speed, &self.fine);
        for (a, b) in self.sum_fu.iter_mut().zip(&fu) {
            *a += b.1;
        }
        for (a, b) in self.sum_fv.iter_mut().zip(&fv) {
            *a += b.1;
        }
        self.add_stations(p, s, lid_speed);
    }

    /// Adds a snapshot to the means at the reference's stations only, not to the fine line's
    /// ([`Self::fine`] then leaves it out): what [`Self::errors`] needs, at a fraction of the cost.
    pub fn add_stations(&mut self, p: &Params, s: &Snapshot, lid_speed: f64) {
        let u = line(p, s, lid_speed, &self.stations_u, true);
        let v = line(p, s, lid_speed, &self.stations_v, false);
        for (a, b) in self.sum_u.iter_mut().zip(&u) {
            *a += b.1;
        }
        for (a, b) in self.sum_v.iter_mut().zip(&v) {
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
        errors_against(self.reference, self.re, &u, &v)
    }
}

/// Averaging window of the cavity validation: the last 1 L/U of the run (up to t_end, or to a
/// steady-state stop), sampled at every output time (0.1 L/U in the case files), so the
/// profiles are those of the steady flow rather than one noisy particle snapshot.
pub const AVERAGE_WINDOW: f64 = 1.0;

/// A cavity run with its time-averaged profiles.
pub struct CavityRun {
    pub errors: CavityErrors,
    pub average: ProfileAverage,
    pub result: crate::solver::RunResult,
    pub params: Params,
    /// The error history's rows (`--error-every`), earlier calls' included; empty without one.
    pub history: Vec<ErrorRow>,
}

/// The steady-state tolerance of the case files (1/s): what [`EnergyTrend`]'s rate is judged
/// against when a run has the scene's own test off (`time.steady_tol = 0`).
pub const CASE_STEADY_TOL: f64 = 1e-5;

/// Simulated time over which [`EnergyTrend`] measures the kinetic energy's change (s; 10 L/U
/// in the case files' units).
pub const TREND_WINDOW: f64 = 10.0;

/// How steady a cavity run ended: the kinetic energy at the end and its change over the last
/// [`TREND_WINDOW`] (over the last half of a run shorter than twice that, so that a short run
/// from rest is not measured against its zero start). The Re 10000 target asks for the
/// steady state; this is the figure that says how far from it the compared flow was.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EnergyTrend {
    /// Kinetic energy at the last output (J per metre of depth in 2D, J in 3D).
    pub final_value: f64,
    /// Simulated seconds the change is measured over.
    pub over_s: f64,
    /// E(end) / E(end - over_s) - 1.
    pub relative_change: f64,
    /// relative_change / over_s (1/s).
    pub rate_per_s: f64,
    /// The steady-state test's window at the end (s; [`crate::solver::SteadyWindow`]: the last
    /// tenth of the simulated time, at least the last 10 outputs), and its |dE/dt| / E there
    /// (1/s, the larger of the slopes fitted over the window and over its second half), the
    /// figure to set against `time.steady_tol`. None with 10 outputs or fewer.
    pub window_s: Option<f64>,
    pub window_rate_per_s: Option<f64>,
}

impl EnergyTrend {
    /// From a run's diagnostics (earlier calls' rows included after a resume); None for a run
    /// with fewer than two outputs or no energy.
    pub fn of(history: &[crate::backend::Diagnostics]) -> Option<Self> {
        let last = history.last()?;
        let from = last.t - TREND_WINDOW.min(0.5 * (last.t - history.first()?.t));
        // the latest output at or before the window's start (from >= the first output's time,
        // so there is one)
        let first = history.iter().rev().find(|d| d.t <= from + 1e-9)?;
        let over = last.t - first.t;
        // a zero start, or a non-finite energy (a failed state), has no trend
        if !(over > 0.0
            && first.kinetic_energy > 0.0
            && first.kinetic_energy.is_finite()
            && last.kinetic_energy.is_finite())
        {
            return None;
        }
        let rel = last.kinetic_energy / first.kinetic_energy - 1.0;
        let w = crate::solver::SteadyWindow::of(history).filter(|w| w.rate().is_finite());
        Some(EnergyTrend {
            final_value: last.kinetic_energy,
            over_s: over,
            relative_change: rel,
            rate_per_s: rel / over,
            window_s: w.map(|w| w.span),
            window_rate_per_s: w.map(|w| w.rate()),
        })
    }
}

/// The errors against the reference at regular times during a run (`sphgpu validate
/// --error-every S`): at every multiple T of `every`, from the profiles averaged over the
/// [`AVERAGE_WINDOW`] before T, as the validation's final comparison is. Written to `path` (CSV)
/// after each row, so a run stopped early keeps its rows; a resumed run keeps the rows up to
/// its checkpoint and appends.
#[derive(Clone, Debug)]
pub struct ErrorHistory {
    /// Interval in simulated seconds: at least [`AVERAGE_WINDOW`] and a whole number of output
    /// intervals ([`ErrorHistory::check`]).
    pub every: f64,
    pub path: std::path::PathBuf,
    /// Resuming from a checkpoint at this time: the file's rows up to it are kept.
    pub resumed_at: Option<f64>,
}

/// One row of an [`ErrorHistory`].
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorRow {
    pub t: f64,
    pub step: u64,
    pub rms_u: f64,
    pub max_u: f64,
    pub rms_v: f64,
    pub max_v: f64,
    /// Snapshots averaged (the outputs in the window; fewer right after a resume).
    pub samples: usize,
    pub kinetic_energy: f64,
}

const HISTORY_HEADER: &str = "t,step,rms_u,max_u,rms_v,max_v,samples,kinetic_energy";

impl ErrorRow {
    fn csv(&self) -> String {
        format!(
            "{:.6},{},{:.6e},{:.6e},{:.6e},{:.6e},{},{:.9e}",
            self.t, self.step, self.rms_u, self.max_u, self.rms_v, self.max_v, self.samples, self.kinetic_energy
        )
    }
}

impl ErrorHistory {
    /// Checks the interval against the scene's output interval (s): a clear error, naming the
    /// fix, when the rows could not be taken as asked.
    pub fn check(every: f64, output_interval: f64) -> Result<()> {
        if !every.is_finite() || every < AVERAGE_WINDOW - 1e-9 {
            bail!(
                "--error-every {every}: give an interval of at least the averaging window, {AVERAGE_WINDOW} s of simulated time \
                 (each row averages the profiles over the {AVERAGE_WINDOW} s before it), e.g. --error-every 10"
            );
        }
        let k = every / output_interval;
        if (k - k.round()).abs() > 1e-6 * k.max(1.0) {
            let near = format!("{:.9}", k.round().max(1.0) * output_interval);
            bail!(
                "--error-every {every}: not a whole number of output intervals ({output_interval} s, output.interval): \
                 give a multiple of it, e.g. --error-every {}",
                near.trim_end_matches('0').trim_end_matches('.')
            );
        }
        Ok(())
    }

    /// The rows of an existing history file up to `t` (inclusive), for a resumed run; none when
    /// the file is absent. A file that is not such a history is an error, not overwritten.
    pub fn read_until(path: &Path, t: f64) -> Result<Vec<ErrorRow>> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(anyhow!("reading {}: {e}", path.display())),
        };
        let mut lines = text.lines();
        if lines.next().map(str::trim) != Some(HISTORY_HEADER) {
            bail!(
                "{} is not an error history of this version (its first line is not `{HISTORY_HEADER}`): move it away or give another --out",
                path.display()
            );
        }
        let mut rows = Vec::new();
        for (i, l) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let f: Vec<&str> = l.split(',').collect();
            let bad = || anyhow!("{} line {}: not a row of `{HISTORY_HEADER}`: `{l}`", path.display(), i + 2);
            if f.len() != 8 {
                return Err(bad());
            }
            let num = |k: usize| f[k].trim().parse::<f64>().map_err(|_| bad());
            let row = ErrorRow {
                t: num(0)?,
                step: f[1].trim().parse().map_err(|_| bad())?,
                rms_u: num(2)?,
                max_u: num(3)?,
                rms_v: num(4)?,
                max_v: num(5)?,
                samples: f[6].trim().parse().map_err(|_| bad())?,
                kinetic_energy: num(7)?,
            };
            if row.t <= t + 1e-9 {
                rows.push(row);
            }
        }
        Ok(rows)
    }

    fn write(&self, rows: &[ErrorRow]) -> Result<()> {
        let mut text = String::from(HISTORY_HEADER);
        text.push('\n');
        for r in rows {
            text.push_str(&r.csv());
            text.push('\n');
        }
        output::write_atomic(&self.path, text.as_bytes())
    }
}

/// Run a cavity scene and compare the profiles averaged over the last [`AVERAGE_WINDOW`] with Ghia.
pub fn run_case(scene: &crate::scene::Scene, opts: &crate::solver::RunOptions, re: u32) -> Result<CavityRun> {
    run_case_against(scene, opts, re, Reference::Ghia1982, None)
}

/// [`run_case`] against a given reference table (the scene's dimension picks the lines), with
/// an optional error history.
pub fn run_case_against(
    scene: &crate::scene::Scene,
    opts: &crate::solver::RunOptions,
    re: u32,
    reference: Reference,
    history: Option<&ErrorHistory>,
) -> Result<CavityRun> {
    let set = crate::setup::particles(scene)?;
    let params = crate::setup::params(scene, set.len())?;
    let lid = scene.max_wall_speed();
    let mut avg = ProfileAverage::against(reference, re, scene.dim as usize)?;
    // the outputs of the last AVERAGE_WINDOW before the run's end, which is t_end or, with a
    // steady-state stop, earlier: the snapshots of the last window's outputs are kept
    let t0 = scene.time.t_end - AVERAGE_WINDOW;
    let early_stop = scene.time.steady_tol > 0.0;
    let keep = (AVERAGE_WINDOW / scene.output_interval()).ceil().min(1e6) as usize + 2;
    let mut recent: std::collections::VecDeque<(f64, crate::backend::Snapshot)> = Default::default();
    let mut rows = match history.and_then(|h| h.resumed_at.map(|t| (h, t))) {
        Some((h, t)) => ErrorHistory::read_until(&h.path, t)?,
        None => Vec::new(),
    };
    // the file is (re)written at the first output, once the run has made its folder: a fresh
    // run's starts empty, a resumed one's drops the rows past its checkpoint
    let mut started = false;
    let tol = 1e-6 * scene.output_interval();
    // each history row's window starts from an empty average (the tables parsed once, in avg)
    let empty = avg.clone();
    let mut window = empty.clone();
    let result = crate::solver::run_observed(scene, opts, |d, be| {
        if let (Some(h), false) = (history, started) {
            h.write(&rows)?;
            started = true;
        }
        let final_window = early_stop || d.t >= t0 - 1e-9;
        // the next history time at or after this output (never t = 0)
        let next = history.map(|h| ((d.t - tol) / h.every).ceil().max(1.0) * h.every);
        let in_history = next.is_some_and(|tk| d.t >= tk - AVERAGE_WINDOW - tol);
        if !final_window && !in_history {
            return Ok(());
        }
        let snap = be.snapshot()?;
        if let (Some(h), Some(tk)) = (history, next) {
            if in_history {
                window.add_stations(&params, &snap, lid);
            }
            if (d.t - tk).abs() <= tol {
                // a void at a station makes the figures NaN here, not the run an error: the
                // watchdog and the final comparison judge the run
                let e = window.errors().ok();
                let pick = |f: fn(&CavityErrors) -> f64| e.as_ref().map_or(f64::NAN, f);
                rows.push(ErrorRow {
                    t: d.t,
                    step: d.step,
                    rms_u: pick(|e| e.rms_u),
                    max_u: pick(|e| e.max_u),
                    rms_v: pick(|e| e.rms_v),
                    max_v: pick(|e| e.max_v),
                    samples: window.samples,
                    kinetic_energy: d.kinetic_energy,
                });
                h.write(&rows)?;
                window = empty.clone();
                if d.t >= tk + h.every - AVERAGE_WINDOW - tol {
                    // this output opens the next window too (every = the window)
                    window.add_stations(&params, &snap, lid);
                }
            }
        }
        if final_window {
            recent.push_back((d.t, snap));
            if recent.len() > keep {
                recent.pop_front();
            }
        }
        Ok(())
    })?;
    let t_last = result.history.last().map_or(scene.time.t_end, |d| d.t);
    for (t, s) in &recent {
        if *t >= t_last - AVERAGE_WINDOW - 1e-9 {
            avg.add(&params, s, lid);
        }
    }
    if avg.samples == 0 {
        avg.add(&params, &result.last, lid);
    }
    Ok(CavityRun { errors: avg.errors()?, average: avg, result, params, history: rows })
}

/// Draws an error history (RMS and max of both profiles against time) as a PNG.
pub fn write_history_chart(path: &Path, rows: &[ErrorRow], dim: usize, re: u32, bound: f64) -> Result<()> {
    let c = if dim == 3 { "w" } else { "v" };
    let series = |label: String, f: fn(&ErrorRow) -> f64, style| plots::Series {
        label,
        points: rows.iter().map(|r| (r.t, f(r))).collect(),
        style,
    };
    let t_max = rows.iter().map(|r| r.t).fold(0.0f64, f64::max);
    let mut chart = plots::Chart {
        title: format!("cavity Re {re}: error against the reference during the run"),
        x_label: "t (s = L/U)".into(),
        y_label: "error / U".into(),
        log_x: false,
        log_y: true,
        x_range: None,
        y_range: None,
        series: vec![
            series("RMS u".into(), |r| r.rms_u, plots::Style::Line),
            series(format!("RMS {c}"), |r| r.rms_v, plots::Style::Line),
            series("max u".into(), |r| r.max_u, plots::Style::Dashed),
            series(format!("max {c}"), |r| r.max_v, plots::Style::Dashed),
            plots::Series {
                label: format!("RMS bound {bound}"),
                points: vec![(0.0, bound), (t_max, bound)],
                style: plots::Style::Dashed,
            },
        ],
        legend: plots::Legend::UpperRight,
    };
    chart.legend = plots::quiet_corner(&chart)?;
    plots::line_chart(path, &chart)
}

/// Write the profile CSV (fine sampling) and the Figure-5 style PNG against Ghia's points.
pub fn write_profiles(dir: &Path, avg: &ProfileAverage, label: &str) -> Result<()> {
    let re = avg.re;
    let (u, v) = avg.fine();
    let rows: Vec<Vec<f64>> = u.iter().zip(&v).map(|(a, b)| vec![a.0, a.1, b.1]).collect();
    let three = avg.dim == 3;
    let header: [&str; 3] =
        if three { ["coord", "u_at_x0.5_y0.5", "w_at_z0.5_y0.5"] } else { ["coord", "u_at_x0.5", "v_at_y0.5"] };
    output::write_atomic(&dir.join("profiles.csv"), csv::table(&header, &rows).as_bytes())?;
    let (gu, gv) = avg.reference.tables(re)?;
    let (vert, comp) = if three { ("z", "w") } else { ("y", "v") };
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
            plots::Series { label: avg.reference.label().into(), points: ghia, style: plots::Style::Points },
        ],
        legend,
    };
    // u(y) is drawn with y vertical, as in Ghia's and the paper's figures
    let plane = if three { ", y = 0.5" } else { "" };
    let cu = chart(
        &format!("u on x = 0.5{plane}, Re = {re}"),
        "u / U",
        &format!("{vert} / L"),
        u.iter().map(|&(c, x)| (x, c)).collect(),
        gu.points.iter().map(|&(c, x)| (x, c)).collect(),
        plots::Legend::LowerRight,
    );
    let cv = chart(
        &format!("{comp} on {vert} = 0.5{plane}, Re = {re}"),
        "x / L",
        &format!("{comp} / U"),
        v,
        gv.points.clone(),
        plots::Legend::LowerLeft,
    );
    plots::panels(&dir.join("profiles.png"), &[cu, cv])
}

/// The paper's Figure 4: the velocity field projected onto a regular `n` x `n` grid by SPH
/// interpolation (ghosts included), drawn as a speed colour map with arrows every few cells.
/// In 3D the grid lies in the mid-plane y = L/2 (x horizontal, z vertical).
pub fn write_field_map(dir: &Path, p: &Params, s: &Snapshot, lid_speed: f64, n: usize, title: &str) -> Result<()> {
    let vert = vertical_axis(s.dim);
    let lx = p.box_hi[0] as f64;
    let ly = p.box_hi[vert] as f64;
    let pts: Vec<[f64; 3]> = (0..n * n)
        .map(|k| {
            let (ix, iy) = (k % n, k / n);
            let mut q = [(ix as f64 + 0.5) * lx / n as f64, 0.5 * p.box_hi[1] as f64, 0.5 * p.box_hi[2] as f64];
            q[vert] = (iy as f64 + 0.5) * ly / n as f64;
            q
        })
        .collect();
    let v = interp::velocity_at(p, s, &pts);
    let speed: Vec<f64> = v.iter().map(|u| (u[0] * u[0] + u[vert] * u[vert]).sqrt() / lid_speed).collect();
    let step = (n / 17).max(1);
    let arrows: Vec<(f64, f64, f64, f64)> = (0..n * n)
        .filter(|k| (k % n) % step == step / 2 && (k / n) % step == step / 2)
        .filter(|&k| v[k][0].is_finite() && v[k][vert].is_finite())
        .map(|k| (pts[k][0], pts[k][vert], v[k][0], v[k][vert]))
        .collect();
    plots::field_map(&dir.join("field.png"), title, n, n, [0.0, lx, 0.0, ly], &speed, "|u| / U", &arrows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The energy trend of a long run is measured over the last 10 s from the output at or
    /// before that time; a short run over its last half; a run from rest with one output, or
    /// none, has none.
    #[test]
    fn energy_trend_over_the_last_ten_seconds_or_half_a_short_run() {
        use crate::backend::Diagnostics;
        let h = |s: &[(f64, f64)]| -> Vec<Diagnostics> {
            s.iter().map(|&(t, e)| Diagnostics { t, kinetic_energy: e, ..Default::default() }).collect()
        };
        // 0 .. 400 s every 5 s, E = 1 - exp(-t/160): the 512^2 Re 10000 run's shape
        let long: Vec<(f64, f64)> = (0..=80).map(|k| (5.0 * k as f64, 1.0 - (-5.0 * k as f64 / 160.0).exp())).collect();
        let e = EnergyTrend::of(&h(&long)).unwrap();
        let want = (1.0 - (-400.0f64 / 160.0).exp()) / (1.0 - (-390.0f64 / 160.0).exp()) - 1.0;
        assert_eq!((e.over_s, e.final_value), (10.0, long[80].1));
        assert!((e.relative_change - want).abs() < 1e-12 && (e.rate_per_s - want / 10.0).abs() < 1e-13, "{e:?}");
        // the steady-state test's window: 10 outputs (50 s; a tenth of the run is 40 s), where the
        // fitted slope is dE/dt at the window's middle, 375 s, to a fraction of a percent
        let rate = (-375.0f64 / 160.0).exp() / 160.0 / long[80].1;
        assert_eq!(e.window_s, Some(50.0));
        let r = e.window_rate_per_s.unwrap();
        assert!((r / rate - 1.0).abs() < 3e-3, "fitted {r:e} against {rate:e}");
        // 0 .. 4 s: over 2 to 4 s, not against the zero start
        let short = [(0.0, 0.0), (1.0, 0.5), (2.0, 1.0), (3.0, 1.2), (4.0, 1.5)];
        let e = EnergyTrend::of(&h(&short)).unwrap();
        assert_eq!((e.over_s, e.relative_change), (2.0, 0.5));
        assert_eq!(EnergyTrend::of(&h(&[(0.0, 0.0)])), None);
        assert_eq!(EnergyTrend::of(&h(&[(0.0, 0.0), (1.0, 0.3)])), None, "measured from a zero energy");
        assert_eq!(EnergyTrend::of(&[]), None);
        assert_eq!(EnergyTrend::of(&h(&[(0.0, 0.1), (1.0, 0.2), (2.0, f64::NAN)])), None, "a non-finite energy");
    }

    /// An error history's rows survive the round trip through its file; a resume keeps the rows
    /// up to its time; a file that is not a history is refused by name, not overwritten.
    #[test]
    fn error_history_file_round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("sphgpu-error-history-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let h = ErrorHistory { every: 5.0, path: dir.join("error_history.csv"), resumed_at: None };
        let row = |t: f64| ErrorRow {
            t,
            step: (t * 1000.0) as u64,
            rms_u: 0.05 / t,
            max_u: 0.1 / t,
            rms_v: 0.04 / t,
            max_v: f64::NAN,
            samples: 11,
            kinetic_energy: 0.03 * t,
        };
        let rows = [row(5.0), row(10.0), row(15.0)];
        h.write(&rows).unwrap();
        let back = ErrorHistory::read_until(&h.path, 10.0).unwrap();
        assert_eq!(back.len(), 2, "rows up to the resume time only");
        for (a, b) in back.iter().zip(&rows) {
            assert_eq!((a.t, a.step, a.samples), (b.t, b.step, b.samples));
            for (x, y) in
                [(a.rms_u, b.rms_u), (a.max_u, b.max_u), (a.rms_v, b.rms_v), (a.kinetic_energy, b.kinetic_energy)]
            {
                assert!((x - y).abs() <= 1e-6 * y.abs(), "{x} against {y}");
            }
            assert!(a.max_v.is_nan(), "a NaN (a void at a station) stays NaN");
        }
        assert!(ErrorHistory::read_until(&dir.join("absent.csv"), 10.0).unwrap().is_empty());
        std::fs::write(dir.join("other.csv"), "t,rms\n1,2\n").unwrap();
        let e = ErrorHistory::read_until(&dir.join("other.csv"), 10.0).unwrap_err().to_string();
        assert!(e.contains("is not an error history") && e.contains("other.csv"), "{e}");
        std::fs::write(dir.join("cut.csv"), format!("{HISTORY_HEADER}\n5.0,5000,0.1\n")).unwrap();
        let e = ErrorHistory::read_until(&dir.join("cut.csv"), 10.0).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(ErrorHistory::check(5.0, 0.1).is_ok());
        assert!(ErrorHistory::check(0.5, 0.1).is_err());
        assert!(ErrorHistory::check(f64::INFINITY, 0.1).is_err());
        assert!(ErrorHistory::check(5.05, 0.1).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
