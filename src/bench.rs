//! `sphgpu bench`: the paper's performance figures (Szewc 2014) redone on the current hardware.
//!
//! The scene is the lid-driven cavity at Re = 1000: in 2D `cases/cavity_re1000.toml` with
//! `particles.resolution = sqrt(N)`, in 3D (`--dim 3`) the cube `cases/cavity3d_re1000.toml` with
//! `particles.resolution = cbrt(N)`; a fixed time step `dt = min(2.5e-5, 0.5 * stability limit)`.
//! Every point builds a backend, takes `warmup` steps, then times `steps` steps with one
//! `advance` call (which synchronises at its end on both backends), and drops the backend.
//!
//! Two sweeps:
//! - size sweep: time per step over the particle counts `sizes`, on every selected backend
//!   (the CPU only up to `cpu_max`) and for every `h_over_dr`;
//! - block sweep (CUDA only): time per step over the threads per block `block_sizes` at one
//!   particle count `block_sweep_n`.
//!
//! [`run`] returns the rows; [`write_outputs`] writes `bench.csv`, `bench.json` and the PNG charts;
//! [`table`] formats the summary table. [`bench`] does all three.

use crate::backend::{self, Backend, BackendChoice, BackendOptions};
use crate::output::{self, plots};
use crate::physics::timestep::{self, Limits};
use crate::scene::Scene;
use crate::solver;
use anyhow::{anyhow, bail, Context, Result};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The benchmark scene: the lid-driven cavity at Re = 1000.
pub const CAVITY_RE1000: &str = include_str!("../cases/cavity_re1000.toml");
/// The 3D benchmark scene: the lid-driven cube at Re = 1000.
pub const CAVITY3D_RE1000: &str = include_str!("../cases/cavity3d_re1000.toml");

/// Default 3D particle counts: 16^3 = 4096 to 256^3 = 16,777,216, doubling the side.
pub const DEFAULT_SIZES_3D: [u64; 5] = [4096, 32_768, 262_144, 2_097_152, 16_777_216];
/// Default largest 3D particle count run on the CPU.
pub const DEFAULT_CPU_MAX_3D: u64 = 262_144;

/// Default particle counts: powers of 4 from 256 (16^2) to 4,194,304 (2048^2).
pub const DEFAULT_SIZES: [u64; 8] = [256, 1024, 4096, 16384, 65536, 262_144, 1_048_576, 4_194_304];
/// Default largest particle count run on the CPU.
pub const DEFAULT_CPU_MAX: u64 = 1_048_576;
/// Default threads per block of the block sweep.
pub const DEFAULT_BLOCK_SIZES: [u32; 6] = [32, 64, 128, 256, 512, 1024];
/// Default particle count of the block sweep.
pub const DEFAULT_BLOCK_SWEEP_N: u64 = 262_144;
/// Default CUDA threads per block of the size sweep.
pub const DEFAULT_BLOCK_SIZE: u32 = 256;
/// Upper bound of the fixed time step (s).
pub const DT_MAX: f64 = 2.5e-5;
/// Wall time aimed at per point when the step count is chosen automatically (s).
pub const TARGET_SECONDS: f64 = 1.5;
/// Bounds of the automatically chosen step count.
pub const AUTO_STEPS: (u64, u64) = (20, 2000);

/// Backend selection on the command line (`--backends`, comma-separated).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchBackend {
    /// The CPU, plus CUDA when a GPU is present.
    Auto,
    Cpu,
    Cuda,
    /// CPU and CUDA (fails without a GPU).
    Both,
}

/// Resolve a `--backends` list into the backends to run, in the order CPU, CUDA.
pub fn resolve_backends(sel: &[BenchBackend]) -> Result<Vec<BackendChoice>> {
    if sel.is_empty() {
        bail!("--backends is empty: give cpu, cuda, both or auto");
    }
    let gpu = backend::cuda::device_available();
    let (mut cpu, mut cuda) = (false, false);
    for s in sel {
        match s {
            BenchBackend::Auto => {
                cpu = true;
                cuda |= gpu;
            }
            BenchBackend::Cpu => cpu = true,
            BenchBackend::Cuda => cuda = true,
            BenchBackend::Both => {
                cpu = true;
                cuda = true;
            }
        }
    }
    let mut out = Vec::new();
    if cpu {
        out.push(BackendChoice::Cpu);
    }
    if cuda {
        out.push(BackendChoice::Cuda);
    }
    Ok(out)
}

