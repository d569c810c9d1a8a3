//! Domain decomposition over MPI (`mpirun -n N sphgpu mpi-run SCENE`, feature `mpi`): slabs
//! along the longest axis, each rank running either backend on its own particles plus a halo
//! copied from its neighbours. Design and limits: `docs/mpi.md`.
//!
//! One step on every rank (the particles stay in the backend; `backend::slab`):
//! 1. migrate: own particles that left the slab are split off the backend and go to the
//!    neighbour that owns them now (full integrator state: x, v, a, shift, id, phase); the last
//!    step's halo is dropped;
//! 2. halo: copies of the own particles within the halo width `W` of a slab face go to the
//!    neighbour across that face, which appends them marked as halo (`slab::HALO_BIT` in the id);
//! 3. one backend step over own + halo (the backend sees the halo as ordinary particles; walls
//!    exist only at the box walls, where the backends mirror ghosts as always); the own
//!    particles' state is exact: `W` covers the neighbours of the neighbours, plus a skin for the
//!    step's motion;
//! 4. the next step: max |v|, max |a| of the own particles reduced over ranks, so every rank takes
//!    the step a single process would.
//!
//! The CUDA backend does 1 and 2 on the device and moves only the records of the travelling
//! particles, staged through pinned host memory; the CPU backend through its arrays.

pub mod comm;
pub mod decomp;

use crate::backend::slab::{self, SlabCut, SlabMode, HALO_BIT};
use crate::backend::{self, Backend, BackendChoice, BackendOptions, Diagnostics, Snapshot};
use crate::output::{self, csv, vtk};
use crate::params::Params;
use crate::scene::Scene;
use crate::setup::{self, ParticleSet};
use crate::solver::{self, watchdog};
use ::mpi::traits::*;
use anyhow::{bail, Result};
use comm::{tag, Comm, Op};
use decomp::Slabs;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// `sphgpu mpi-run`: the options of `sphgpu run` that make sense per rank, plus the balancer's.
#[derive(clap::Args, Debug)]
pub struct MpiRunArgs {
    #[command(flatten)]
    pub input: crate::cli::SceneArgs,
    #[command(flatten)]
    pub common: crate::cli::CommonArgs,
    /// Output folder (default: out/<scene name>_mpi).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress or summary lines.
    #[arg(short, long)]
    pub quiet: bool,
    /// Per-rank timers at the end, and the CUDA-aware MPI check.
    #[arg(short, long)]
    pub verbose: bool,
    /// Steps between load-balance checks (slab bounds moved towards equal measured step times);
    /// 0 = keep the initial equal-count slabs.
    #[arg(long, default_value_t = 100)]
    pub balance_every: u64,
}

/// Smoothing lengths added to the halo on each side for the particles' motion during a step.
pub const SKIN_H: f64 = 0.5;

/// Slabs are rebalanced only above this imbalance (slowest / mean compute time).
pub const BALANCE_TOLERANCE: f64 = 1.05;

/// The fault-injection hooks of the tests: rank `rank` exits (`die`) or stops answering (`hang`)
/// at step `step` (SPHGPU_MPI_DIE_AT_STEP / SPHGPU_MPI_HANG_AT_STEP, SPHGPU_MPI_DIE_RANK).
#[derive(Clone, Copy, Debug, Default)]
struct Faults {
    die_at: Option<u64>,
    hang_at: Option<u64>,
    rank: i32,
}

fn env_number<T: std::str::FromStr>(name: &str) -> Result<Option<T>> {
    match std::env::var(name) {
        Ok(v) => v.trim().parse().map(Some).map_err(|_| anyhow::anyhow!("{name}={v}: give a number")),
        Err(_) => Ok(None),
    }
}

/// Whether the MPI library can take device pointers (OpenMPI's `ompi_info`); None = unknown.
pub fn cuda_aware_mpi() -> Option<bool> {
    let out = std::process::Command::new("ompi_info").args(["--parsable", "--all"]).output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().find(|l| l.contains("mpi_built_with_cuda_support:value"))?;
    Some(line.trim_end().ends_with("true"))
}

