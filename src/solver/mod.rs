//! The run loop: scene -> particles -> backend -> output times -> files.
//!
//! One step (both backends), kick-drift-kick leapfrog (velocity Verlet), one force evaluation:
//! 1. kick + drift:   v += dt/2 a;  x += dt v          (particles crossing a wall are reflected and counted)
//! 2. sort:           cell hash, sort by cell, reorder x, v, id
//! 3. cell ranges:    start/end of every cell in the sorted order
//! 4. density:        sigma_i = sum_j W_ij (ghost images included), rho = m sigma, p = Tait(rho)
//! 5. forces:         Hu & Adams pressure + viscous forces, + gravity -> a
//! 6. kick:           v += dt/2 a
//! 7. reductions:     max |v|, max |a| -> next adaptive dt

pub mod watchdog;

use crate::backend::{self, Backend, BackendOptions, Diagnostics, Snapshot, Stepping};
use crate::output::{self, csv, report::RunSummary, vtk};
use crate::physics::timestep::{self, Limits};
use crate::scene::Scene;
use crate::setup;
use anyhow::{bail, Result};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

/// How to run a scene.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output folder; None = write nothing.
    pub out_dir: Option<PathBuf>,
    pub backend: BackendOptions,
    /// No progress bar, no summary lines.
    pub quiet: bool,
    /// Print per-stage timers at the end.
    pub verbose: bool,
    /// Write `checkpoint.bin` every this many simulated seconds (at output times); 0 = only on
    /// Ctrl-C.
    pub checkpoint_every: f64,
    /// Continue from this checkpoint instead of the scene's initial state.
    pub resume: Option<(crate::backend::Checkpoint, crate::output::checkpoint::RunMeta)>,
    /// The command that continues this run from its checkpoint, named in the interrupt and
    /// failure messages; None = `sphgpu run --resume DIR`.
    pub continue_with: Option<String>,
    /// The `--set` overrides that made the scene (a resumed run: its checkpoint's, then this
    /// call's), kept in checkpoints so a resumed run's record names all of them.
    pub overrides: Vec<String>,
    /// A validation's `--error-every` (s; 0 = none): not used by the run loop, kept in its
    /// checkpoints so that a resumed validation goes on writing its error history.
    pub error_every: f64,
}

/// Progress lines for a run whose stderr is not a terminal: one at the first output time that
/// comes at least `every` seconds of wall time after the last line (the first after `every` s).
/// `SPHGPU_PROGRESS_SECONDS` sets `every` (default 60; 0 = a line at every output time).
#[derive(Clone, Debug)]
pub struct ProgressLog {
    pub every: f64,
    last: f64,
}

impl ProgressLog {
    pub fn new(every: f64) -> Self {
        Self { every, last: 0.0 }
    }

    /// `SPHGPU_PROGRESS_SECONDS`, or 60 s when unset or not a number >= 0.
    pub fn from_env() -> Self {
        let every = std::env::var("SPHGPU_PROGRESS_SECONDS")
            .ok()
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite() && *v >= 0.0)
            .unwrap_or(60.0);
        Self::new(every)
    }

    /// The line for an output at simulated time `t` of a run from `t0` to `t_end` (s), at
    /// step `step`, `wall` s after the loop started, having taken `steps` steps since; None
    /// when it is not yet time for one.
    pub fn line(&mut self, t0: f64, t: f64, t_end: f64, step: u64, wall: f64, steps: u64) -> Option<String> {
        if wall - self.last < self.every {
            return None;
        }
        self.last = wall;
        let done = ((t - t0) / (t_end - t0).max(1e-300)).clamp(0.0, 1.0);
        let eta = if done > 0.0 { wall * (1.0 - done) / done } else { f64::NAN };
        Some(format!(
            "sphgpu: t = {t:.6} of {t_end:.6} s ({:.1}%), step {step}, {:.0} steps/s, elapsed {}, eta {}",
            100.0 * (t / t_end.max(1e-300)).clamp(0.0, 1.0),
            steps as f64 / wall.max(1e-9),
            clock(wall),
            clock(eta)
        ))
    }

    fn tick(&mut self, t0: f64, t: f64, t_end: f64, step: u64, wall: f64, steps: u64) {
        if let Some(l) = self.line(t0, t, t_end, step, wall, steps) {
            eprintln!("{l}");
        }
    }
}