/// What to measure and where to write it.
#[derive(Clone, Debug, Serialize)]
pub struct BenchConfig {
    /// Dimension of the benchmark cavity, 2 or 3.
    pub dim: usize,
    /// Backends to run (`Cpu`, `Cuda`; `Auto` stands for CPU plus CUDA when a GPU is present).
    pub backends: Vec<BackendChoice>,
    /// Particle counts of the size sweep; each must be a perfect square (2D) or cube (3D).
    pub sizes: Vec<u64>,
    /// Largest particle count run on the CPU.
    pub cpu_max: u64,
    /// CUDA threads per block of the size sweep.
    pub block_size: u32,
    /// Threads per block of the block sweep (CUDA only; empty = no block sweep).
    pub block_sizes: Vec<u32>,
    /// Particle count of the block sweep (a perfect square, or cube in 3D).
    pub block_sweep_n: u64,
    /// Smoothing length over spacing, one size sweep per value.
    pub h_over_dr: Vec<f64>,
    /// Neighbour-grid cells per support radius of every point (particles.cells_per_support);
    /// None = the scene default.
    pub cells_per_support: Option<u32>,
    /// Grid cells along x per transverse cell of every point (particles.x_split); None = the
    /// scene default.
    pub x_split: Option<u32>,
    /// The density of every point ("summation" or "continuity"); None = the scene's (summation).
    pub density: Option<String>,
    /// CUDA kernels with relaxed float arithmetic (`BackendOptions::fast_math`).
    pub fast_math: bool,
    /// Timed steps per point; None = about [`TARGET_SECONDS`] of wall time per point.
    pub steps: Option<u64>,
    /// Untimed steps before the timed ones.
    pub warmup: u64,
    /// Output folder.
    pub out: PathBuf,
    /// No progress lines.
    pub quiet: bool,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            dim: 2,
            backends: vec![BackendChoice::Auto],
            sizes: DEFAULT_SIZES.to_vec(),
            cpu_max: DEFAULT_CPU_MAX,
            block_size: DEFAULT_BLOCK_SIZE,
            block_sizes: DEFAULT_BLOCK_SIZES.to_vec(),
            block_sweep_n: DEFAULT_BLOCK_SWEEP_N,
            h_over_dr: vec![2.0],
            cells_per_support: None,
            x_split: None,
            density: None,
            fast_math: false,
            steps: None,
            warmup: 10,
            out: PathBuf::from("out/bench"),
            quiet: false,
        }
    }
}

/// One measured point.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct BenchRow {
    /// "size" (time over N) or "block" (time over threads per block).
    pub sweep: String,
    /// "cpu" or "cuda".
    pub backend: String,
    /// CPU model and threads, or GPU name.
    pub device: String,
    pub dim: usize,
    /// Fluid particles.
    pub n: u64,
    pub h_over_dr: f64,
    /// CUDA threads per block.
    pub block_size: Option<u32>,
    /// CPU rayon threads.
    pub threads: Option<usize>,
    pub warmup: u64,
    /// Timed steps.
    pub steps: u64,
    /// Fixed time step (s).
    pub dt: f64,
    /// Wall time of the timed steps (s).
    pub seconds: f64,
    pub ms_per_step: f64,
    pub particle_steps_per_s: f64,
    /// `Backend::memory_bytes()`.
    pub memory_bytes: u64,
    pub bytes_per_particle: f64,
    /// MiB (2^20 bytes) per million particles.
    pub mib_per_million: f64,
    /// Kernel origin: "nvcc PTX (...)" / "NVRTC (...)" on CUDA, "rayon" on the CPU.
    pub kernels: String,
    /// Neighbour-grid cells per support radius (1 = the paper's 2h cells).
    pub cells_per_support: u32,
    /// Grid cells along x per transverse cell.
    pub x_split: u32,
}

/// The columns of `bench.csv`, in order.
pub const CSV_HEADER: &str = "sweep,backend,device,dim,n,h_over_dr,block_size,threads,warmup,steps,dt,seconds,\
ms_per_step,particle_steps_per_s,memory_bytes,bytes_per_particle,mib_per_million,kernels,cells_per_support,x_split";

/// One planned point.
#[derive(Clone, Debug)]
struct Point {
    sweep: &'static str,
    backend: BackendChoice,
    n: u64,
    h_over_dr: f64,
    block: u32,
    scene: Scene,
}

fn backend_name(b: BackendChoice) -> &'static str {
    match b {
        BackendChoice::Cpu => "cpu",
        BackendChoice::Cuda => "cuda",
        BackendChoice::Auto => "auto",
    }
}

/// The integer `dim`-th root of `n` when `n` is a perfect square (dim 2) or cube (dim 3).
fn exact_root(n: u64, dim: usize) -> Option<u64> {
    let r = (n as f64).powf(1.0 / dim as f64).round() as u64;
    (r.checked_pow(dim as u32) == Some(n)).then_some(r)
}

/// The side of the square (2D) or cubic (3D) lattice of `n` particles, or an error naming the
/// nearest squares or cubes.
fn side_of(n: u64, dim: usize, flag: &str) -> Result<u32> {
    let (what, eg) = if dim == 3 { ("cube", "32768 (32^3)") } else { ("square", "4096 (64^2)") };
    if n == 0 {
        bail!("{flag}: 0 particles; give a perfect {what} such as {eg}");
    }
    let Some(r) = exact_root(n, dim) else {
        let mut lo = (n as f64).powf(1.0 / dim as f64).floor() as u64;
        while (lo + 1).pow(dim as u32) <= n {
            lo += 1;
        }
        while lo > 1 && lo.pow(dim as u32) > n {
            lo -= 1;
        }
        let hi = lo + 1;
        let (p, layout) = if dim == 3 {
            (3, "the 3D cavity lays out cbrt(N) x cbrt(N) x cbrt(N) particles")
        } else {
            (2, "the 2D cavity lays out sqrt(N) x sqrt(N) particles")
        };
        bail!(
            "{flag}: {n} is not a perfect {what}; {layout}, use {} ({lo}^{p}) or {} ({hi}^{p})",
            lo.pow(p),
            hi.pow(p)
        );
    };
    u32::try_from(r).map_err(|_| anyhow!("{flag}: {n} particles is too many"))
}

/// The fixed time step of a scene: min(2.5e-5, half the stability limit at the lid speed).
pub fn fixed_dt(scene: &Scene) -> f64 {
    let nu = scene.phases.iter().map(|p| p.viscosity / p.density).fold(0.0, f64::max);
    let c = timestep::candidates(&Limits::default(), scene.h(), scene.eos.sound_speed, scene.max_wall_speed(), nu, 0.0);
    DT_MAX.min(0.5 * c.min())
}