/// Rank-local device selection: one GPU per rank on a node, ranks beyond the GPU count share
/// them round robin. Sets CUDA_VISIBLE_DEVICES before the driver is loaded.
fn select_device(local_rank: i32) -> Option<String> {
    let pick = |list: &[String]| list[local_rank as usize % list.len()].clone();
    let chosen = match std::env::var("CUDA_VISIBLE_DEVICES") {
        Ok(v) if !v.trim().is_empty() => {
            let list: Vec<String> = v.split(',').map(|s| s.trim().to_string()).collect();
            pick(&list)
        }
        _ => {
            let n = std::fs::read_dir("/proc/driver/nvidia/gpus").map(|d| d.count()).unwrap_or(0);
            if n == 0 {
                return None;
            }
            let list: Vec<String> = (0..n).map(|i| i.to_string()).collect();
            pick(&list)
        }
    };
    std::env::set_var("CUDA_VISIBLE_DEVICES", &chosen);
    Some(chosen)
}

/// Entry of `sphgpu mpi-run`.
pub fn run_cmd(a: MpiRunArgs) -> Result<()> {
    let Some(universe) = ::mpi::initialize() else {
        bail!("MPI could not be initialised (it was already): run `sphgpu mpi-run` once per process");
    };
    let world = universe.world();
    let timeout = env_number::<f64>("SPHGPU_MPI_TIMEOUT")?.unwrap_or(60.0);
    if !(timeout > 0.0 && timeout.is_finite()) {
        bail!("SPHGPU_MPI_TIMEOUT={timeout}: give the seconds to wait for a silent rank (> 0)");
    }
    let mut comm = Comm::new(world, Duration::from_secs_f64(timeout));
    let rank = comm.rank;
    let result = run_rank(&a, &mut comm);
    if let Err(e) = &result {
        // every rank met the same error (bad input, a watchdog failure): rank 0 reports it, before
        // MPI_Finalize (a fence), so no rank's exit makes mpirun kill rank 0 before it printed
        if rank == 0 {
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
        }
    }
    drop(comm);
    drop(universe); // MPI_Finalize
    if result.is_err() {
        std::process::exit(1);
    }
    Ok(())
}

/// Errors of one rank only (a backend failure) abort the job with the rank named.
trait OrFail<T> {
    fn or_fail(self, comm: &Comm) -> T;
}

impl<T> OrFail<T> for Result<T> {
    fn or_fail(self, comm: &Comm) -> T {
        match self {
            Ok(v) => v,
            Err(e) => comm.fail(&format!("{e:#}").replace('\n', " ")),
        }
    }
}

struct Rank<'a> {
    comm: &'a mut Comm,
    scene: Scene,
    params: Params,
    stepping: backend::Stepping,
    slabs: Slabs,
    halo_width: f64,
    skin: f64,
    shifting: bool,
    /// The rank's own particles and, during a step, the halo copies (ids with `HALO_BIT`).
    be: Box<dyn Backend>,
    /// Words of a particle record (`slab::record_len`).
    record_len: usize,
    /// Own particles held by the backend.
    n_own: usize,
    /// Stamps for removing duplicate halo particles (two ranks on a periodic axis).
    seen: Vec<u64>,
    t: f64,
    step: u64,
    dt_next: f64,
    dt_last: f64,
    crossings: u64,
    migrate_rounds: usize,
    faults: Faults,
    // statistics
    compute: Duration,
    compute_since_balance: Duration,
    halo_sum: u64,
    steps_run: u64,
    balances: u64,
    total_mass: f64,
}

fn scene_of(a: &MpiRunArgs) -> Result<Scene> {
    a.input.load()
}