/// Seconds as h:mm:ss ("?" when not finite).
fn clock(s: f64) -> String {
    if !s.is_finite() || s < 0.0 {
        return "?".into();
    }
    let s = s.round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// Set by the Ctrl-C handler (`cli`); the run loop checks it every [`CHECK_STEPS`] steps.
pub static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Steps between checks of [`INTERRUPTED`].
pub const CHECK_STEPS: u64 = 200;

/// The error a Ctrl-C'd run returns (after writing its checkpoint); `main` exits with 130.
#[derive(Debug)]
pub struct Interrupted(pub String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}

/// What a run produced.
pub struct RunResult {
    pub history: Vec<Diagnostics>,
    pub last: Snapshot,
    pub summary: RunSummary,
}

/// Time-stepping control of a scene.
pub fn stepping(scene: &Scene) -> Stepping {
    let rho_min = scene.phases.iter().map(|p| p.density).fold(f64::INFINITY, f64::min);
    Stepping {
        dt_fixed: scene.time.dt,
        limits: Limits { cfl: scene.time.cfl, ..Limits::default() },
        c0: scene.max_sound_speed(),
        dt_surface: timestep::surface_tension_limit(scene.h(), rho_min, scene.surface_tension.coefficient),
    }
}

/// The fewest outputs over which the steady-state test fits dE/dt (the first check comes at the
/// output after them).
pub const STEADY_WINDOW: usize = 10;

/// The share of the simulated time over which the steady-state test fits dE/dt, when that is
/// longer than [`STEADY_WINDOW`] outputs.
pub const STEADY_WINDOW_SHARE: f64 = 0.1;

/// Least-squares slope of y against x (NaN for fewer than two distinct x). Shared by the
/// steady-state test and the validations' fits (`validate::analytic` re-exports it).
pub fn least_squares_slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

/// The steady-state test at an output time: Some(the stop reason) when the relative rate of
/// change of the kinetic energy, |dE/dt| / E, is below the scene's `time.steady_tol`, with dE/dt
/// the least-squares slope over a window and over the window's second half (both must pass). The
/// window is the last tenth of the simulated time ([`STEADY_WINDOW_SHARE`]), and at least the
/// last [`STEADY_WINDOW`] outputs.
/// Why so long: a flow that changes on a time scale of hundreds of L/U pauses for a while. The
/// Re 10000 cavity at 512^2, still gaining 1.2e-4 per s (a least-squares slope over its last
/// 56 L/U), once had a secant of 8.6e-6 1/s over its last 10 outputs (1 L/U) and was stopped as
/// steady at 563 L/U (session 24, docs/validation.md). Before that, a two-sample rate of
/// 9e-6 1/s stopped it at 118 L/U.
pub fn steady_state(scene: &Scene, history: &[Diagnostics]) -> Option<String> {
    if !(scene.time.steady_tol > 0.0) {
        return None;
    }
    let w = SteadyWindow::of(history)?;
    let tol = scene.time.steady_tol;
    (w.rate_full < tol && w.rate_half < tol).then(|| {
        format!(
            "steady state: |dE/dt|/E = {:.2e} 1/s < {tol:.1e}, the least-squares slope over the last {:.4} s ({} outputs) and over its second half (to t = {:.4} s)",
            w.rate(),
            w.span,
            w.outputs,
            history[history.len() - 1].t
        )
    })
}

/// What the steady-state test measures at the last output of `history`: |dE/dt| / E fitted over
/// its window and over the window's second half.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SteadyWindow {
    /// The window's length (s): the last tenth of the simulated time, at least the last
    /// [`STEADY_WINDOW`] outputs.
    pub span: f64,
    /// Output intervals in the window.
    pub outputs: usize,
    /// |dE/dt| / E over the window and over its second half (1/s).
    pub rate_full: f64,
    pub rate_half: f64,
}