/// The 2D cavity scene for `n` particles at `h_over_dr`, with its fixed time step set.
pub fn scene_for(n: u64, h_over_dr: f64, flag: &str) -> Result<Scene> {
    scene_for_dim(2, n, h_over_dr, flag)
}

/// The cavity scene of dimension `dim` (the 3D one is the cube) for `n` particles.
pub fn scene_for_dim(dim: usize, n: u64, h_over_dr: f64, flag: &str) -> Result<Scene> {
    let res = side_of(n, dim, flag)?;
    if !(h_over_dr.is_finite()) {
        bail!("--h-over-dr {h_over_dr}: must be a finite number (the paper uses 2)");
    }
    let mut base = if dim == 3 {
        Scene::from_toml(CAVITY3D_RE1000, "cases/cavity3d_re1000.toml")?
    } else {
        Scene::from_toml(CAVITY_RE1000, "cases/cavity_re1000.toml")?
    };
    base.output.vtk = false;
    let s = base
        .with_overrides(&[format!("particles.resolution={res}"), format!("particles.h_over_dr={h_over_dr:?}")])
        .with_context(|| format!("N = {n}, h/dr = {h_over_dr}"))?;
    s.validate().map_err(|e| anyhow!("N = {n}, h/dr = {h_over_dr}: {e}"))?;
    let dt = fixed_dt(&s);
    let s = s.with_overrides(&[format!("time.dt={dt:?}")])?;
    // the grid and kernel checks of the solver, before any point runs
    crate::setup::params(&s, n as usize).map_err(|e| anyhow!("N = {n}, h/dr = {h_over_dr}: {e}"))?;
    Ok(s)
}

/// Expand `Auto` and drop duplicates, CPU first.
fn expand_backends(list: &[BackendChoice]) -> Vec<BackendChoice> {
    let gpu = list.contains(&BackendChoice::Auto) && backend::cuda::device_available();
    let cpu = list.iter().any(|b| matches!(b, BackendChoice::Cpu | BackendChoice::Auto));
    let cuda = list.contains(&BackendChoice::Cuda) || gpu;
    let mut out = Vec::new();
    if cpu {
        out.push(BackendChoice::Cpu);
    }
    if cuda {
        out.push(BackendChoice::Cuda);
    }
    out
}

/// Check the configuration and lay out every point before anything runs.
fn plan(cfg: &BenchConfig) -> Result<Vec<Point>> {
    if cfg.dim != 2 && cfg.dim != 3 {
        bail!("--dim {}: the benchmark cavity is 2D or 3D (give --dim 2 or --dim 3)", cfg.dim);
    }
    let backends = expand_backends(&cfg.backends);
    if backends.is_empty() {
        bail!("no backend selected: use --backends cpu, cuda or both");
    }
    let cuda = backends.contains(&BackendChoice::Cuda);
    if cuda && !backend::cuda::device_available() {
        bail!("--backends cuda: no CUDA device on this machine (see `sphgpu info`); use --backends cpu");
    }
    if cfg.sizes.is_empty() {
        bail!("--sizes is empty: give particle counts, e.g. --sizes 4096,65536");
    }
    if cfg.h_over_dr.is_empty() {
        bail!("--h-over-dr is empty: give at least one value, e.g. --h-over-dr 2");
    }
    if cfg.steps == Some(0) {
        bail!("--steps 0: time at least one step (or leave --steps out to aim at ~1.5 s per point)");
    }
    for &b in cfg.block_sizes.iter().chain(std::iter::once(&cfg.block_size)) {
        if !(32..=1024).contains(&b) || b % 32 != 0 {
            bail!("{b} threads per block: must be a multiple of the warp size 32 between 32 and 1024");
        }
    }
    let mut sizes = cfg.sizes.clone();
    sizes.sort_unstable();
    sizes.dedup();
    let mut hrs: Vec<f64> = Vec::new();
    for &h in &cfg.h_over_dr {
        if !hrs.contains(&h) {
            hrs.push(h);
        }
    }
    if let Some(m) = cfg.cells_per_support {
        if m > 3 {
            bail!("--cells-per-support {m}: must be 0 (automatic), 1 (the paper's 2h cells), 2 or 3");
        }
    }
    if let Some(sx) = cfg.x_split {
        if sx > 4 {
            bail!("--x-split {sx}: must be 0 (automatic) or 1 to 4 (grid cells along x per transverse cell)");
        }
    }
    // the scene of one point, with the grid overrides of the configuration
    let scene_at = |n: u64, hr: f64, flag: &str| -> Result<Scene> {
        let s = scene_for_dim(cfg.dim, n, hr, flag)?;
        let mut set = Vec::new();
        if let Some(m) = cfg.cells_per_support {
            set.push(format!("particles.cells_per_support={m}"));
        }
        if let Some(sx) = cfg.x_split {
            set.push(format!("particles.x_split={sx}"));
        }
        if let Some(d) = &cfg.density {
            set.push(format!("density={d:?}"));
        }
        let s = s.with_overrides(&set)?;
        s.validate()?;
        Ok(s)
    };
    let mut points = Vec::new();
    for &be in &backends {
        for &hr in &hrs {
            for &n in &sizes {
                let scene = scene_at(n, hr, "--sizes")?;
                if be == BackendChoice::Cpu && n > cfg.cpu_max {
                    continue;
                }
                points.push(Point { sweep: "size", backend: be, n, h_over_dr: hr, block: cfg.block_size, scene });
            }
        }
    }
    if cuda && !cfg.block_sizes.is_empty() {
        let mut blocks = cfg.block_sizes.clone();
        blocks.sort_unstable();
        blocks.dedup();
        for &hr in &hrs {
            let scene = scene_at(cfg.block_sweep_n, hr, "--block-sweep-n")?;
            for &b in &blocks {
                points.push(Point {
                    sweep: "block",
                    backend: BackendChoice::Cuda,
                    n: cfg.block_sweep_n,
                    h_over_dr: hr,
                    block: b,
                    scene: scene.clone(),
                });
            }
        }
    }
    if points.is_empty() {
        bail!(
            "nothing to run: every --sizes value is above --cpu-max {} and no CUDA backend is selected; \
             raise --cpu-max or give smaller sizes",
            cfg.cpu_max
        );
    }
    Ok(points)
}

