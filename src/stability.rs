//! `sphgpu stability`: where weakly-compressible SPH fails. Sweeps the lid-driven cavity over
//! time step (as a multiple of the stability limit), sound speed (as a multiple of the lid
//! speed), Reynolds number and resolution, and classifies each run as stable or failed at step k
//! with the watchdog's mode (non-finite value, density deviation, velocity blow-up, wall
//! penetration). Writes a CSV, one PNG map per Re and resolution, and a JSON record.

use crate::backend::BackendOptions;
use crate::output::{self, csv, plots};
use crate::physics::timestep::{self, Limits};
use crate::scene::Scene;
use crate::solver::{self, watchdog::RunFailure, RunOptions};
use anyhow::Result;
use serde::Serialize;
use std::path::Path;

/// The sweep.
#[derive(Clone, Debug)]
pub struct StabilityConfig {
    pub dt_factors: Vec<f64>,
    pub c_over_u: Vec<f64>,
    pub reynolds: Vec<f64>,
    pub resolutions: Vec<u32>,
    /// Simulated time of each run (s = L/U).
    pub t_end: f64,
    /// Particle-shifting coefficient (0 = off): the remedy under test.
    pub shifting: f64,
    pub backend: BackendOptions,
}

#[derive(Clone, Debug, Serialize)]
pub struct StabilityRow {
    pub re: f64,
    pub resolution: u32,
    pub c_over_u: f64,
    pub dt_factor: f64,
    pub dt: f64,
    pub shifting: f64,
    /// "stable" or the failure mode.
    pub outcome: String,
    pub failed_step: Option<u64>,
    pub steps: u64,
    pub ms_per_step: f64,
    pub max_density_dev: f64,
}

/// Run one point of the map.
pub fn point(cfg: &StabilityConfig, re: f64, res: u32, c: f64, f: f64) -> Result<StabilityRow> {
    let base = Scene::default_cavity();
    let nu = 1.0 / re; // U = L = rho = 1
    let h = base.domain.size[0] / res as f64 * base.particles.h_over_dr;
    let limit = timestep::candidates(&Limits::default(), h, c, 1.0, nu, 0.0).min();
    let dt = f * limit;
    let scene = base.with_overrides(&[
        format!("particles.resolution={res}"),
        format!("phase.0.viscosity={nu}"),
        format!("eos.sound_speed={c}"),
        format!("time.dt={dt}"),
        "time.unchecked_dt=true".into(),
        format!("time.t_end={}", cfg.t_end),
        "time.steady_tol=0".into(),
        format!("output.interval={}", cfg.t_end / 4.0),
        format!("particles.shifting={}", cfg.shifting),
    ])?;
    let opts = RunOptions { out_dir: None, backend: cfg.backend, quiet: true, ..Default::default() };
    let row = |outcome: String, failed: Option<u64>, steps: u64, ms: f64, dev: f64| StabilityRow {
        re,
        resolution: res,
        c_over_u: c,
        dt_factor: f,
        dt,
        shifting: cfg.shifting,
        outcome,
        failed_step: failed,
        steps,
        ms_per_step: ms,
        max_density_dev: dev,
    };
    match solver::run(&scene, &opts) {
        Ok(r) => {
            let dev = r.history.iter().map(|d| d.max_density_dev).fold(0.0, f64::max);
            Ok(row("stable".into(), None, r.summary.steps, r.summary.ms_per_step, dev))
        }
        Err(e) => match e.downcast_ref::<RunFailure>() {
            Some(f) => Ok(row(f.mode.name().into(), Some(f.step), f.step, f64::NAN, f64::NAN)),
            None => Err(e),
        },
    }
}

pub fn run(cfg: &StabilityConfig, quiet: bool) -> Result<Vec<StabilityRow>> {
    let mut rows = Vec::new();
    for &re in &cfg.reynolds {
        for &res in &cfg.resolutions {
            for &c in &cfg.c_over_u {
                for &f in &cfg.dt_factors {
                    let r = point(cfg, re, res, c, f)?;
                    if !quiet {
                        println!(
                            "Re {:<6} N {:<4}^2 c/U {:<4} dt/limit {:<4} -> {}{}",
                            re,
                            res,
                            c,
                            f,
                            r.outcome,
                            r.failed_step.map_or(String::new(), |s| format!(" at step {s}"))
                        );
                    }
                    rows.push(r);
                }
            }
        }
    }
    Ok(rows)
}

fn class(outcome: &str) -> u32 {
    match outcome {
        "stable" => 0,
        "non-finite value" => 1,
        "density deviation" => 2,
        "velocity blow-up" => 3,
        _ => 4,
    }
}

/// CSV, JSON and one map per (Re, resolution): x = dt / limit, y = c / U, colour = outcome.
pub fn write_outputs(dir: &Path, cfg: &StabilityConfig, rows: &[StabilityRow]) -> Result<()> {
    output::prepare_dir(dir)?;
    let tag = if cfg.shifting > 0.0 { format!("_shift{}", cfg.shifting) } else { String::new() };
    let table: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            vec![
                r.re,
                r.resolution as f64,
                r.c_over_u,
                r.dt_factor,
                r.dt,
                class(&r.outcome) as f64,
                r.failed_step.map_or(-1.0, |s| s as f64),
                r.ms_per_step,
                r.max_density_dev,
            ]
        })
        .collect();
    output::write_atomic(
        &dir.join(format!("stability{tag}.csv")),
        csv::table(
            &[
                "re",
                "resolution",
                "c_over_u",
                "dt_over_limit",
                "dt",
                "outcome_class",
                "failed_step",
                "ms_per_step",
                "max_density_dev",
            ],
            &table,
        )
        .as_bytes(),
    )?;
    output::write_atomic(&dir.join(format!("stability{tag}.json")), serde_json::to_string_pretty(rows)?.as_bytes())?;
    let labels = ["stable", "non-finite", "density deviation", "velocity blow-up", "wall penetration"];
    for &re in &cfg.reynolds {
        for &res in &cfg.resolutions {
            let pts: Vec<(f64, f64, u32)> = rows
                .iter()
                .filter(|r| r.re == re && r.resolution == res)
                .map(|r| (r.dt_factor.log2(), r.c_over_u.log2(), class(&r.outcome)))
                .collect();
            let (x0, x1) = (
                cfg.dt_factors.iter().cloned().fold(f64::INFINITY, f64::min).log2() - 0.5,
                cfg.dt_factors.iter().cloned().fold(0.0, f64::max).log2() + 0.5,
            );
            let (y0, y1) = (
                cfg.c_over_u.iter().cloned().fold(f64::INFINITY, f64::min).log2() - 0.5,
                cfg.c_over_u.iter().cloned().fold(0.0, f64::max).log2() + 0.5,
            );
            plots::scatter_classes(
                &dir.join(format!("stability_re{re}_n{res}{tag}.png")),
                &format!("cavity Re {re}, {res}^2: x = log2(dt/limit), y = log2(c/U)"),
                [x0, x1, y0, y1],
                &pts,
                &labels,
            )?;
        }
    }
    Ok(())
}