impl SteadyWindow {
    /// None before [`STEADY_WINDOW`] + 1 outputs, or with no positive energy at the end.
    pub fn of(history: &[Diagnostics]) -> Option<Self> {
        let n = history.len();
        if n <= STEADY_WINDOW {
            return None;
        }
        let d = &history[n - 1];
        if !(d.kinetic_energy > 0.0) {
            return None;
        }
        let span = (d.t - history[n - 1 - STEADY_WINDOW].t).max(STEADY_WINDOW_SHARE * (d.t - history[0].t));
        let from = |w: f64| history.partition_point(|p| p.t < d.t - w - 1e-9 * w);
        let (full, half) = (&history[from(span)..], &history[from(0.5 * span)..]);
        if half.len() < 3 {
            return None;
        }
        let rel = |h: &[Diagnostics]| {
            let (t, e): (Vec<f64>, Vec<f64>) = h.iter().map(|p| (p.t, p.kinetic_energy)).unzip();
            least_squares_slope(&t, &e).abs() / d.kinetic_energy
        };
        Some(SteadyWindow { span, outputs: full.len() - 1, rate_full: rel(full), rate_half: rel(half) })
    }

    /// The larger of the two rates (NaN if either is).
    pub fn rate(&self) -> f64 {
        if self.rate_full.is_nan() || self.rate_half.is_nan() {
            f64::NAN
        } else {
            self.rate_full.max(self.rate_half)
        }
    }
}

/// Reject a fixed time step above the stability limits before running.
pub fn check_fixed_dt(scene: &Scene) -> Result<()> {
    if scene.time.dt <= 0.0 || scene.time.unchecked_dt {
        return Ok(());
    }
    let umax = scene.velocity_scale();
    let nu = scene.phases.iter().map(|p| p.viscosity / p.density).fold(0.0, f64::max);
    let mut c = timestep::candidates(&Limits::default(), scene.h(), scene.max_sound_speed(), umax, nu, 0.0);
    c.force = c.force.min(stepping(scene).dt_surface);
    if scene.time.dt > 2.0 * c.min() {
        bail!(
            "time.dt = {:e} s is {:.1}x the {} limit {:.3e} s: the run would blow up; lower dt or set time.dt = 0 (adaptive)",
            scene.time.dt,
            scene.time.dt / c.min(),
            c.binding(),
            c.min()
        );
    }
    Ok(())
}

/// Build the backend for a scene (validated here).
pub fn build(scene: &Scene, opts: &BackendOptions) -> Result<Box<dyn Backend>> {
    scene.validate()?;
    check_fixed_dt(scene)?;
    let set = setup::particles(scene)?;
    let params = setup::params(scene, set.len())?;
    backend::create(opts, &params, &set, stepping(scene))
}

/// Run a scene to its end time (or to steady state) and write the outputs.
pub fn run(scene: &Scene, opts: &RunOptions) -> Result<RunResult> {
    run_observed(scene, opts, |_, _| Ok(()))
}