/// Steps that take about `TARGET_SECONDS`, from a few probe steps (which also warm up).
fn choose_steps(be: &mut dyn Backend) -> Result<u64> {
    let (mut k, mut done, mut spent) = (1u64, 0u64, 0.0f64);
    let per_step = loop {
        let t0 = Instant::now();
        let taken = be.advance(f64::INFINITY, k)?;
        let s = t0.elapsed().as_secs_f64();
        if taken != k {
            bail!("the backend took {taken} of {k} probe steps");
        }
        done += k;
        spent += s;
        if spent >= 0.25 || done >= 100 {
            break s / k as f64; // the largest probe batch
        }
        k *= 2;
    };
    let want = (TARGET_SECONDS / per_step.max(1e-9)).round() as u64;
    Ok(want.clamp(AUTO_STEPS.0, AUTO_STEPS.1))
}

fn run_point(p: &Point, cfg: &BenchConfig) -> Result<BenchRow> {
    let opts =
        BackendOptions { choice: p.backend, block_size: p.block, fast_math: cfg.fast_math, ..Default::default() };
    let mut be = solver::build(&p.scene, &opts)?;
    let info = be.info();
    let n = be.diagnostics()?.particles;
    if cfg.warmup > 0 {
        be.advance(f64::INFINITY, cfg.warmup)?;
    }
    let steps = match cfg.steps {
        Some(s) => s,
        None => choose_steps(be.as_mut())?,
    };
    let t0 = Instant::now();
    let taken = be.advance(f64::INFINITY, steps)?;
    let seconds = t0.elapsed().as_secs_f64();
    if taken != steps {
        bail!("the backend took {taken} of {steps} steps");
    }
    let memory_bytes = be.memory_bytes();
    let d = be.diagnostics()?;
    if d.non_finite > 0 {
        bail!(
            "{} particles became non-finite during the timed steps (dt = {:e} s): the fixed step is too large",
            d.non_finite,
            p.scene.time.dt
        );
    }
    drop(be); // free the (GPU) memory before the next point
    let nf = n.max(1) as f64;
    let bpp = memory_bytes as f64 / nf;
    Ok(BenchRow {
        sweep: p.sweep.into(),
        backend: info.kind.clone(),
        device: info.device.clone(),
        dim: p.scene.dim as usize,
        n,
        h_over_dr: p.h_over_dr,
        block_size: info.block_size,
        threads: (p.backend == BackendChoice::Cpu).then(rayon::current_num_threads),
        warmup: cfg.warmup,
        steps,
        dt: p.scene.time.dt,
        seconds,
        ms_per_step: 1e3 * seconds / steps as f64,
        particle_steps_per_s: nf * steps as f64 / seconds.max(1e-12),
        memory_bytes,
        bytes_per_particle: bpp,
        mib_per_million: bpp * 1e6 / (1u64 << 20) as f64,
        kernels: info.kernels.unwrap_or_else(|| "rayon".into()),
        cells_per_support: crate::setup::cells_per_support(&p.scene, n as usize),
        x_split: crate::setup::x_split(&p.scene, n as usize),
    })
}

/// Run every point of the configuration and return the rows (nothing is written).
///
/// Input errors (bad sizes, lists, block sizes, no GPU) fail before anything runs. A point that
/// fails at run time (a block size a kernel cannot launch, out of device memory, a blown-up run)
/// is left out with a note on stderr, so one bad point does not lose the sweep; see [`run_all`].
pub fn run(cfg: &BenchConfig) -> Result<Vec<BenchRow>> {
    Ok(run_all(cfg)?.0)
}