fn run_rank(a: &MpiRunArgs, comm: &mut Comm) -> Result<()> {
    let (rank, size) = (comm.rank, comm.size);
    let scene = scene_of(a)?;
    scene.validate()?;
    solver::check_fixed_dt(&scene)?;
    if let Some(t) = a.common.threads {
        if t == 0 {
            bail!("--threads 0: give at least one thread");
        }
        let _ = rayon::ThreadPoolBuilder::new().num_threads(t).build_global();
    }
    let faults = Faults {
        die_at: env_number("SPHGPU_MPI_DIE_AT_STEP")?,
        hang_at: env_number("SPHGPU_MPI_HANG_AT_STEP")?,
        rank: env_number("SPHGPU_MPI_DIE_RANK")?.unwrap_or(1),
    };
    let set = setup::particles(&scene)?;
    let n_total = set.len();
    let params = setup::params(&scene, n_total)?;
    slab::check_density(&params)?;
    let d = scene.dim as usize;
    let axis = decomp::longest_axis(&scene.domain.size);
    let periodic = scene.domain.periodic.get(axis).copied().unwrap_or(false);
    let (lo, hi) = (params.box_lo[axis] as f64, params.box_hi[axis] as f64);
    let coords: Vec<f32> = (0..n_total).map(|i| set.pos[i * d + axis]).collect();
    let slabs = Slabs { axis, bounds: decomp::initial_bounds(&coords, size as usize, lo, hi), periodic };
    // the halo: neighbours of neighbours (density, then forces; with surface tension also the
    // colour gradient), 2h each, plus the skin on both sides
    let h = scene.h();
    let depth = if scene.surface_tension.coefficient > 0.0 { 3.0 } else { 2.0 };
    let skin = SKIN_H * h;
    let mut halo_width = depth * 2.0 * h + 2.0 * skin;
    // experiments only (docs/mpi.md): a thinner halo shows what the depth is for
    if let Some(w) = env_number::<f64>("SPHGPU_MPI_HALO_H")? {
        if !(w > 0.0) {
            bail!("SPHGPU_MPI_HALO_H={w}: give the halo width in smoothing lengths (> 0)");
        }
        halo_width = w * h;
    }
    let (nr, nw) = slabs.narrowest();
    if size > 1 && nw < halo_width {
        bail!(
            "with {size} ranks the slab of rank {nr} along {} is {nw:.4} m wide, less than the halo width {halo_width:.4} m ({:.1} h): \
             use at most {} ranks for this scene, or a finer particles.resolution",
            ["x", "y", "z"][axis],
            halo_width / h,
            (((hi - lo) / halo_width).floor() as usize).max(1)
        );
    }
    let shifting = params.shifting();
    // rank-local device selection before any CUDA call
    let mut device_note = String::new();
    if a.common.backend != BackendChoice::Cpu {
        let local = comm.world.split_shared(rank).rank();
        if let Some(dev) = select_device(local) {
            device_note = format!(", GPU {dev} for local rank {local}");
        }
    }
    let opts = BackendOptions {
        choice: a.common.backend,
        block_size: a.common.block_size,
        profile: false,
        threads_per_particle: None,
        fast_math: a.common.fast_math,
    };
    let stepping = solver::stepping(&scene);
    // own particles and the initial halo, straight from the (deterministic) initial set
    let r = rank as usize;
    let owned: Vec<bool> = coords.iter().map(|&c| slabs.owner(c as f64) == r).collect();
    // every particle within the halo width of a face with a neighbour (a superset of what the
    // neighbours will send: the extra particles carry the exact initial state too)
    let (nl, nrt) = slabs.neighbours(r);
    let (b0, b1, len) = (slabs.bounds[r], slabs.bounds[r + 1], hi - lo);
    let dist = |a: f64, b: f64| {
        let d = (a - b).abs();
        if periodic {
            d.min(len - d)
        } else {
            d
        }
    };
    let in_halo = |c: f64| (nl.is_some() && dist(c, b0) <= halo_width) || (nrt.is_some() && dist(c, b1) <= halo_width);
    let local: Vec<u32> =
        (0..n_total as u32).filter(|&i| owned[i as usize] || in_halo(coords[i as usize] as f64)).collect();
    let mut sub = ParticleSet { dim: d, ..Default::default() };
    for &i in &local {
        let i = i as usize;
        sub.pos.extend_from_slice(&set.pos[i * d..(i + 1) * d]);
        sub.vel.extend_from_slice(&set.vel[i * d..(i + 1) * d]);
        sub.phase.push(set.phase[i]);
    }
    let mut sub_params = params;
    sub_params.n = sub.len() as u32;
    let mut be = backend::create(&opts, &sub_params, &sub, stepping).or_fail(comm);
    let info = be.info();
    // global ids, halo copies marked: from here on the particles stay in the backend and only
    // the ones that cross a face or lie in a halo travel (`Backend::slab_split`)
    let mut c0 = be.checkpoint().or_fail(comm);
    for id in c0.id.iter_mut() {
        let g = local[*id as usize];
        *id = if owned[g as usize] { g } else { g | HALO_BIT };
    }
    let n_own = c0.id.iter().filter(|id| **id & HALO_BIT == 0).count();
    be.restore(&c0).or_fail(comm);
    let mut rk = Rank {
        comm,
        scene,
        params,
        stepping,
        slabs,
        halo_width,
        skin,
        shifting,
        be,
        record_len: slab::record_len(d, shifting, params.pos_carry != 0),
        n_own,
        seen: vec![0; n_total],
        t: 0.0,
        step: 0,
        dt_next: 0.0,
        dt_last: 0.0,
        crossings: 0,
        migrate_rounds: 1,
        faults,
        compute: Duration::ZERO,
        compute_since_balance: Duration::ZERO,
        halo_sum: 0,
        steps_run: 0,
        balances: 0,
        total_mass: 0.0,
    };
    rk.dt_next = rk.global_dt();
    // output folder: rank 0 prepares it; the first reduction below orders it before any write
    let out_dir = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join(format!("{}_mpi", rk.scene.name)));
    if rank == 0 {
        output::prepare_dir(&out_dir).or_fail(rk.comm);
    }
    if rank == 0 && !a.quiet {
        let cuda_aware = if a.verbose || info.kind == "cuda" {
            match cuda_aware_mpi() {
                Some(true) => "CUDA-aware MPI: yes (not used yet)",
                Some(false) => "CUDA-aware MPI: no",
                None => "CUDA-aware MPI: unknown (no ompi_info)",
            }
        } else {
            "CUDA-aware MPI: not checked (-v checks)"
        };
        eprintln!(
            "sphgpu: {} ({}D, {} particles, h = {:.5} m) on {size} MPI ranks, slabs along {}{}, halo {:.4} m ({:.1} h), \
             {} [{}]{device_note}; {} ({cuda_aware})",
            rk.scene.name,
            d,
            n_total,
            h,
            ["x", "y", "z"][axis],
            if periodic { " (periodic)" } else { "" },
            halo_width,
            halo_width / h,
            info.kind,
            info.device,
            if info.kind == "cuda" {
                "particles kept on the device, halos and migrants staged through pinned host memory"
            } else {
                "halos and migrants copied through host memory"
            }
        );
    }
    rk.run(a, &out_dir, n_total)
}