/// [`run`], calling `observe(diagnostics, backend)` at every output time (t = 0 included), e.g.
/// to sample fields for time averages. A resumed run does not observe its restored state: the
/// backend's densities are those of its start until the next step.
pub fn run_observed(
    scene: &Scene,
    opts: &RunOptions,
    mut observe: impl FnMut(&Diagnostics, &mut dyn Backend) -> Result<()>,
) -> Result<RunResult> {
    // build first, so a scene or device error leaves no empty output folder behind
    let mut be = build(scene, &opts.backend)?;
    if let Some(dir) = &opts.out_dir {
        output::prepare_dir(dir)?;
    }
    let info = be.info();
    let interval = scene.output_interval();
    let t_end = scene.time.t_end;
    let n_out = (t_end / interval - 1e-9).ceil() as usize;
    let show = !opts.quiet && std::io::stderr().is_terminal();
    let bar = if show {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {percent:>3}% t={msg} elapsed {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    // without a terminal (a batch job, nohup, a pipe) a plain progress line now and then instead
    let mut log = (!opts.quiet && !show).then(ProgressLog::from_env);
    if !opts.quiet {
        eprintln!(
            "sphgpu: {} ({}D, {} particles, h = {:.5} m) on {} [{}]",
            scene.name,
            scene.dim,
            be.diagnostics()?.particles,
            scene.h(),
            info.kind,
            info.device
        );
    }
    let scene_toml = toml::to_string(scene)?;
    let continue_cmd = |dir: &std::path::Path| -> String {
        opts.continue_with.clone().unwrap_or_else(|| format!("sphgpu run --resume {}", dir.display()))
    };
    // wall_base: the wall time it took to reach the start state, which the wall-clock column of
    // diagnostics.csv and the summary's total go on from (a resumed run: its checkpoint's; older
    // checkpoints hold none, so the last row kept stands in)
    let (k0, mut frames, mut history, wall_base) = match &opts.resume {
        Some((c, meta)) => {
            be.restore(c)?;
            // keep the diagnostics rows written up to the checkpoint
            let old = opts
                .out_dir
                .as_ref()
                .and_then(|d| std::fs::read_to_string(d.join("diagnostics.csv")).ok())
                .map(|t| csv::parse_diagnostics(&t))
                .unwrap_or_default();
            let mut h: Vec<Diagnostics> = old.into_iter().filter(|d| d.t <= c.t + 1e-12).collect();
            let wall_base = if meta.wall_s > 0.0 { meta.wall_s } else { h.last().map_or(0.0, |d| d.wall_s) };
            if c.step > 0 && wall_base == 0.0 {
                eprintln!(
                    "sphgpu: this resumed run's checkpoint (written by an older sphgpu) and diagnostics.csv hold no wall time of the earlier calls: the summary's total_wall_seconds counts this call only"
                );
            }
            if h.last().is_none_or(|d| d.step != c.step) {
                h.push(Diagnostics { wall_s: wall_base, ..be.diagnostics()? });
            }
            (meta.output_index, meta.frames.clone(), h, wall_base)
        }
        None => (0, Vec::new(), vec![be.diagnostics()?], 0.0),
    };
    if opts.resume.is_none() {
        observe(history.last().unwrap(), be.as_mut())?;
    }
    let vtk_every = scene.vtk_every();
    // gravity-driven scenes: the free-fall speed across the box is the scale
    let speed_scale = scene.velocity_scale().max(scene.free_fall_speed());
    let free_surface = scene.has_free_surface(history[0].particles);
    let nb_limits = watchdog::NeighbourLimits::from_initial(&history[0], !free_surface);
    if opts.resume.is_some() && nb_limits.full == 0 && !opts.quiet {
        eprintln!(
            "sphgpu: the void and clump checks are off for this resumed run: its diagnostics.csv has no neighbour counts of t = 0 (written by an older sphgpu, or missing)"
        );
    }
    let meta_at = |k: usize, frames: &[(f64, String)], wall_s: f64| output::checkpoint::RunMeta {
        scene_toml: scene_toml.clone(),
        output_index: k,
        frames: frames.to_vec(),
        wall_s,
        overrides: opts.overrides.clone(),
        checkpoint_every: opts.checkpoint_every,
        error_every: opts.error_every,
        initialised_from: opts.resume.as_ref().and_then(|(_, m)| m.initialised_from.clone()),
    };
    let save_checkpoint =
        |be: &mut Box<dyn Backend>, k: usize, frames: &[(f64, String)], wall_s: f64| -> Result<Option<PathBuf>> {
            let Some(dir) = &opts.out_dir else { return Ok(None) };
            let meta = meta_at(k, frames, wall_s);
            let path = dir.join("checkpoint.bin");
            output::checkpoint::write(&path, &be.checkpoint()?, &meta)?;
            Ok(Some(path))
        };
    let ck_every = if opts.checkpoint_every > 0.0 {
        ((opts.checkpoint_every / interval).round() as usize).max(1)
    } else {
        usize::MAX
    };
    let write_frame = |be: &mut Box<dyn Backend>, frames: &mut Vec<(f64, String)>, k: usize| -> Result<()> {
        if let Some(dir) = &opts.out_dir {
            if scene.output.vtk {
                let snap = be.snapshot()?;
                let name = format!("frame_{k:05}.vtu");
                vtk::write_vtu(&dir.join(&name), &snap)?;
                frames.push((snap.time, name));
                vtk::write_pvd(&dir.join("particles.pvd"), frames)?;
            }
        }
        Ok(())
    };
    if opts.resume.is_none() {
        write_frame(&mut be, &mut frames, 0)?;
    }
    let wall0 = Instant::now();
    let wall_now = || wall_base + wall0.elapsed().as_secs_f64();
    // the last state that passed the watchdog, kept so a failing run can leave a restart point
    let mut last_good =
        if opts.out_dir.is_some() { Some((be.checkpoint()?, k0, frames.clone(), wall_now())) } else { None };
    let steps0 = be.steps();
    // where this loop starts (a resumed run's checkpoint time), for the progress line's eta
    let t_start = history.last().unwrap().t;
    let mut split = output::report::WallSplit::default();
    let mut steady = false;
    let mut stop_reason = "t_end reached".to_string();
    for k in k0 + 1..=n_out {
        let t_target = (k as f64 * interval).min(t_end);
        // advance in chunks so Ctrl-C and failures are noticed within CHECK_STEPS steps
        let mut last_check = *history.last().unwrap();
        loop {
            let a0 = Instant::now();
            let taken = be.advance(t_target, CHECK_STEPS)?;
            split.advance_s += a0.elapsed().as_secs_f64();
            if INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
                break;
            }
            let c0 = Instant::now();
            let d = be.diagnostics()?;
            if let Some((mode, what)) = watchdog::check(&d, &last_check, speed_scale, &nb_limits, free_surface) {
                let snap = be.snapshot()?;
                let rho0: Vec<f32> = scene.phases.iter().map(|ph| ph.density as f32).collect();
                let (id, pos) = watchdog::worst_particle(&snap, mode, &d, &rho0, free_surface);
                // a density failure says which way: compression, or the tension of a forming void
                let (what, rarefaction) = match (mode, watchdog::rho_ratio_of(&snap, id, &rho0)) {
                    (watchdog::Mode::DensityDeviation, Some(ratio)) => {
                        let sense = if ratio < 1.0 { "rarefaction" } else { "compression" };
                        (format!("{what}; at the worst particle rho/rho0 = {ratio:.3}, {sense}"), ratio < 1.0)
                    }
                    _ => (what, false),
                };
                let mut kept = history.clone();
                kept.push(Diagnostics { wall_s: wall_now(), ..d });
                let mut saved = String::new();
                if let Some(dir) = &opts.out_dir {
                    output::write_atomic(&dir.join("diagnostics.csv"), csv::diagnostics_table(&kept).as_bytes())?;
                    // the failing state, for inspection; not part of the .pvd series
                    vtk::write_vtu(&dir.join("failed_state.vtu"), &snap)?;
                    saved = format!("; failing state in {}", dir.join("failed_state.vtu").display());
                    if let Some((ck, kk, fr, w)) = &last_good {
                        output::checkpoint::write(&dir.join("checkpoint.bin"), ck, &meta_at(*kk, fr, *w))?;
                        saved.push_str(&format!(
                            "; the last good state (t = {:.6} s) is in {}: change the scene with --set and continue with `{}`",
                            ck.t,
                            dir.join("checkpoint.bin").display(),
                            continue_cmd(dir)
                        ));
                    }
                }
                let last_good = history.last().map_or(0.0, |h| h.t);
                return Err(watchdog::RunFailure {
                    mode,
                    step: d.step,
                    t: d.t,
                    message: format!(
                        "run failed at step {} (t = {:.6} s): {} ({what}); worst particle id {id} at {pos:?}; last good output t = {last_good:.6} s{saved}. {}",
                        d.step,
                        d.t,
                        mode.name(),
                        mode.remedy_in(rarefaction, &watchdog::Remedies::of(scene))
                    ),
                }
                .into());
            }
            last_check = d;
            split.checks_s += c0.elapsed().as_secs_f64();
            if taken < CHECK_STEPS {
                break;
            }
        }
        if INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            // the state between outputs is a valid restart point: resume redoes output k
            let at = be.time();
            let msg = match save_checkpoint(&mut be, k - 1, &frames, wall_now())? {
                Some(p) => format!(
                    "interrupted at t = {at:.6} s (step {}): checkpoint written to {}; continue with `{}`",
                    be.steps(),
                    p.display(),
                    continue_cmd(p.parent().unwrap_or(std::path::Path::new(".")))
                ),
                None => format!("interrupted at t = {at:.6} s (no run folder, so no checkpoint to resume from)"),
            };
            if let Some(dir) = &opts.out_dir {
                output::write_atomic(&dir.join("diagnostics.csv"), csv::diagnostics_table(&history).as_bytes())?;
            }
            return Err(Interrupted(msg).into());
        }
        // the watchdog's last check ran at this very state (t_target): reuse it
        let d = Diagnostics { wall_s: wall_now(), ..last_check };
        history.push(d);
        observe(&d, be.as_mut())?;
        if k % vtk_every == 0 || k == n_out {
            write_frame(&mut be, &mut frames, k)?;
        }
        if let Some(dir) = &opts.out_dir {
            output::write_atomic(&dir.join("diagnostics.csv"), csv::diagnostics_table(&history).as_bytes())?;
        }
        if last_good.is_some() {
            last_good = Some((be.checkpoint()?, k, frames.clone(), wall_now()));
        }
        let saved = (k - k0) % ck_every == 0 || (k == n_out && ck_every != usize::MAX);
        if saved {
            save_checkpoint(&mut be, k, &frames, wall_now())?;
        }
        if let Some(l) = &mut log {
            l.tick(t_start, d.t, t_end, d.step, wall0.elapsed().as_secs_f64(), be.steps() - steps0);
        }
        if let Some(b) = &bar {
            let sps = (be.steps() - steps0) as f64 / wall0.elapsed().as_secs_f64().max(1e-9);
            b.set_position((1000.0 * d.t / t_end) as u64);
            b.set_message(format!("{:.4}/{:.4} s, {:.0} steps/s", d.t, t_end, sps));
        }
        if let Some(why) = steady_state(scene, &history) {
            // a checkpointing run leaves its steady state to resume or refine from
            if !saved && ck_every != usize::MAX {
                save_checkpoint(&mut be, k, &frames, wall_now())?;
            }
            steady = true;
            stop_reason = why;
            break;
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let wall = wall0.elapsed().as_secs_f64();
    split.outputs_s = (wall - split.advance_s - split.checks_s).max(0.0);
    let last_d = *history.last().unwrap();
    let counters = be.counters();
    let steps = be.steps() - steps0;
    let summary = RunSummary {
        sphgpu_version: env!("CARGO_PKG_VERSION").into(),
        scene: scene.name.clone(),
        dim: scene.dim as usize,
        particles: last_d.particles,
        backend: info,
        steps,
        t_end: last_d.t,
        wall_seconds: wall,
        // restore() set the step counter to the checkpoint's
        total_steps: be.steps(),
        total_wall_seconds: wall_base + wall,
        ms_per_step: 1e3 * wall / steps.max(1) as f64,
        particle_steps_per_second: last_d.particles as f64 * steps as f64 / wall.max(1e-12),
        memory_bytes: be.memory_bytes(),
        memory_allocated_bytes: be.allocated_bytes(),
        steady_state_reached: steady,
        stop_reason,
        final_diagnostics: last_d,
        counters,
        wall_split: split,
    };
    if let Some(dir) = &opts.out_dir {
        output::write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    }
    if !opts.quiet {
        eprintln!(
            "sphgpu: {} steps to t = {:.4} s in {:.2} s ({:.3} ms/step, {:.3e} particle-steps/s); {}",
            steps, last_d.t, wall, summary.ms_per_step, summary.particle_steps_per_second, summary.stop_reason
        );
        if let Some(dir) = &opts.out_dir {
            eprintln!("sphgpu: output in {}", dir.display());
        }
    }
    if opts.verbose {
        print_counters(&counters);
        eprintln!(
            "sphgpu: wall time {:.3} s: stepping {:.3} s, checks every {CHECK_STEPS} steps {:.3} s, output times {:.3} s",
            wall, split.advance_s, split.checks_s, split.outputs_s
        );
    }
    let last = be.snapshot()?;
    Ok(RunResult { history, last, summary })
}

/// Per-stage timer table.
pub fn print_counters(c: &crate::backend::Counters) {
    let total = c.total.as_secs_f64().max(1e-12);
    eprintln!("stage                          total s   ms/step   share");
    for (name, d) in c.stages() {
        let s = d.as_secs_f64();
        eprintln!("{name:<30} {s:>8.3} {:>9.4} {:>6.1}%", 1e3 * s / c.steps.max(1) as f64, 100.0 * s / total);
    }
    eprintln!("{:<30} {total:>8.3} {:>9.4}", "whole step", 1e3 * total / c.steps.max(1) as f64);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::Diagnostics;

    fn history(samples: &[(f64, f64)]) -> Vec<Diagnostics> {
        samples.iter().map(|&(t, e)| Diagnostics { t, kinetic_energy: e, ..Default::default() }).collect()
    }

    /// (t, kinetic energy) from the first two columns of a committed history in docs/results.
    fn energy_csv(file: &str) -> Vec<(f64, f64)> {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/results").join(file);
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let row = |l: &str| {
            let mut v = l.split(',').map(|v| v.parse::<f64>().unwrap());
            (v.next().unwrap(), v.next().unwrap())
        };
        text.lines().skip(1).map(row).collect()
    }

    /// The time of the first output at which the steady-state test stops a run with history `h`.
    fn first_steady(sc: &Scene, h: &[Diagnostics]) -> Option<f64> {
        (STEADY_WINDOW + 1..=h.len()).find(|&n| steady_state(sc, &h[..n]).is_some()).map(|n| h[n - 1].t)
    }

    #[test]
    fn progress_lines_come_once_per_interval_with_the_remaining_time() {
        let mut l = ProgressLog::new(60.0);
        assert_eq!(l.line(0.0, 0.1, 1.0, 100, 30.0, 100), None);
        // 25% done in 90 s: 270 s to go
        let s = l.line(0.0, 0.25, 1.0, 250, 90.0, 250).unwrap();
        assert!(s.contains("t = 0.250000 of 1.000000 s (25.0%)"), "{s}");
        assert!(s.contains("step 250, 3 steps/s, elapsed 0:01:30, eta 0:04:30"), "{s}");
        assert_eq!(l.line(0.0, 0.3, 1.0, 300, 149.0, 300), None);
        assert!(l.line(0.0, 0.4, 1.0, 400, 150.0, 400).is_some());
        // a resumed run: the rate counts from the resume (t0), the share from t = 0
        let s = ProgressLog::new(0.0).line(0.5, 0.75, 1.0, 900, 10.0, 100).unwrap();
        assert!(s.contains("(75.0%)") && s.contains("elapsed 0:00:10, eta 0:00:10"), "{s}");
        assert_eq!(clock(f64::NAN), "?");
        assert_eq!(clock(3725.4), "1:02:05");
    }

    fn cavity() -> Scene {
        Scene::default_cavity().with_overrides(&["time.steady_tol=1e-5".into()]).unwrap()
    }

    /// The last 1 L/U of the Re 10000 cavity at 512^2 (H100, scripts/gpu_session16.sh): the energy
    /// still rises 1.8e-3 per L/U, but the last two samples differ by 3e-8, which the old
    /// two-sample test took for a steady state.
    #[test]
    fn a_fluctuation_between_two_outputs_is_not_a_steady_state() {
        let e = [
            3.338721871e-2,
            3.339405550e-2,
            3.340236047e-2,
            3.341147968e-2,
            3.341806981e-2,
            3.342761546e-2,
            3.343452741e-2,
            3.344251856e-2,
            3.344620237e-2,
            3.344772174e-2,
            3.344775195e-2,
        ];
        let s: Vec<(f64, f64)> = e.iter().enumerate().map(|(k, &e)| (117.0 + 0.1 * k as f64, e)).collect();
        let h = history(&s);
        let two = ((e[10] - e[9]) / 0.1).abs() / e[10];
        assert!(two < 1e-5, "the two-sample rate {two:e} is the false positive this test is about");
        assert_eq!(steady_state(&cavity(), &h), None);
    }

    #[test]
    fn a_flat_energy_is_a_steady_state_once_the_window_is_full() {
        // +-1e-7 relative noise on a constant: |dE/dt|/E ~ 2e-6 1/s over 1 s
        let s: Vec<(f64, f64)> =
            (0..=12).map(|k| (0.1 * k as f64, 0.02 * (1.0 + if k % 2 == 0 { 1e-7 } else { -1e-7 }))).collect();
        let sc = cavity();
        assert_eq!(steady_state(&sc, &history(&s[..STEADY_WINDOW])), None, "window not full yet");
        let why = steady_state(&sc, &history(&s)).expect("steady");
        assert!(why.contains("over the last 1.0000 s (10 outputs)"), "{why}");
        let off = Scene::default_cavity().with_overrides(&["time.steady_tol=0".into()]).unwrap();
        assert_eq!(steady_state(&off, &history(&s)), None, "steady_tol = 0 runs to t_end");
    }

    /// E = 1 - e^(-t/tau): |dE/dt| / E = e^(-t/tau) / (tau (1 - e^(-t/tau))) reaches 1e-5 at
    /// t* = 92.1 s for tau = 10 s. The slopes fitted over [0.9 t, t] and [0.95 t, t] are the
    /// rates near 0.95 t and 0.975 t, so the test fires once 0.95 t > t*, at t = 97 s (outputs
    /// every 0.1 s), and not before t*.
    #[test]
    fn an_exponential_approach_is_steady_just_after_its_rate_passes_the_tolerance() {
        let (tau, sc) = (10.0, cavity());
        let s: Vec<(f64, f64)> = (0..=1500).map(|k| 0.1 * k as f64).map(|t| (t, 1.0 - (-t / tau).exp())).collect();
        let h = history(&s);
        let fired = first_steady(&sc, &h);
        let t_star = tau * (1.0f64 / (tau * 1e-5)).ln();
        let t = fired.expect("the energy flattens within 150 s");
        assert!((t_star..t_star / 0.94).contains(&t), "fired at {t} s; the rate reaches 1e-5 at {t_star:.1} s");
    }

    /// The Re 10000 cavity at 512^2 with p_t = 100 Pa (H200, session 24) from rest to 563.1 L/U:
    /// every 1 L/U to 540, then every output (0.1 L/U). The energy still gains 1e-4 per L/U over
    /// the last 40 L/U, in steps with pauses between them; the last 1 L/U is such a pause, which
    /// the 10-output test (secants over the last 10 and 5 outputs) took for a steady state.
    /// Fitted over a tenth of the run's time, no prefix of the history is steady.
    #[test]
    fn a_pause_in_a_slow_spin_up_is_not_a_steady_state() {
        let mut s = energy_csv("cavity-re10000-512-pt100-long-cuda-energy.csv");
        s.retain(|&(t, _)| t < 539.95);
        s.extend(energy_csv("cavity-re10000-512-pt100-t540-563-cuda-energy.csv"));
        assert!(s.len() == 772 && (s[s.len() - 1].0 - 563.1).abs() < 1e-9, "{} rows", s.len());
        let h = history(&s);
        let secant = |n: usize, lag: usize| {
            let (d, p) = (&h[n - 1], &h[n - 1 - lag]);
            ((d.kinetic_energy - p.kinetic_energy) / (d.t - p.t)).abs() / d.kinetic_energy
        };
        let old: Vec<f64> = (STEADY_WINDOW + 1..=h.len())
            .filter(|&n| secant(n, 10).max(secant(n, 5)) < 1e-5)
            .map(|n| h[n - 1].t)
            .collect();
        assert_eq!(old, [563.1], "the pause the 10-output test stopped at");
        assert_eq!(first_steady(&cavity(), &h), None, "stopped at that t (L/U)");
    }

    /// The Re 10000 cavity at 48^2 on the CPU (session 25; `docs/results/cavity-re10000-48-pt100-steady-cpu*`):
    /// the energy rises to about 430 L/U and then stays within 0.7% of 0.0190 J/m; the test
    /// stopped that run at 602.3 L/U. Its history every 1 L/U must be called steady there too,
    /// and not while the energy was still rising.
    #[test]
    fn a_settled_coarse_cavity_is_steady_where_its_run_stopped() {
        let s = energy_csv("cavity-re10000-48-pt100-steady-cpu-energy.csv");
        assert!(s.len() == 604 && (s[s.len() - 1].0 - 602.3).abs() < 1e-9, "{} rows", s.len());
        let h = history(&s);
        let t = first_steady(&cavity(), &h)
            .expect("a run the test stopped at 602.3 L/U is never steady on its 1 L/U history");
        assert!((590.0..=602.3).contains(&t), "first steady at t = {t} L/U, not near the run's stop at 602.3");
    }
}