/// [`run`], also returning one line per point left out.
pub fn run_all(cfg: &BenchConfig) -> Result<(Vec<BenchRow>, Vec<String>)> {
    let points = plan(cfg)?;
    if !cfg.quiet {
        let skipped: Vec<u64> = cfg.sizes.iter().copied().filter(|&n| n > cfg.cpu_max).collect();
        if expand_backends(&cfg.backends).contains(&BackendChoice::Cpu) && !skipped.is_empty() {
            eprintln!("bench: CPU skips N = {skipped:?} (above --cpu-max {})", cfg.cpu_max);
        }
    }
    let mut rows: Vec<BenchRow> = Vec::with_capacity(points.len());
    let mut failed: Vec<String> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let what = format!(
            "{} {} sweep, N = {}, h/dr = {}{}",
            backend_name(p.backend),
            p.sweep,
            p.n,
            p.h_over_dr,
            if p.backend == BackendChoice::Cuda { format!(", block {}", p.block) } else { String::new() }
        );
        // a block-sweep point the size sweep already measured is not run twice
        let same = rows.iter().find(|r| {
            r.sweep == "size"
                && r.backend == "cuda"
                && r.n == p.n
                && r.h_over_dr == p.h_over_dr
                && r.block_size == Some(p.block)
        });
        let row = match (p.sweep, same) {
            ("block", Some(r)) => BenchRow { sweep: "block".into(), ..r.clone() },
            _ => match run_point(p, cfg) {
                Ok(r) => r,
                Err(e) => {
                    let msg = format!("{what}: {}", format!("{e:#}").replace('\n', " "));
                    eprintln!("bench: [{}/{}] left out {msg}", i + 1, points.len());
                    failed.push(msg);
                    continue;
                }
            },
        };
        if !cfg.quiet {
            let extra = match (row.block_size, row.threads) {
                (Some(b), _) => format!("block {b}"),
                (_, Some(t)) => format!("{t} threads"),
                _ => String::new(),
            };
            eprintln!(
                "bench: [{}/{}] {:<4} N = {:>8}  h/dr = {}  {}: {:.4} ms/step ({} steps), {:.3e} particle-steps/s",
                i + 1,
                points.len(),
                row.backend,
                row.n,
                row.h_over_dr,
                extra,
                row.ms_per_step,
                row.steps,
                row.particle_steps_per_s
            );
        }
        rows.push(row);
    }
    if rows.is_empty() {
        bail!("every benchmark point failed; the first: {}", failed.first().map_or("?", |s| s.as_str()));
    }
    Ok((rows, failed))
}

// ------------------------------------------------------------------------------------------------
// Output
// ------------------------------------------------------------------------------------------------

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `bench.csv` text: a header line and one row per point.
pub fn csv_text(rows: &[BenchRow]) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    let opt = |v: Option<String>| v.unwrap_or_default();
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{:e},{:.6e},{:.6e},{:.6e},{},{:.3},{:.3},{},{},{}",
            r.sweep,
            r.backend,
            csv_field(&r.device),
            r.dim,
            r.n,
            r.h_over_dr,
            opt(r.block_size.map(|b| b.to_string())),
            opt(r.threads.map(|t| t.to_string())),
            r.warmup,
            r.steps,
            r.dt,
            r.seconds,
            r.ms_per_step,
            r.particle_steps_per_s,
            r.memory_bytes,
            r.bytes_per_particle,
            r.mib_per_million,
            csv_field(&r.kernels),
            r.cells_per_support,
            r.x_split
        );
    }
    s
}

/// The machine the numbers come from.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    pub cpu_model: String,
    pub logical_cpus: usize,
    pub rayon_threads: usize,
    pub os: String,
    pub arch: String,
    pub cuda_device_available: bool,
    /// Distinct GPU names of the CUDA rows.
    pub gpus: Vec<String>,
}

/// Describe this machine (GPU names taken from the rows).
pub fn machine(rows: &[BenchRow]) -> Machine {
    let mut gpus: Vec<String> = Vec::new();
    for r in rows.iter().filter(|r| r.backend == "cuda") {
        if !gpus.contains(&r.device) {
            gpus.push(r.device.clone());
        }
    }
    Machine {
        cpu_model: crate::backend::cpu::cpu_model(),
        logical_cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        rayon_threads: rayon::current_num_threads(),
        os: std::env::consts::OS.into(),
        arch: std::env::consts::ARCH.into(),
        cuda_device_available: backend::cuda::device_available(),
        gpus,
    }
}

/// Series label of a row: backend and device (threads or block size), plus h/dr when several were run.
fn label(r: &BenchRow, many_h: bool) -> String {
    let mut s = match r.block_size {
        Some(b) => format!("{}: {}, block {b}", r.backend, r.device),
        None => format!("{}: {}", r.backend, r.device),
    };
    if many_h {
        let _ = write!(s, ", h/dr = {}", r.h_over_dr);
    }
    s
}

/// Group `(key, x, y)` into series in first-seen key order, points sorted by x.
fn series_of(items: impl Iterator<Item = (String, f64, f64)>, style: plots::Style) -> Vec<plots::Series> {
    let mut out: Vec<plots::Series> = Vec::new();
    for (key, x, y) in items {
        match out.iter_mut().find(|s| s.label == key) {
            Some(s) => s.points.push((x, y)),
            None => out.push(plots::Series { label: key, points: vec![(x, y)], style }),
        }
    }
    for s in &mut out {
        s.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out
}

/// Group rows into series by `key`.
fn group<'a>(
    rows: impl Iterator<Item = &'a BenchRow>,
    key: impl Fn(&BenchRow) -> String,
    xy: impl Fn(&BenchRow) -> (f64, f64),
    style: plots::Style,
) -> Vec<plots::Series> {
    series_of(
        rows.map(|r| {
            let (x, y) = xy(r);
            (key(r), x, y)
        }),
        style,
    )
}

/// Speed-up CUDA over CPU per (h/dr, N) where both ran in the size sweep: (h/dr, N, factor).
pub fn speedups(rows: &[BenchRow]) -> Vec<(f64, u64, f64)> {
    let mut out = Vec::new();
    for g in rows.iter().filter(|r| r.sweep == "size" && r.backend == "cuda") {
        if let Some(c) =
            rows.iter().find(|r| r.sweep == "size" && r.backend == "cpu" && r.n == g.n && r.h_over_dr == g.h_over_dr)
        {
            out.push((g.h_over_dr, g.n, c.ms_per_step / g.ms_per_step));
        }
    }
    out
}