impl Rank<'_> {
    /// Each rank writes its piece of frame `k`; rank 0 the .pvtu that joins them and the .pvd.
    fn write_frame(&mut self, dir: &std::path::Path, k: usize, s: &Snapshot, frames: &mut Vec<(f64, String)>) {
        if !self.scene.output.vtk {
            return;
        }
        let piece = |r: i32| format!("frame_{k:05}_{r:03}.vtu");
        vtk::write_vtu(&dir.join(piece(self.comm.rank)), s).or_fail(self.comm);
        if self.comm.rank == 0 {
            let name = format!("frame_{k:05}.pvtu");
            let pieces: Vec<String> = (0..self.comm.size).map(piece).collect();
            vtk::write_pvtu(&dir.join(&name), &pieces).or_fail(self.comm);
            frames.push((s.time, name));
            vtk::write_pvd(&dir.join("particles.pvd"), frames).or_fail(self.comm);
        }
    }

    /// Diagnostics of the current state, checked by the watchdog (the same verdict on every rank).
    fn checked_diagnostics(
        &mut self,
        prev: &Diagnostics,
        speed_scale: f64,
        free_surface: bool,
    ) -> Result<(Snapshot, Diagnostics)> {
        let s = self.own_snapshot();
        let d = self.diagnostics(&s);
        // every particle is owned by exactly one rank: a count off is an exchange bug, not physics
        let n_total = self.seen.len() as u64;
        if d.particles != n_total {
            bail!(
                "the slab exchange lost or duplicated particles: the ranks own {} of the scene's {n_total} at step {} (t = {:.6} s). \
                 This is a bug in sphgpu's mpi-run: run the scene without MPI (sphgpu run), or with --backend cpu, and report it",
                d.particles,
                d.step,
                d.t
            );
        }
        let nb = watchdog::NeighbourLimits::default();
        if let Some((mode, what)) = watchdog::check(&d, prev, speed_scale, &nb, free_surface) {
            return Err(watchdog::RunFailure {
                mode,
                step: d.step,
                t: d.t,
                message: format!(
                    "run failed at step {} (t = {:.6} s) on {} MPI ranks: {} ({what}). {}",
                    d.step,
                    d.t,
                    self.comm.size,
                    mode.name(),
                    mode.remedy_in(false, &watchdog::Remedies::of(&self.scene))
                ),
            }
            .into());
        }
        Ok((s, d))
    }

    fn run(&mut self, a: &MpiRunArgs, dir: &std::path::Path, n_total: usize) -> Result<()> {
        let (rank, size) = (self.comm.rank, self.comm.size as usize);
        let interval = self.scene.output_interval();
        let t_end = self.scene.time.t_end;
        let n_out = (t_end / interval - 1e-9).ceil() as usize;
        let vtk_every = self.scene.vtk_every();
        let speed_scale = self.scene.velocity_scale().max(self.scene.free_fall_speed());
        let free_surface = self.scene.has_free_surface(n_total as u64);
        let mut frames = Vec::new();
        let (s0, d0) = {
            let s = self.own_snapshot();
            let d = self.diagnostics(&s);
            (s, d)
        };
        let mass0 = self.total_mass;
        let mut history = vec![d0];
        self.write_frame(dir, 0, &s0, &mut frames);
        let wall0 = Instant::now();
        let comm0 = self.comm.comm_time;
        let mut stop_reason = "t_end reached".to_string();
        let mut steady = false;
        for k in 1..=n_out {
            let t_target = (k as f64 * interval).min(t_end);
            let mut last_check = *history.last().unwrap_or(&d0);
            let mut since_check = 0;
            while t_target - self.t > backend::LAND_TOL * self.dt_next {
                self.step(t_target)?;
                if a.balance_every > 0 && size > 1 && self.step % a.balance_every == 0 {
                    self.balance();
                }
                since_check += 1;
                if since_check == solver::CHECK_STEPS && t_target - self.t > backend::LAND_TOL * self.dt_next {
                    last_check = self.checked_diagnostics(&last_check, speed_scale, free_surface)?.1;
                    since_check = 0;
                }
            }
            let (s, d) = self.checked_diagnostics(&last_check, speed_scale, free_surface)?;
            history.push(Diagnostics { wall_s: wall0.elapsed().as_secs_f64(), ..d });
            if k % vtk_every == 0 || k == n_out {
                self.write_frame(dir, k, &s, &mut frames);
            }
            if rank == 0 {
                output::write_atomic(&dir.join("diagnostics.csv"), csv::diagnostics_table(&history).as_bytes())
                    .or_fail(self.comm);
            }
            if let Some(why) = solver::steady_state(&self.scene, &history) {
                steady = true;
                stop_reason = why;
                break;
            }
        }
        let wall = wall0.elapsed().as_secs_f64();
        let last = *history.last().unwrap_or(&d0);
        // per-rank statistics, gathered
        let steps = self.steps_run.max(1) as f64;
        let r = rank as usize;
        let mut v = vec![0.0; 4 * size];
        v[4 * r] = self.n_own as f64;
        v[4 * r + 1] = self.halo_sum as f64 / steps;
        v[4 * r + 2] = self.compute.as_secs_f64();
        v[4 * r + 3] = (self.comm.comm_time - comm0).as_secs_f64();
        let g = self.comm.all_reduce("statistics reduction", &v, &vec![Op::Sum; 4 * size]);
        if rank == 0 {
            let per_rank: Vec<serde_json::Value> = (0..size)
                .map(|q| {
                    serde_json::json!({
                        "rank": q,
                        "own_particles": g[4 * q] as u64,
                        "halo_particles_mean": g[4 * q + 1],
                        "compute_ms_per_step": 1e3 * g[4 * q + 2] / steps,
                        "exchange_ms_per_step": 1e3 * g[4 * q + 3] / steps,
                        "slab": [self.slabs.bounds[q], self.slabs.bounds[q + 1]],
                    })
                })
                .collect();
            let axis_name = ["x", "y", "z"][self.slabs.axis];
            let summary = serde_json::json!({
                "sphgpu_version": env!("CARGO_PKG_VERSION"),
                "scene": self.scene.name,
                "dim": self.scene.dim,
                "ranks": size,
                "axis": axis_name,
                "halo_width": self.halo_width,
                "backend": self.be.info(),
                "steps": self.steps_run,
                "t_end": last.t,
                "wall_seconds": wall,
                // as RunSummary's (an MPI run does not resume: the same as steps and wall_seconds)
                "total_steps": self.steps_run,
                "total_wall_seconds": wall,
                "ms_per_step": 1e3 * wall / steps,
                "particles_initial": d0.particles,
                "particles_final": last.particles,
                "mass_initial": mass0,
                "mass_final": self.total_mass,
                "load_balance_moves": self.balances,
                "steady_state_reached": steady,
                "stop_reason": stop_reason,
                "final_diagnostics": last,
                "per_rank": per_rank,
            });
            output::write_atomic(
                &dir.join("summary.json"),
                serde_json::to_string_pretty(&summary).unwrap_or_default().as_bytes(),
            )
            .or_fail(self.comm);
            if !a.quiet {
                eprintln!(
                    "sphgpu: {} steps to t = {:.4} s in {:.2} s ({:.3} ms/step) on {size} ranks; {} -> {} particles, mass {:.9e} -> {:.9e}; {} slab moves; {stop_reason}",
                    self.steps_run,
                    last.t,
                    wall,
                    1e3 * wall / steps,
                    d0.particles,
                    last.particles,
                    mass0,
                    self.total_mass,
                    self.balances
                );
                eprintln!("rank   own particles  halo (mean)  compute ms/step  exchange+wait ms/step  slab");
                for q in 0..size {
                    eprintln!(
                        "{q:>4} {:>15} {:>12.1} {:>16.3} {:>22.3}  [{:.4}, {:.4})",
                        g[4 * q] as u64,
                        g[4 * q + 1],
                        1e3 * g[4 * q + 2] / steps,
                        1e3 * g[4 * q + 3] / steps,
                        self.slabs.bounds[q],
                        self.slabs.bounds[q + 1]
                    );
                }
                eprintln!("sphgpu: output in {}", dir.display());
            }
        }
        Ok(())
    }

    /// This rank's cut of the slabs for `mode`.
    fn cut(&self, mode: SlabMode) -> SlabCut {
        let r = self.comm.rank as usize;
        let (nl, nr) = self.slabs.neighbours(r);
        SlabCut {
            b0: self.slabs.bounds[r],
            b1: self.slabs.bounds[r + 1],
            width: self.halo_width,
            axis: self.slabs.axis as u32,
            mode: mode as u32,
            rank: r as i32,
            left: nl.map_or(-1, |v| v as i32),
            right: nr.map_or(-1, |v| v as i32),
            nbounds: self.slabs.bounds.len() as u32,
        }
    }

    /// The next step from the own particles' max |v| and |a| (the backend's `slab_state`),
    /// reduced over ranks: the formula of the backends (`next_dt`), so every rank takes the step
    /// a single process would; handed to the backend.
    fn global_dt(&mut self) -> f64 {
        let st = self.be.slab_state().or_fail(self.comm);
        (self.t, self.step, self.dt_last, self.crossings) = (st.t, st.step, st.dt_last, st.crossings);
        let g = self.comm.all_reduce("time-step reduction", &[st.u2max as f64, st.a2max as f64], &[Op::Max, Op::Max]);
        let (u2, a2) = (g[0] as f32, g[1] as f32);
        let dt = self.stepping.dt_from(&self.params, u2, a2);
        // the halo holds every particle that can interact within one step only if none moves
        // further than the skin
        let shift_cap = if self.shifting { 0.1 * self.params.h as f64 } else { 0.0 };
        let travel = (u2 as f64).sqrt() * dt + shift_cap;
        if travel > self.skin {
            self.comm.fail(&format!(
                "a particle may move {travel:.3e} m in one step (|v|max {:.3e} m/s, dt {dt:.3e} s), more than the halo skin {:.3e} m: \
                 lower time.dt (or time.cfl); the flow may also have blown up",
                (u2 as f64).sqrt(),
                self.skin
            ));
        }
        self.be.set_next_dt(dt).or_fail(self.comm);
        dt
    }

    /// Own particles that left the slab go to the neighbour towards their new owner, and the
    /// last step's halo is dropped (`migrate_rounds` hops after a rebalance, one otherwise).
    fn migrate(&mut self) {
        if self.comm.size == 1 {
            return;
        }
        let cut = self.cut(SlabMode::Migrate);
        for _ in 0..self.migrate_rounds {
            let out = self.be.slab_split(&cut, &self.slabs.bounds).or_fail(self.comm);
            self.n_own = out.kept;
            let got = self.swap_with_neighbours(
                "particle migration",
                (tag::MIGRATE_LEFT, tag::MIGRATE_RIGHT),
                &out.left,
                &out.right,
            );
            for buf in &got {
                self.n_own += buf.len() / self.record_len;
                self.be.slab_append(buf, false).or_fail(self.comm);
            }
        }
        self.migrate_rounds = 1;
    }

    /// Send `bl` to the left neighbour and `br` to the right one, tagged `tags.0` and `tags.1`
    /// (the direction of travel), and receive what each neighbour sends this way: the pairwise
    /// exchange of the migration and of the halos.
    fn swap_with_neighbours(&mut self, what: &str, tags: (i32, i32), bl: &[u32], br: &[u32]) -> Vec<Vec<u32>> {
        let (nl, nr) = self.slabs.neighbours(self.comm.rank as usize);
        let mut sends: Vec<(i32, i32, &[u32])> = Vec::new();
        let mut recvs = Vec::new();
        if let Some(l) = nl {
            sends.push((l as i32, tags.0, bl));
            recvs.push((l as i32, tags.1));
        }
        if let Some(r) = nr {
            sends.push((r as i32, tags.1, br));
            recvs.push((r as i32, tags.0));
        }
        self.comm.exchange::<u32>(what, &sends, &recvs)
    }

    /// Copies of the own particles within the halo width of each slab face go to the neighbour
    /// across it; the neighbours' copies are appended to the backend as halo particles (two
    /// ranks on a periodic axis send each other two halos: de-duplicated by id). Returns the
    /// number of halo particles.
    fn exchange_halo(&mut self) -> usize {
        if self.comm.size == 1 {
            return 0;
        }
        let cut = self.cut(SlabMode::Halo);
        let out = self.be.slab_split(&cut, &self.slabs.bounds).or_fail(self.comm);
        let got = self.swap_with_neighbours("halo exchange", (tag::HALO_LEFT, tag::HALO_RIGHT), &out.left, &out.right);
        let rl = self.record_len;
        if cut.left != cut.right || got.len() < 2 {
            let mut nh = 0;
            for buf in &got {
                nh += buf.len() / rl;
                self.be.slab_append(buf, true).or_fail(self.comm);
            }
            return nh;
        }
        let stamp = self.step + 1;
        let mut halo = Vec::with_capacity(got.iter().map(Vec::len).sum());
        for buf in &got {
            for r in buf.chunks_exact(rl) {
                let Some(seen) = self.seen.get_mut(r[0] as usize) else {
                    self.comm.fail(&format!("a halo record names particle {}, beyond the scene's particles", r[0]));
                };
                if *seen != stamp {
                    *seen = stamp;
                    halo.extend_from_slice(r);
                }
            }
        }
        self.be.slab_append(&halo, true).or_fail(self.comm);
        halo.len() / rl
    }

    /// One global step towards `t_target`.
    fn step(&mut self, t_target: f64) -> Result<()> {
        self.comm.step = self.step + 1;
        if self.comm.rank == self.faults.rank {
            if self.faults.die_at == Some(self.step) {
                eprintln!(
                    "rank {}: SPHGPU_MPI_DIE_AT_STEP={}: exiting without MPI_Finalize",
                    self.comm.rank, self.step
                );
                std::process::exit(3);
            }
            if self.faults.hang_at == Some(self.step) {
                eprintln!("rank {}: SPHGPU_MPI_HANG_AT_STEP={}: hanging", self.comm.rank, self.step);
                loop {
                    std::thread::sleep(Duration::from_secs(3600));
                }
            }
        }
        let (t0, comm0) = (Instant::now(), self.comm.comm_time);
        self.migrate();
        let nh = self.exchange_halo();
        self.halo_sum += nh as u64;
        let taken = self.be.advance(t_target, 1).or_fail(self.comm);
        if taken != 1 {
            self.comm.fail(&format!(
                "the backend took {taken} steps where one was asked (t = {}, target {t_target})",
                self.t
            ));
        }
        self.steps_run += 1;
        self.dt_next = self.global_dt();
        // the backend's work (and the packing around it), not the waiting for messages
        let el = t0.elapsed().saturating_sub(self.comm.comm_time - comm0);
        self.compute += el;
        self.compute_since_balance += el;
        Ok(())
    }

    /// Move the slab bounds towards equal compute times (all ranks compute the same bounds).
    fn balance(&mut self) {
        let size = self.comm.size as usize;
        let mut v = vec![0.0; size];
        v[self.comm.rank as usize] = self.compute_since_balance.as_secs_f64();
        let times = self.comm.all_reduce("load-balance reduction", &v, &vec![Op::Sum; size]);
        self.compute_since_balance = Duration::ZERO;
        let min_w = self.halo_width * 1.0001;
        if let Some(b) = decomp::rebalance(&self.slabs.bounds, &times, min_w, BALANCE_TOLERANCE) {
            self.slabs.bounds = b;
            self.migrate_rounds = size - 1;
            self.balances += 1;
        }
    }

    /// Own particles of the backend's current fields (the halo copies left out).
    fn own_snapshot(&mut self) -> Snapshot {
        let s = self.be.snapshot().or_fail(self.comm);
        let d = s.dim;
        let mut o = Snapshot { dim: d, time: s.time, step: s.step, ..Default::default() };
        for k in 0..s.len() {
            if s.id[k] & HALO_BIT == 0 {
                o.id.push(s.id[k]);
                o.pos.extend_from_slice(&s.pos[k * d..(k + 1) * d]);
                o.vel.extend_from_slice(&s.vel[k * d..(k + 1) * d]);
                o.rho.push(s.rho[k]);
                o.p.push(s.p[k]);
                o.phase.push(s.phase[k]);
            }
        }
        o
    }

    /// Diagnostics over the own particles of all ranks (neighbour counts are not reduced: the
    /// halo's outer layer is incomplete, so the void and clump checks are off).
    fn diagnostics(&mut self, s: &Snapshot) -> Diagnostics {
        let p = &self.params;
        // the backends' field statistics over the own particles, then summed / maxed over ranks
        let r = backend::reduce_fields(s.dim, &s.pos, &s.vel, backend::Density::Mass(&s.rho), &s.phase, p);
        let n = s.len() as f64;
        let mass: f64 = s.phase.iter().map(|&ph| p.mass[ph as usize] as f64).sum();
        let g = self.comm.all_reduce(
            "diagnostics reduction",
            &[
                r.kinetic_energy,
                r.mean_density_dev * n,
                r.non_finite as f64,
                n,
                self.crossings as f64,
                mass,
                r.max_speed,
                r.max_density_dev,
                r.max_compression,
            ],
            &[Op::Sum, Op::Sum, Op::Sum, Op::Sum, Op::Sum, Op::Sum, Op::Max, Op::Max, Op::Max],
        );
        self.total_mass = g[5];
        Diagnostics {
            t: self.t,
            dt: if self.step == 0 { self.dt_next } else { self.dt_last },
            step: self.step,
            kinetic_energy: g[0],
            max_speed: g[6],
            max_density_dev: g[7],
            max_compression: g[8],
            mean_density_dev: g[1] / g[3].max(1.0),
            particles: g[3] as u64,
            wall_crossings: g[4] as u64,
            non_finite: g[2] as u64,
            ..Default::default()
        }
    }
}