/// The PNG charts; returns the files written.
pub fn write_charts(dir: &Path, rows: &[BenchRow]) -> Result<Vec<PathBuf>> {
    use plots::{Chart, Series, Style};
    let mut written = Vec::new();
    let mut hs: Vec<f64> = Vec::new();
    for r in rows {
        if !hs.contains(&r.h_over_dr) {
            hs.push(r.h_over_dr);
        }
    }
    let many_h = hs.len() > 1;
    let dims = if rows.iter().all(|r| r.dim == 3) { "3D lid-driven cube" } else { "2D lid-driven cavity" };
    let size_rows = || rows.iter().filter(|r| r.sweep == "size");
    if size_rows().next().is_some() {
        // (a) time per step
        let mut series = group(size_rows(), |r| label(r, many_h), |r| (r.n as f64, r.ms_per_step), Style::LinePoints);
        // a dashed line proportional to N through the first point of the first series
        if let Some(&(x0, y0)) = series.first().and_then(|s| s.points.first()) {
            let xmax = size_rows().map(|r| r.n as f64).fold(x0, f64::max);
            if xmax > x0 {
                series.push(Series {
                    label: "linear in N".into(),
                    points: vec![(x0, y0), (xmax, y0 * xmax / x0)],
                    style: Style::Dashed,
                });
            }
        }
        let p = dir.join("time_per_step.png");
        plots::line_chart(
            &p,
            &Chart {
                title: format!("Time per step, {dims}"),
                x_label: "particles N".into(),
                y_label: "ms per step".into(),
                log_x: true,
                log_y: true,
                series,
                ..Default::default()
            },
        )?;
        written.push(p);
        // (b) throughput
        let p = dir.join("throughput.png");
        plots::line_chart(
            &p,
            &Chart {
                title: "Particle-steps per second".into(),
                x_label: "particles N".into(),
                y_label: "particle-steps / s".into(),
                log_x: true,
                log_y: true,
                series: group(
                    size_rows(),
                    |r| label(r, many_h),
                    |r| (r.n as f64, r.particle_steps_per_s),
                    Style::LinePoints,
                ),
                ..Default::default()
            },
        )?;
        written.push(p);
        // (e) memory per particle, from zero so that small differences do not look large
        let top = size_rows().map(|r| r.bytes_per_particle).fold(0.0, f64::max);
        let p = dir.join("memory.png");
        plots::line_chart(
            &p,
            &Chart {
                title: "Backend memory per particle".into(),
                x_label: "particles N".into(),
                y_label: "bytes per particle".into(),
                log_x: true,
                log_y: false,
                y_range: (top > 0.0 && top.is_finite()).then_some((0.0, 1.15 * top)),
                series: group(
                    size_rows(),
                    |r| label(r, many_h),
                    |r| (r.n as f64, r.bytes_per_particle),
                    Style::LinePoints,
                ),
                ..Default::default()
            },
        )?;
        written.push(p);
    }
    // (c) speed-up
    let sp = speedups(rows);
    if !sp.is_empty() {
        let top = sp.iter().map(|x| x.2).fold(1.0, f64::max);
        let (xa, xb) = sp.iter().fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x.1 as f64), b.max(x.1 as f64)));
        let mut series = series_of(
            sp.into_iter().map(|(h, n, f)| {
                let key = if many_h { format!("cuda / cpu, h/dr = {h}") } else { "cuda / cpu".into() };
                (key, n as f64, f)
            }),
            Style::LinePoints,
        );
        if xb > xa {
            series.push(Series {
                label: "break-even".into(),
                points: vec![(xa, 1.0), (xb, 1.0)],
                style: Style::Dashed,
            });
        }
        let p = dir.join("speedup.png");
        plots::line_chart(
            &p,
            &Chart {
                title: "Speed-up of the CUDA backend over the CPU backend".into(),
                x_label: "particles N".into(),
                y_label: "CPU time / GPU time per step".into(),
                log_x: true,
                y_range: Some((0.0, 1.3 * top)),
                series,
                ..Default::default()
            },
        )?;
        written.push(p);
    }
    // (d) threads per block
    let block_rows = || rows.iter().filter(|r| r.sweep == "block");
    if block_rows().next().is_some() {
        let n = block_rows().map(|r| r.n).max().unwrap_or(0);
        let p = dir.join("block_size.png");
        plots::line_chart(
            &p,
            &Chart {
                title: format!("Threads per block, N = {n}"),
                x_label: "threads per block".into(),
                y_label: "ms per step".into(),
                log_x: true,
                series: group(
                    block_rows(),
                    |r| format!("{}: {}, h/dr = {}", r.backend, r.device, r.h_over_dr),
                    |r| (r.block_size.unwrap_or(0) as f64, r.ms_per_step),
                    Style::LinePoints,
                ),
                ..Default::default()
            },
        )?;
        written.push(p);
    }
    Ok(written)
}

/// Write `bench.csv`, `bench.json` and the charts into `dir` (created if missing); returns the files.
pub fn write_outputs(dir: &Path, cfg: &BenchConfig, rows: &[BenchRow]) -> Result<Vec<PathBuf>> {
    write_outputs_with(dir, cfg, rows, &[])
}

/// [`write_outputs`], recording the points left out (`left_out` in `bench.json`).
pub fn write_outputs_with(
    dir: &Path,
    cfg: &BenchConfig,
    rows: &[BenchRow],
    left_out: &[String],
) -> Result<Vec<PathBuf>> {
    output::prepare_dir(dir)?;
    let csv = dir.join("bench.csv");
    output::write_atomic(&csv, csv_text(rows).as_bytes())?;
    let json = dir.join("bench.json");
    let unix = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let record = serde_json::json!({
        "sphgpu_version": env!("CARGO_PKG_VERSION"),
        "scene": if cfg.dim == 3 { "cases/cavity3d_re1000.toml" } else { "cases/cavity_re1000.toml" },
        "unix_time": unix,
        "machine": machine(rows),
        "config": cfg,
        "speedups": speedups(rows).iter().map(|&(h, n, f)| serde_json::json!({"h_over_dr": h, "n": n, "cuda_over_cpu": f})).collect::<Vec<_>>(),
        "left_out": left_out,
        "rows": rows,
    });
    output::write_atomic(&json, serde_json::to_string_pretty(&record)?.as_bytes())?;
    let mut files = vec![csv, json];
    files.extend(write_charts(dir, rows)?);
    Ok(files)
}

/// The summary table printed at the end.
pub fn table(rows: &[BenchRow]) -> String {
    let sp = speedups(rows);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<6} {:<5} {:>8} {:>5} {:>10} {:>6} {:>11} {:>14} {:>10} {:>9}",
        "sweep", "back", "N", "h/dr", "block/thr", "steps", "ms/step", "part-steps/s", "B/particle", "speed-up"
    );
    for r in rows {
        let bt = match (r.block_size, r.threads) {
            (Some(b), _) => format!("b{b}"),
            (_, Some(t)) => format!("t{t}"),
            _ => "-".into(),
        };
        let up = if r.sweep == "size" && r.backend == "cuda" {
            sp.iter()
                .find(|&&(h, n, _)| h == r.h_over_dr && n == r.n)
                .map_or("-".into(), |&(_, _, f)| format!("{f:.1}x"))
        } else {
            "-".into()
        };
        let _ = writeln!(
            s,
            "{:<6} {:<5} {:>8} {:>5} {:>10} {:>6} {:>11.4} {:>14.3e} {:>10.1} {:>9}",
            r.sweep,
            r.backend,
            r.n,
            r.h_over_dr,
            bt,
            r.steps,
            r.ms_per_step,
            r.particle_steps_per_s,
            r.bytes_per_particle,
            up
        );
    }
    s
}

/// `sphgpu bench`: prepare the folder, run, write, print the table.
pub fn bench(cfg: &BenchConfig) -> Result<Vec<BenchRow>> {
    plan(cfg)?; // input errors before the folder is touched
    output::prepare_dir(&cfg.out)?;
    let (rows, left_out) = run_all(cfg)?;
    let files = write_outputs_with(&cfg.out, cfg, &rows, &left_out)?;
    let m = machine(&rows);
    println!("sphgpu bench: {}D cavity (Re 1000), CPU {} ({} rayon threads)", cfg.dim, m.cpu_model, m.rayon_threads);
    for g in &m.gpus {
        println!("sphgpu bench: GPU {g}");
    }
    print!("{}", table(&rows));
    for l in &left_out {
        println!("left out: {l}");
    }
    if !cfg.quiet {
        let names: Vec<String> =
            files.iter().map(|f| f.file_name().map_or(String::new(), |s| s.to_string_lossy().into_owned())).collect();
        eprintln!("bench: wrote {} in {}", names.join(", "), cfg.out.display());
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(tag: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        std::env::temp_dir().join(format!("sphgpu-bench-{tag}-{}-{nanos}", std::process::id()))
    }

    #[test]
    fn tiny_cpu_sweep_writes_csv_and_charts() {
        let dir = temp_dir("tiny");
        let cfg = BenchConfig {
            backends: vec![BackendChoice::Cpu],
            sizes: vec![256, 1024],
            steps: Some(3),
            warmup: 0,
            out: dir.clone(),
            quiet: true,
            ..Default::default()
        };
        let rows = run(&cfg).unwrap();
        let files = write_outputs(&dir, &cfg, &rows).unwrap();
        let csv = std::fs::read_to_string(dir.join("bench.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        assert_eq!(lines.len(), 3, "{csv}");
        let cols: Vec<&str> = CSV_HEADER.split(',').collect();
        let ms_col = cols.iter().position(|c| *c == "ms_per_step").unwrap();
        let n_col = cols.iter().position(|c| *c == "n").unwrap();
        for (line, n) in lines[1..].iter().zip([256, 1024]) {
            // the device field is quoted and may hold commas: split after unquoting
            let mut fields = Vec::new();
            let (mut cur, mut q) = (String::new(), false);
            for ch in line.chars() {
                match ch {
                    '"' => q = !q,
                    ',' if !q => fields.push(std::mem::take(&mut cur)),
                    c => cur.push(c),
                }
            }
            fields.push(cur);
            assert_eq!(fields.len(), cols.len(), "{line}");
            assert_eq!(fields[n_col], n.to_string());
            let ms: f64 = fields[ms_col].parse().unwrap();
            assert!(ms > 0.0 && ms.is_finite(), "{line}");
        }
        for name in ["time_per_step.png", "throughput.png", "memory.png"] {
            let p = dir.join(name);
            assert!(p.is_file() && std::fs::metadata(&p).unwrap().len() > 1000, "{name} missing");
            assert!(files.contains(&p));
        }
        assert!(dir.join("bench.json").is_file());
        assert!(rows.iter().all(|r| r.steps == 3 && r.bytes_per_particle > 0.0 && r.threads.is_some()));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn tiny_cpu_sweep_in_3d() {
        let dir = temp_dir("tiny3d");
        let cfg = BenchConfig {
            dim: 3,
            backends: vec![BackendChoice::Cpu],
            sizes: vec![4096],
            steps: Some(2),
            warmup: 0,
            out: dir.clone(),
            quiet: true,
            ..Default::default()
        };
        let rows = run(&cfg).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!((rows[0].dim, rows[0].n), (3, 4096));
        write_outputs(&dir, &cfg, &rows).unwrap();
        assert!(dir.join("time_per_step.png").is_file());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The CUDA charts (speed-up, block size) from made-up rows, since CI machines have no GPU.
    #[test]
    fn all_charts_from_synthetic_rows() {
        let dir = temp_dir("charts");
        std::fs::create_dir_all(&dir).unwrap();
        let row = |sweep: &str, backend: &str, n: u64, h: f64, block: Option<u32>, ms: f64| BenchRow {
            sweep: sweep.into(),
            backend: backend.into(),
            device: if backend == "cuda" {
                "NVIDIA Test GPU (sm_90)".into()
            } else {
                "Test CPU, 2 rayon threads".into()
            },
            dim: 2,
            n,
            h_over_dr: h,
            block_size: block,
            threads: (backend == "cpu").then_some(2),
            warmup: 10,
            steps: 100,
            dt: 2.5e-5,
            seconds: ms / 10.0,
            ms_per_step: ms,
            particle_steps_per_s: n as f64 / ms * 1e3,
            memory_bytes: 70 * n,
            bytes_per_particle: 70.0,
            mib_per_million: 70.0 * 1e6 / 1048576.0,
            kernels: if backend == "cuda" { "NVRTC (compute_90)".into() } else { "rayon".into() },
            cells_per_support: 1,
            x_split: 1,
        };
        let mut rows = Vec::new();
        for h in [2.0, 1.3] {
            for n in [256u64, 4096, 65536] {
                rows.push(row("size", "cpu", n, h, None, n as f64 * 4e-4 * h));
                rows.push(row("size", "cuda", n, h, Some(256), 0.05 + n as f64 * 1e-6 * h));
            }
            for b in DEFAULT_BLOCK_SIZES {
                rows.push(row("block", "cuda", 65536, h, Some(b), 0.1 + 10.0 / b as f64));
            }
        }
        let files = write_charts(&dir, &rows).unwrap();
        for name in ["time_per_step.png", "throughput.png", "memory.png", "speedup.png", "block_size.png"] {
            assert!(files.contains(&dir.join(name)), "{name} not written");
            assert!(std::fs::metadata(dir.join(name)).unwrap().len() > 1000);
        }
        let sp = speedups(&rows);
        assert_eq!(sp.len(), 6);
        let t = table(&rows);
        assert_eq!(t.lines().count(), rows.len() + 1);
        assert!(t.contains('x'), "{t}");
        // one point only still draws
        let files = write_charts(&dir, &rows[..1]).unwrap();
        assert_eq!(files.len(), 3);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rejects_bad_input_with_one_line_errors() {
        let cfg = |sizes: Vec<u64>| BenchConfig {
            backends: vec![BackendChoice::Cpu],
            sizes,
            out: temp_dir("bad"),
            quiet: true,
            ..Default::default()
        };
        let e = run(&cfg(vec![1000])).unwrap_err().to_string();
        assert!(e.contains("not a perfect square") && e.contains("961") && e.contains("1024"), "{e}");
        let e = run(&BenchConfig { dim: 3, ..cfg(vec![4000]) }).unwrap_err().to_string();
        assert!(e.contains("not a perfect cube") && e.contains("3375 (15^3)") && e.contains("4096 (16^3)"), "{e}");
        let e = run(&BenchConfig { dim: 4, ..cfg(vec![4096]) }).unwrap_err().to_string();
        assert!(e.contains("--dim 4"), "{e}");
        let e = run(&cfg(vec![])).unwrap_err().to_string();
        assert!(e.contains("--sizes is empty"), "{e}");
        let e = run(&BenchConfig { cpu_max: 100, ..cfg(vec![256]) }).unwrap_err().to_string();
        assert!(e.contains("nothing to run"), "{e}");
        let e = run(&BenchConfig { h_over_dr: vec![0.5], ..cfg(vec![256]) }).unwrap_err().to_string();
        assert!(e.contains("h_over_dr"), "{e}");
        assert!(!e.contains('\n'));
    }

    #[test]
    fn dt_is_capped_and_below_the_limit() {
        let s = scene_for(4096, 2.0, "--sizes").unwrap();
        assert_eq!(s.particles.resolution, 64);
        assert_eq!(s.time.dt, DT_MAX);
        let s = scene_for(4_194_304, 2.0, "--sizes").unwrap();
        let c = timestep::candidates(&Limits::default(), s.h(), 10.0, 1.0, 0.001, 0.0);
        assert!((s.time.dt - 0.5 * c.min()).abs() < 1e-15, "{}", s.time.dt);
        let s = scene_for_dim(3, 16_777_216, 2.0, "--sizes").unwrap();
        assert_eq!((s.dim, s.particles.resolution), (3, 256));
        assert!(s.time.dt <= DT_MAX);
    }
}
