//! Command line: `sphgpu run | validate | info | bench`. `main.rs` is one call into [`main`].

use crate::backend::{BackendChoice, BackendOptions};
use crate::scene::Scene;
use crate::solver::{self, RunOptions};
use crate::validate::cavity;
use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(name = "sphgpu", version, about = "Weakly-compressible multiphase SPH on GPUs and CPUs (Szewc 2014)")]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scene (default: the built-in lid-driven cavity at Re = 100, 64 x 64 particles).
    Run(RunArgs),
    /// Run a validation case and compare it with its reference; exits non-zero above the bound.
    Validate(ValidateArgs),
    /// Stability map of the cavity: dt / limit x c / U x Re x resolution, each run classified.
    Stability(StabilityArgs),
    /// Print the backends available on this machine.
    Info(CommonArgs),
    /// Time steps of the cavity (2D, or the 3D cube with --dim 3) over particle counts and CUDA block
    /// sizes (the paper's performance figures); writes bench.csv, bench.json and PNG charts.
    Bench(BenchArgs),
    /// Rewrite the generated tables (and redraw the generated charts) of README.md and docs/*.md
    /// from the result files they name (docs/results/); --check only reports the stale ones (exit 1).
    Docs(DocsArgs),
    // ---- MPI (issue #7; src/mpi/): `mpirun -n N sphgpu mpi-run SCENE`, only with --features mpi ----
    /// Run a scene decomposed into slabs over MPI ranks: `mpirun -n N sphgpu mpi-run [SCENE]` (see docs/mpi.md).
    #[cfg(feature = "mpi")]
    MpiRun(crate::mpi::MpiRunArgs),
    /// Not in this build: needs `--features mpi`.
    #[cfg(not(feature = "mpi"))]
    #[command(hide = true)]
    MpiRun(NoMpiArgs),
    // ---- end MPI ----
}

// ---- MPI (issue #7): the subcommand's entry; without the feature a clear error ----
#[cfg(feature = "mpi")]
fn mpi_run_cmd(a: crate::mpi::MpiRunArgs) -> Result<()> {
    crate::mpi::run_cmd(a)
}

/// Whatever follows `mpi-run` in a build without MPI.
#[cfg(not(feature = "mpi"))]
#[derive(Args, Debug)]
pub struct NoMpiArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub rest: Vec<String>,
}

#[cfg(not(feature = "mpi"))]
fn mpi_run_cmd(_: NoMpiArgs) -> Result<()> {
    bail!(
        "this sphgpu was built without MPI: rebuild with `cargo build --release --features mpi` (needs OpenMPI and libclang, see README.md, section MPI)"
    )
}
// ---- end MPI ----

/// Threads per block: a multiple of 32 in 32..=1024.
fn parse_block_size(s: &str) -> std::result::Result<u32, String> {
    let v: u32 = s.parse().map_err(|_| format!("`{s}` is not a whole number"))?;
    if !(32..=1024).contains(&v) || v % 32 != 0 {
        return Err(format!("{v} threads per block: must be a multiple of the warp size 32 between 32 and 1024"));
    }
    Ok(v)
}

#[derive(Args, Debug, Clone)]
pub struct CommonArgs {
    /// Backend: auto (CUDA when a GPU is present, else CPU), cpu or cuda.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// CUDA threads per block (multiple of 32, 32..=1024).
    #[arg(long, default_value_t = 256, value_parser = parse_block_size)]
    pub block_size: u32,
    /// Rayon threads for the CPU backend (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// CUDA: relaxed float arithmetic in the kernels (flush-to-zero, approximate square root
    /// and division), compiled by NVRTC. ~18% faster on the paper's 262,144-particle cavity; the
    /// Re = 100 cavity stays within its bound (docs/performance.md). Off: IEEE, as the CPU backend.
    #[arg(long)]
    pub fast_math: bool,
}

/// The scene of a run: a file (or the built-in cavity) and the overrides of the command line
/// (`run` and `mpi-run`).
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// Scene file (TOML); see cases/ and docs/scenes.md (default: the built-in cavity).
    pub scene: Option<PathBuf>,
    /// Override a scene value by its dotted key path, e.g. --set eos.sound_speed=20 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Shortcut for --set time.t_end=SECONDS.
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub t_end: Option<f64>,
    /// Shortcut for --set time.dt=SECONDS (0 = adaptive).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub dt: Option<f64>,
}

impl SceneArgs {
    /// The --set list with the --t-end and --dt shortcuts appended.
    pub fn overrides(&self) -> Vec<String> {
        let mut sets = self.sets.clone();
        if let Some(t) = self.t_end {
            sets.push(format!("time.t_end={t}"));
        }
        if let Some(dt) = self.dt {
            sets.push(format!("time.dt={dt}"));
        }
        sets
    }

    /// The scene file (or the built-in cavity) with the overrides applied.
    pub fn load(&self) -> Result<Scene> {
        let base = match &self.scene {
            Some(p) => Scene::load(p)?,
            None => Scene::default_cavity(),
        };
        base.with_overrides(&self.overrides())
    }
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub input: SceneArgs,
    #[command(flatten)]
    pub common: CommonArgs,
    /// Output folder (default: out/<scene name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar or summary.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print per-stage timers at the end.
    #[arg(short, long)]
    pub verbose: bool,
    /// Write DIR/checkpoint.bin every SECONDS of simulated time (at output times; 0 = none);
    /// Ctrl-C always writes one. A resumed run keeps the interval it was started with unless
    /// given another.
    #[arg(long, value_name = "SECONDS")]
    pub checkpoint_every: Option<f64>,
    /// Continue the run whose checkpoint is in DIR (its scene, with --set/--t-end applied), writing into DIR.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
pub struct ValidateArgs {
    /// Case: cavity-re100, cavity-re1000, cavity-re10000, cavity3d-re100, cavity3d-re1000,
    /// dambreak3d, droplet, taylor-green, poiseuille, hydrostatic, or all (every case, or those
    /// given with --cases; a summary table goes to the output folder).
    pub case: String,
    /// With `all`: the cases to run, comma-separated (default: every case).
    #[arg(long, value_delimiter = ',')]
    pub cases: Vec<String>,
    /// Droplet: particles across the box (default 120, the paper's).
    #[arg(long)]
    pub resolution: Option<u32>,
    /// Resolution ladder, particles across: taylor-green / poiseuille / hydrostatic (default 32,64,128 / 16,32,64 / 16,32,64); for a cavity case each rung is a full validation and a ladder table (ladder.csv) and charts are written; a rung the watchdog stops is a row with its reason, the ladder goes on, and the command exits non-zero.
    #[arg(long, value_delimiter = ',')]
    pub ladder: Vec<u32>,
    /// taylor-green / poiseuille / cavity ladders: backends of the ladder, comma-separated (default: the --backend one).
    #[arg(long, value_delimiter = ',', value_enum)]
    pub backends: Vec<BackendChoice>,
    /// Cavity ladders: CUDA threads per block to run each rung at, comma-separated (default: --block-size).
    #[arg(long, value_delimiter = ',', value_parser = parse_block_size)]
    pub block_sizes: Vec<u32>,
    /// Cavity ladders: density forms to run each rung with, comma-separated: summation,
    /// continuity (default: the scene's).
    #[arg(long, value_delimiter = ',')]
    pub densities: Vec<String>,
    /// Cavity ladders: a scene variant to run each rung with, `LABEL:KEY=VALUE[;KEY=VALUE...]`
    /// (the --set overrides of that variant; `LABEL:` alone is the scene as given); repeat the
    /// flag for several, e.g. `--variant plain: --variant shift6:particles.shifting=6`.
    #[arg(long = "variant", value_name = "LABEL:KEY=VALUE[;...]", value_parser = parse_variant)]
    pub variants: Vec<(String, Vec<String>)>,
    /// Droplet: Lamb periods to run (default 3.5).
    #[arg(long)]
    pub periods: Option<f64>,
    /// Droplet: surface-tension coefficients of the sweep, N/m (default 0.25,0.5,1,2,4).
    #[arg(long, value_delimiter = ',')]
    pub sigma: Vec<f64>,
    /// Droplet: capillary number Ca = mu_D u0 / sigma, which sets u0 at each sigma (default 0.065,
    /// the paper's).
    #[arg(long, value_name = "CA")]
    pub ca: Option<f64>,
    /// Droplet: Ca^2/We = mu_D^2 / (R sigma rho_D) = Oh^2, which sets the drop's viscosity at
    /// each sigma, the gas's a hundredth of it (default 0.055, the paper's; the better-conditioned
    /// case of docs/validation.md is --ca 0.04875 --ca2-over-we 0.0034375: u0 x 3, viscosities / 4).
    #[arg(long, value_name = "OH2")]
    pub ca2_over_we: Option<f64>,
    /// Droplet: refit recorded deformation histories (droplet_history_sigma*.csv of an earlier
    /// run) instead of running: both offset models (constant, as the validation, and relaxing)
    /// from 0.25 / 0.5 / 0.75 / 1 T_Lamb, against the references of the scene with one --sigma
    /// (default 1), the run's --resolution (default 120: the references are those of the drop that
    /// lattice builds) and its --set overrides; table to the terminal and OUT/droplet_refit.csv.
    #[arg(long, value_name = "HISTORY.csv")]
    pub refit: Vec<PathBuf>,
    #[command(flatten)]
    pub common: CommonArgs,
    /// Output folder (default: out/validate/<case>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a scene value, as for `run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    #[arg(short, long)]
    pub quiet: bool,
    /// A single cavity case: write OUT/checkpoint.bin every SECONDS of simulated time (at output
    /// times; 0 = none); Ctrl-C (SIGINT) always writes one. A resumed validation keeps the
    /// interval it was started with unless given another.
    #[arg(long, value_name = "SECONDS")]
    pub checkpoint_every: Option<f64>,
    /// Cavity cases: compare with the reference every SECONDS of simulated time during the run
    /// too (each row from the profiles averaged over the 1 s before it, as the final
    /// comparison), into OUT/error_history.csv and error_history.png: how the error falls while
    /// the flow spins up. At least 1 s and a multiple of output.interval; 0 = off. A resumed
    /// validation keeps the rows up to its checkpoint and appends, at the interval it was
    /// started with unless given another.
    #[arg(long, value_name = "SECONDS")]
    pub error_every: Option<f64>,
    /// A single cavity case: continue the validation whose checkpoint is in the output folder
    /// (--out), with --set applied on top of its scene (e.g. a later time.t_end), and compare at
    /// its end.
    #[arg(long)]
    pub resume: bool,
    /// A single cavity case: start from the state in DIR/checkpoint.bin of a run of the same
    /// case at another resolution (grid sequencing: a steady state sooner). This run's particles
    /// sit on its own lattice and take the velocity interpolated from that run's particles (a
    /// Shepard-normalised kernel sum over those within 2 dr, dr that run's spacing: less
    /// smoothing than its own 2h support); the run goes on from that checkpoint's
    /// time and keeps that run's diagnostics and error-history rows before it. Give that run's
    /// --set values again (all but particles.resolution and time.t_end may not differ) and a new
    /// --out; continue the new run itself with --resume.
    #[arg(long, value_name = "DIR")]
    pub init_from: Option<PathBuf>,
    /// With `all`: copy every case's result files into DIR/results (as <case>-<backend>.json,
    /// <case>-ladder-<backend>.csv, ...) and its charts into DIR/img/<case>-<backend>/, then
    /// regenerate the tables of the docs (`sphgpu docs`), e.g. --docs docs.
    #[arg(long, value_name = "DIR")]
    pub docs: Option<PathBuf>,
}

/// A particle count: digits, `_` allowed as a separator (4_194_304).
fn parse_count(s: &str) -> std::result::Result<u64, String> {
    s.replace('_', "").parse().map_err(|_| format!("`{s}` is not a whole number of particles"))
}

#[derive(Args, Debug)]
pub struct DocsArgs {
    /// Markdown files to regenerate [default: README.md, docs/validation.md, docs/performance.md,
    /// docs/stability.md, those that exist].
    pub files: Vec<PathBuf>,
    /// Only compare: list the files whose generated tables no longer match their result files
    /// and exit 1 if there are any.
    #[arg(long)]
    pub check: bool,
}

fn docs_cmd(a: DocsArgs) -> Result<()> {
    let files: Vec<PathBuf> = if a.files.is_empty() {
        crate::docs::DOC_FILES.iter().map(PathBuf::from).filter(|p| p.exists()).collect()
    } else {
        a.files
    };
    if files.is_empty() {
        bail!("no Markdown files found: run `sphgpu docs` in the repository root, or name the files");
    }
    let changed = crate::docs::regenerate(std::path::Path::new("."), &files, a.check)?;
    let names: Vec<String> = changed.iter().map(|p| p.display().to_string()).collect();
    match (a.check, changed.is_empty()) {
        (true, true) => {
            println!("{} file(s): every generated table matches its result files, every chart is drawn", files.len())
        }
        (false, true) => println!("{} file(s): the generated tables were current; the charts are redrawn", files.len()),
        (true, false) => bail!("stale generated tables in {}: run `sphgpu docs`", names.join(", ")),
        (false, false) => println!("rewrote the generated tables of {} and redrew the charts", names.join(", ")),
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Backends, comma-separated: auto (CPU, plus CUDA when a GPU is present), cpu, cuda, both.
    #[arg(long = "backends", visible_alias = "backend", value_enum, value_delimiter = ',', default_value = "auto")]
    pub backends: Vec<crate::bench::BenchBackend>,
    /// Dimension of the benchmark cavity: 2 (the square) or 3 (the cube).
    #[arg(long, default_value_t = 2)]
    pub dim: usize,
    /// Particle counts of the size sweep, comma-separated perfect squares (N = resolution^2) or, with
    /// --dim 3, cubes (N = resolution^3) [default: 256 (16^2) ... 4194304 (2048^2); in 3D 4096 (16^3)
    /// ... 16777216 (256^3)].
    #[arg(long, value_delimiter = ',', value_parser = parse_count)]
    pub sizes: Vec<u64>,
    /// Largest particle count run on the CPU backend [default: 1048576; in 3D 262144].
    #[arg(long, value_name = "N", value_parser = parse_count)]
    pub cpu_max: Option<u64>,
    /// CUDA threads per block of the size sweep.
    #[arg(long, default_value_t = crate::bench::DEFAULT_BLOCK_SIZE, value_parser = parse_block_size)]
    pub block_size: u32,
    /// Threads per block of the block sweep (CUDA only), comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = parse_block_size, default_values_t = crate::bench::DEFAULT_BLOCK_SIZES)]
    pub block_sizes: Vec<u32>,
    /// Particle count of the block sweep.
    #[arg(long, value_name = "N", value_parser = parse_count, default_value_t = crate::bench::DEFAULT_BLOCK_SWEEP_N)]
    pub block_sweep_n: u64,
    /// Smoothing length over spacing, comma-separated (one size sweep each), e.g. 2,1.3.
    #[arg(long, value_delimiter = ',', default_values_t = [2.0])]
    pub h_over_dr: Vec<f64>,
    /// Neighbour-grid cells per support radius 2h of every point: 0 (automatic by particle
    /// count), 1 (the paper's 2h cells), 2 or 3 [default: the scene's, automatic].
    #[arg(long)]
    pub cells_per_support: Option<u32>,
    /// Grid cells along x per transverse cell of every point: 0 (automatic) or 1 to 4
    /// [default: the scene's, automatic].
    #[arg(long)]
    pub x_split: Option<u32>,
    /// Density of every point: summation (the paper's) or continuity (one neighbour pass a
    /// step; see docs/scenes.md) [default: summation].
    #[arg(long)]
    pub density: Option<String>,
    /// CUDA points with relaxed float arithmetic (as `run --fast-math`).
    #[arg(long)]
    pub fast_math: bool,
    /// Timed steps per point (default: about 1.5 s of wall time per point, 20..=2000 steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Untimed steps before the timed ones.
    #[arg(long, default_value_t = 10)]
    pub warmup: u64,
    /// Rayon threads for the CPU backend (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// No progress lines (the table is still printed).
    #[arg(short, long)]
    pub quiet: bool,
}

/// The scene a stability map sweeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StabilityCase {
    Cavity,
    Droplet,
}

#[derive(Args, Debug)]
pub struct StabilityArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Time steps as multiples of the stability limit min(0.25 h/(c+U), 0.125 h^2/nu).
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,1.5,2,4,8")]
    pub dt_factors: Vec<f64>,
    /// Sound speeds as multiples of the lid speed.
    #[arg(long, value_delimiter = ',', default_value = "5,10,20,40")]
    pub c_over_u: Vec<f64>,
    /// Reynolds numbers.
    #[arg(long, value_delimiter = ',', default_value = "100,1000,10000")]
    pub re: Vec<f64>,
    /// Particles across the cavity.
    #[arg(long, value_delimiter = ',', default_value = "24,40")]
    pub resolutions: Vec<u32>,
    /// Simulated time of each run (s = L/U).
    #[arg(long, default_value_t = 2.0)]
    pub t_end: f64,
    /// Particle-shifting coefficient of every run (the remedy under test; 0 = off).
    #[arg(long, default_value_t = 0.0)]
    pub shifting: f64,
    /// The scene of the map: the lid-driven cavity, or the two-phase droplet (sigma = 1 N/m) over
    /// --dt-factors and --density-ratios at the first of --resolutions (default 40 for it).
    #[arg(long, value_enum, default_value_t = StabilityCase::Cavity)]
    pub case: StabilityCase,
    /// Droplet map: rho_D / rho_G values.
    #[arg(long, value_delimiter = ',', default_value = "10,100,1000")]
    pub density_ratios: Vec<f64>,
    /// Droplet map: Lamb periods per run.
    #[arg(long, default_value_t = 0.5)]
    pub periods: f64,
    /// Output folder (default: out/stability).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(short, long)]
    pub quiet: bool,
}

fn stability_cmd(a: StabilityArgs) -> Result<()> {
    for (name, v) in [("--dt-factors", &a.dt_factors), ("--c-over-u", &a.c_over_u), ("--re", &a.re)] {
        if v.is_empty() || v.iter().any(|x| !(*x > 0.0 && x.is_finite())) {
            bail!("{name}: give positive numbers, comma-separated");
        }
    }
    if a.resolutions.iter().any(|&r| r < 8) {
        bail!("--resolutions: at least 8 particles across");
    }
    if !(a.t_end > 0.0) {
        bail!("--t-end {}: must be positive (s)", a.t_end);
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join("stability"));
    if a.case == StabilityCase::Droplet {
        if a.density_ratios.is_empty() || a.density_ratios.iter().any(|x| !(*x >= 1.0 && x.is_finite())) {
            bail!("--density-ratios: give rho_D / rho_G values >= 1, comma-separated");
        }
        if !(a.periods > 0.0 && a.periods.is_finite()) {
            bail!("--periods {}: must be positive (Lamb periods)", a.periods);
        }
        let res = if a.resolutions == [24, 40] { 40 } else { a.resolutions[0] };
        let b = backend_options(&a.common, false)?;
        let rows = crate::stability::droplet_map(&out, &b, &a.density_ratios, &a.dt_factors, res, a.periods, a.quiet)?;
        let stable = rows.iter().filter(|r| r.outcome == "stable").count();
        println!("{stable} of {} droplet runs stable; output in {}", rows.len(), out.display());
        return Ok(());
    }
    let cfg = crate::stability::StabilityConfig {
        dt_factors: a.dt_factors.clone(),
        c_over_u: a.c_over_u.clone(),
        reynolds: a.re.clone(),
        resolutions: a.resolutions.clone(),
        t_end: a.t_end,
        shifting: a.shifting,
        backend: backend_options(&a.common, false)?,
    };
    crate::output::prepare_dir(&out)?;
    let rows = crate::stability::run(&cfg, a.quiet)?;
    crate::stability::write_outputs(&out, &cfg, &rows)?;
    let stable = rows.iter().filter(|r| r.outcome == "stable").count();
    println!("{stable} of {} runs stable; output in {}", rows.len(), out.display());
    Ok(())
}

/// A validation case: its scene, Reynolds number, reference table and RMS bound (lid-speed units).
pub struct Case {
    pub name: &'static str,
    pub scene: &'static str,
    pub re: u32,
    pub reference: cavity::Reference,
    pub bound: f64,
}

/// The cavity cases and their documented bounds (docs/validation.md).
pub const CASES: [Case; 5] = [
    Case {
        name: "cavity-re100",
        scene: include_str!("../cases/cavity_re100.toml"),
        re: 100,
        reference: cavity::Reference::Ghia1982,
        bound: 0.01,
    },
    Case {
        name: "cavity-re1000",
        scene: include_str!("../cases/cavity_re1000.toml"),
        re: 1000,
        reference: cavity::Reference::Ghia1982,
        bound: 0.02,
    },
    Case {
        name: "cavity-re10000",
        scene: include_str!("../cases/cavity_re10000.toml"),
        re: 10000,
        reference: cavity::Reference::Ghia1982,
        bound: 0.04,
    },
    // spanwise-periodic box: its steady Re 100 flow is the 2D one, so Ghia's table is its reference
    Case {
        name: "cavity3d-re100",
        scene: include_str!("../cases/cavity3d_re100.toml"),
        re: 100,
        reference: cavity::Reference::Ghia1982,
        bound: CAVITY3D_RE100_BOUND,
    },
    Case {
        name: "cavity3d-re1000",
        scene: include_str!("../cases/cavity3d_re1000.toml"),
        re: 1000,
        reference: cavity::Reference::Albensoeder2005,
        bound: CAVITY3D_RE1000_BOUND,
    },
];

/// RMS bound of `validate cavity3d-re100` (lid speeds), see docs/validation.md.
pub const CAVITY3D_RE100_BOUND: f64 = 0.02;
/// RMS bound of `validate cavity3d-re1000` (lid speeds), see docs/validation.md.
pub const CAVITY3D_RE1000_BOUND: f64 = 0.04;

fn backend_options(c: &CommonArgs, profile: bool) -> Result<BackendOptions> {
    if c.fast_math && c.backend.resolve() != BackendChoice::Cuda {
        eprintln!("note: --fast-math changes the CUDA kernels only; the CPU backend stays IEEE float32");
    }
    if let Some(t) = c.threads {
        if t == 0 {
            bail!("--threads 0: give at least one thread");
        }
        // ignore the error when the global pool already exists (library use)
        let _ = rayon::ThreadPoolBuilder::new().num_threads(t).build_global();
    }
    Ok(BackendOptions {
        choice: c.backend,
        block_size: c.block_size,
        profile,
        threads_per_particle: None,
        fast_math: c.fast_math,
    })
}

/// Ctrl-C (SIGINT): the run loop writes a checkpoint and stops; a second Ctrl-C more than
/// [`SIGINT_REPEAT`] after the first is the default kill. One within it is the same interrupt:
/// `timeout -s INT` sends SIGINT to the run and then to its process group, and the two arrive
/// apart unless they merge.
fn on_interrupt_checkpoint() {
    let _ = ctrlc::set_handler(|| {
        static FIRST: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
        let first = *FIRST.get_or_init(std::time::Instant::now);
        if solver::INTERRUPTED.swap(true, std::sync::atomic::Ordering::Relaxed) && first.elapsed() > SIGINT_REPEAT {
            std::process::exit(130);
        }
    });
}

/// How soon after the first a second SIGINT still counts as the same one (see
/// [`on_interrupt_checkpoint`]).
const SIGINT_REPEAT: std::time::Duration = std::time::Duration::from_secs(1);

/// The checkpoint in `dir` and the scene it carries (before any --set).
fn read_resume(
    dir: &std::path::Path,
) -> Result<(Scene, (crate::backend::Checkpoint, crate::output::checkpoint::RunMeta))> {
    let (c, meta) = crate::output::checkpoint::read(&dir.join("checkpoint.bin"))?;
    let s = Scene::from_toml(&meta.scene_toml, &format!("scene in {}/checkpoint.bin", dir.display()))?;
    Ok((s, (c, meta)))
}

/// The scene values in which `a` and `b` differ, as `key: A / B`, leaving out the keys of
/// `ignore` (dotted, as `--set` names them).
fn scene_differences(a: &Scene, b: &Scene, ignore: &[&str]) -> Result<Vec<String>> {
    fn flatten(prefix: &str, v: &toml::Value, out: &mut std::collections::BTreeMap<String, String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, x) in t {
                    flatten(&if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, x, out);
                }
            }
            other => {
                out.insert(prefix.to_string(), other.to_string());
            }
        }
    }
    let (mut fa, mut fb) = (Default::default(), Default::default());
    flatten("", &toml::Value::try_from(a)?, &mut fa);
    flatten("", &toml::Value::try_from(b)?, &mut fb);
    let keys: std::collections::BTreeSet<&String> = fa.keys().chain(fb.keys()).collect();
    let none = "(unset)".to_string();
    Ok(keys
        .into_iter()
        .filter(|k| !ignore.contains(&k.as_str()))
        .filter_map(|k| {
            let (x, y) = (fa.get(k).unwrap_or(&none), fb.get(k).unwrap_or(&none));
            (x != y).then(|| format!("{k}: {x} there, {y} here"))
        })
        .collect())
}

/// `validate CASE --init-from SRC`: the state a cavity validation of `scene` starts from, made
/// from the checkpoint of a run of the same scene at another resolution in SRC: this scene's
/// lattice with the velocity interpolated from SRC's particles, at SRC's time and step, with
/// SRC's diagnostics and error history copied into `out` (the rows a resumed run keeps). Returns
/// the state and its run metadata, whose `initialised_from` names SRC's state.
fn init_from_other_resolution(
    src: &std::path::Path,
    out: &std::path::Path,
    scene: &Scene,
    opts: &RunOptions,
    sets: &[String],
) -> Result<(crate::backend::Checkpoint, crate::output::checkpoint::RunMeta)> {
    if !src.join("checkpoint.bin").exists() {
        bail!(
            "--init-from: no checkpoint in {} (a validation writes one with --checkpoint-every, or on Ctrl-C)",
            src.display()
        );
    }
    let same = |a: &std::path::Path, b: &std::path::Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    };
    if same(src, out) {
        bail!("--init-from {}: give the new run its own --out, not the folder it starts from", src.display());
    }
    if out.join("checkpoint.bin").exists() {
        bail!(
            "--init-from: {} already holds a run's checkpoint: continue that run with --resume, or give another --out",
            out.display()
        );
    }
    let (s, (c, meta)) = read_resume(src)?;
    if s.name != scene.name {
        bail!("--init-from: the checkpoint in {} is of scene `{}`, not `{}`", src.display(), s.name, scene.name);
    }
    let diff = scene_differences(&s, scene, &["particles.resolution", "time.t_end"])?;
    if !diff.is_empty() {
        bail!(
            "--init-from: the run in {} differs from this one in more than particles.resolution and time.t_end ({}): give its --set values again (its validation.json lists them under `overrides`)",
            src.display(),
            diff.join("; ")
        );
    }
    check_before_average_window("--init-from", c.t, scene.time.t_end)?;
    // this scene's own initial state (its lattice, its first step), then the other run's flow,
    // interpolated over the source's spacing: with its own h (support 4 dr) the lid's boundary
    // layer is smeared enough that a 16^2 -> 24^2 Re 100 start loses 11% of its kinetic energy
    // in the first 0.1 s, with dr it gains 2.7% (the finer lattice's own flow)
    let mut fresh = solver::build(scene, &opts.backend)?.checkpoint()?;
    fresh.vel = crate::setup::interpolate_velocity(c.dim, &c.pos, &c.vel, s.spacing(), &fresh.pos)
        .map_err(|e| anyhow!("--init-from {}: {e}", src.display()))?;
    fresh.t = c.t;
    fresh.step = c.step;
    fresh.crossings = c.crossings;
    crate::output::prepare_dir(out)?;
    for f in ["diagnostics.csv", "error_history.csv"] {
        if src.join(f).exists() {
            std::fs::copy(src.join(f), out.join(f))
                .map_err(|e| anyhow!("--init-from: copying {} into {}: {e}", src.join(f).display(), out.display()))?;
        }
    }
    let from = serde_json::json!({
        "folder": src.display().to_string(),
        "t": c.t,
        "step": c.step,
        "particles": c.id.len(),
        "resolution": s.particles.resolution,
        "wall_seconds": meta.wall_s,
    });
    let meta = crate::output::checkpoint::RunMeta {
        scene_toml: toml::to_string(scene)?,
        output_index: meta.output_index,
        frames: Vec::new(),
        wall_s: meta.wall_s,
        overrides: meta.overrides_then(sets),
        initialised_from: Some(from),
        ..Default::default()
    };
    Ok((fresh, meta))
}

/// `flag` (--resume, --init-from): a validation that goes on from a checkpoint at `t` (s) must
/// end at `t_end` past the averaging window after it, since the restored state itself is not
/// observed (solver::run_observed).
fn check_before_average_window(flag: &str, t: f64, t_end: f64) -> Result<()> {
    if !(t < t_end - cavity::AVERAGE_WINDOW - 1e-9) {
        bail!(
            "{flag}: the checkpoint is at t = {t:.6} s, not before the averaging window of the last {} s before the end time {t_end} s: raise the end time with --set time.t_end=T (T > {:.6})",
            cavity::AVERAGE_WINDOW,
            t + cavity::AVERAGE_WINDOW
        );
    }
    Ok(())
}

/// A resumed run's `flag` interval (s): the one given, else the one its checkpoint recorded
/// when that was on (`recorded` > 0; 0 in files of older builds), else 0. A recorded one kept
/// goes into `kept`, for [`say_kept_intervals`].
fn resumed_interval(flag: &str, given: Option<f64>, recorded: f64, kept: &mut Vec<String>) -> f64 {
    match given {
        Some(s) => s,
        None if recorded > 0.0 => {
            kept.push(format!("{flag} {recorded}"));
            recorded
        }
        None => 0.0,
    }
}

/// The line that says which intervals a resumed run kept from its checkpoint.
fn say_kept_intervals(kept: &[String], quiet: bool) {
    if !kept.is_empty() && !quiet {
        eprintln!("sphgpu: resuming with {}, as the run was started (give others to change them)", kept.join(" "));
    }
}

/// `--checkpoint-every`: a simulated time >= 0 (0 = only on Ctrl-C).
fn check_checkpoint_every(s: f64) -> Result<()> {
    if !(s >= 0.0 && s.is_finite()) {
        bail!("--checkpoint-every {s}: give a simulated time >= 0 (s)");
    }
    Ok(())
}

fn run_cmd(a: RunArgs) -> Result<()> {
    let mut resume = None;
    let base = match (&a.input.scene, &a.resume) {
        (Some(_), Some(_)) => bail!("give a scene or --resume DIR, not both: a checkpoint carries its scene"),
        (_, Some(dir)) => {
            let (s, r) = read_resume(dir)?;
            resume = Some(r);
            s
        }
        (Some(p), None) => Scene::load(p)?,
        (None, None) => Scene::default_cavity(),
    };
    let mut kept = Vec::new();
    let recorded = resume.as_ref().map_or(0.0, |(_, m)| m.checkpoint_every);
    let checkpoint_every = resumed_interval("--checkpoint-every", a.checkpoint_every, recorded, &mut kept);
    check_checkpoint_every(checkpoint_every)?;
    say_kept_intervals(&kept, a.quiet);
    let sets = a.input.overrides();
    let scene = base.with_overrides(&sets)?;
    // a resumed run's checkpoint names the overrides that made its scene; this call's follow
    let overrides = resume.as_ref().map_or_else(|| sets.clone(), |(_, m)| m.overrides_then(&sets));
    let out = match (&a.resume, &a.out) {
        (Some(dir), None) => dir.clone(),
        (_, Some(o)) => o.clone(),
        (None, None) => PathBuf::from("out").join(&scene.name),
    };
    on_interrupt_checkpoint();
    let opts = RunOptions {
        out_dir: Some(out),
        backend: backend_options(&a.common, a.verbose)?,
        quiet: a.quiet,
        verbose: a.verbose,
        checkpoint_every,
        resume,
        continue_with: None,
        overrides,
        error_every: 0.0,
    };
    solver::run(&scene, &opts)?;
    Ok(())
}

/// Droplet validation bound on the period error of the linear drop fitted to the SPH history
/// (the linearised initial-value solution of the same start with a fitted viscosity and time
/// scale, validate::linear_drop::fit_drop) against T_visc, the viscous normal mode's period: the
/// issue's 3% target, held against the viscous reference, since at this case's Ohnesorge number
/// 0.235 Lamb's inviscid period is itself 7.9% short. The spread over fit starts must also stay
/// under it.
pub const DROPLET_BOUND: f64 = 0.03;

fn validate_droplet(a: &ValidateArgs) -> Result<()> {
    use crate::validate::droplet;
    if !a.refit.is_empty() {
        return refit_droplet(a);
    }
    let res = a.resolution.unwrap_or(120);
    let periods = a.periods.unwrap_or(3.5);
    if !(periods >= 1.5) {
        bail!("--periods {periods}: run at least 1.5 periods so the deformation crosses zero 3 times");
    }
    let numbers = droplet_numbers(a)?;
    let sigmas = if a.sigma.is_empty() { droplet::SWEEP.to_vec() } else { a.sigma.clone() };
    if let Some(s) = sigmas.iter().find(|s| !(**s > 0.0)) {
        bail!("--sigma {s}: surface-tension coefficients must be positive (N/m)");
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join("validate").join("droplet"));
    crate::output::prepare_dir(&out)?;
    let opts = RunOptions {
        out_dir: None,
        backend: backend_options(&a.common, false)?,
        quiet: a.quiet,
        verbose: false,
        ..Default::default()
    };
    // Ctrl-C stops the run within CHECK_STEPS steps; the history so far stays (below)
    on_interrupt_checkpoint();
    // the verdict needs linear theory's history of the same start: refuse before running
    let probe = droplet::scene_with(sigmas[0], res, periods, &numbers)?.with_overrides(&a.sets)?;
    let built = droplet::drop_radius(&probe)?;
    if droplet::reference_drop(&probe, built, sigmas[0]).is_none() {
        bail!(
            "validate droplet: the scene has no eq. 18 start (initial_velocity.kind = \"{}\", not \"drop_mode2\"), so \
             there is no linear history to judge its period against; drop the --set that changes it",
            probe.initial_velocity.kind
        );
    }
    println!(
        "the drop as built: {} lattice particles across, radius {built:.6} m = {:.5} R (the circle of its area); \
         the references are its periods",
        res,
        built / (droplet::R_OVER_L * probe.domain.size[0])
    );
    let mut results = Vec::new();
    println!(
        "sigma    N      T_visc (s)  linear drop: error  spread   s       m      A      D-D_lin  damped sine: error  \
         spread   relaxing  T_Lamb (s)  vs Lamb  decay/visc  gas in  drop out  wall s"
    );
    for (k, &sg) in sigmas.iter().enumerate() {
        // the history so far stays in the output folder if the run stops or fails
        let partial = out.join(format!("droplet_history_sigma{sg}.csv"));
        let r = droplet::run_numbers(sg, res, periods, &numbers, &a.sets, &opts, k == sigmas.len() / 2, Some(&partial))
            .inspect_err(|_| {
                if partial.exists() {
                    eprintln!(
                        "sphgpu: the deformation history up to here is in {}: `sphgpu validate droplet --refit {}` with this run's --sigma, --ca, --ca2-over-we and --set options fits it",
                        partial.display(),
                        partial.display()
                    );
                }
            })?;
        println!(
            "{:<8} {:<6} {:<11.5} {:<+19.4} {:<8.4} {:<7.4} {:<6.3} {:<6.3} {:<8.3} {:<+19.4} {:<8.4} {:<+9.4} {:<11.5} \
             {:<+8.4} {:<11.3} {:<7} {:<9} {:.1}",
            sg,
            r.particles,
            r.period_viscous,
            r.rel_error_linear,
            r.window_spread_linear,
            r.time_scale,
            r.viscosity_factor,
            r.amplitude_linear,
            r.history_error,
            r.rel_error_viscous,
            r.window_spread,
            r.rel_error_viscous_relaxing,
            r.period_lamb,
            r.rel_error,
            r.decay_rate / r.decay_rate_viscous,
            r.gas_inside_drop,
            r.drop_particles_outside,
            r.wall_seconds
        );
        if r.drop_particles_start != r.drop_particles_end {
            bail!(
                "droplet sigma = {sg}: drop particle count changed from {} to {}",
                r.drop_particles_start,
                r.drop_particles_end
            );
        }
        results.push(r);
    }
    droplet::write_outputs(&out, &results)?;
    // NaN (no fit) propagates through max as the other operand: count it as unbounded
    let nan_inf = |x: f64| if x.is_nan() { f64::INFINITY } else { x };
    let worst_of = |f: fn(&droplet::DropletResult) -> f64| results.iter().map(|r| nan_inf(f(r))).fold(0.0, f64::max);
    let worst = worst_of(|r| r.rel_error_linear.abs());
    let spread = worst_of(|r| r.window_spread_linear);
    // an amplitude far from linear theory's (or inverted) is not the same oscillation
    let odd: Vec<String> = results
        .iter()
        .filter(|r| !(AMPLITUDE_RANGE.0..=AMPLITUDE_RANGE.1).contains(&r.amplitude_linear))
        .map(|r| format!("sigma {}: A = {:.3}", r.sigma, r.amplitude_linear))
        .collect();
    println!(
        "worst period error of the fitted linear drop against the viscous mode {:.2}% (bound {:.0}%); it moves by up \
         to {:.1}% with the fit's start{}; output in {}",
        100.0 * worst,
        100.0 * DROPLET_BOUND,
        100.0 * spread,
        if spread > DROPLET_BOUND { " (more than the bound: undecided, which does not pass)" } else { "" },
        out.display()
    );
    println!(
        "reported, not judged: damped sine about a constant offset, worst {:.2}% (spread up to {:.1}%); on a \
         relaxing offset, worst {:.2}% (spread up to {:.1}%)",
        100.0 * worst_of(|r| r.rel_error_viscous.abs()),
        100.0 * worst_of(|r| r.window_spread),
        100.0 * worst_of(|r| r.rel_error_viscous_relaxing.abs()),
        100.0 * worst_of(|r| r.window_spread_relaxing)
    );
    if worst > DROPLET_BOUND {
        bail!("droplet: period error {:.2}% above the {:.0}% bound", 100.0 * worst, 100.0 * DROPLET_BOUND);
    }
    if spread > DROPLET_BOUND {
        bail!(
            "droplet: the period moves by {:.1}% with the fit's start, more than the {:.0}% bound: the history does not \
             decide it",
            100.0 * spread,
            100.0 * DROPLET_BOUND
        );
    }
    if !odd.is_empty() {
        bail!(
            "droplet: the fitted amplitude is outside [{}, {}] of the fitted linear drop's ({}): the history is not \
             the same oscillation",
            AMPLITUDE_RANGE.0,
            AMPLITUDE_RANGE.1,
            odd.join(", ")
        );
    }
    Ok(())
}

/// The fitted amplitude a droplet pass needs, relative to linear theory's: a history swinging
/// less than half or more than twice as far (or inverted) is not the oscillation the fit assumes.
pub const AMPLITUDE_RANGE: (f64, f64) = (0.5, 2.0);

/// The droplet's dimensionless numbers from --ca / --ca2-over-we (the paper's where not given).
fn droplet_numbers(a: &ValidateArgs) -> Result<crate::validate::droplet::Numbers> {
    let d = crate::validate::droplet::Numbers::default();
    let n = crate::validate::droplet::Numbers {
        capillary: a.ca.unwrap_or(d.capillary),
        ca2_over_we: a.ca2_over_we.unwrap_or(d.ca2_over_we),
    };
    n.check()?;
    Ok(n)
}

/// `validate droplet --refit`: the period fits of recorded histories, both offset models.
fn refit_droplet(a: &ValidateArgs) -> Result<()> {
    use crate::output::plots;
    use crate::validate::droplet;
    let sigma = match a.sigma[..] {
        [] => 1.0,
        [s] if s > 0.0 => s,
        [s] => bail!("--sigma {s}: the surface-tension coefficient must be positive (N/m)"),
        _ => bail!("--refit takes one --sigma (the histories' run), not {}", a.sigma.len()),
    };
    let sc =
        droplet::scene_with(sigma, a.resolution.unwrap_or(120), 1.0, &droplet_numbers(a)?)?.with_overrides(&a.sets)?;
    let radius = droplet::drop_radius(&sc)?;
    let (t_lamb, t_visc, _) = droplet::reference_modes(&sc, radius, sigma)?;
    let r_nominal = droplet::R_OVER_L * sc.domain.size[0];
    let t_lamb_nominal = droplet::lamb_period(r_nominal, sc.phases[1].density, sc.phases[0].density, sigma);
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join("validate").join("droplet-refit"));
    crate::output::prepare_dir(&out)?;
    // read and check every history before printing anything
    let mut histories = Vec::new();
    for path in &a.refit {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading the history {}", path.display()))?;
        let (t, d, t_lamb_run) =
            droplet::read_history(&text).with_context(|| format!("the history {}", path.display()))?;
        // histories before session 32 hold t / T_Lamb of the nominal radius, later ones of the drop as built
        if (t_lamb_run / t_lamb - 1.0).abs() > 1e-5 && (t_lamb_run / t_lamb_nominal - 1.0).abs() > 1e-5 {
            bail!(
                "the history {} was run with T_Lamb = {t_lamb_run:.6} s, the scene given here has {t_lamb:.6} s \
                 ({t_lamb_nominal:.6} s at the nominal radius): give the run's --sigma, --resolution and --set overrides",
                path.display()
            );
        }
        let label = path.file_stem().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned());
        histories.push((label, t, d));
    }
    println!(
        "references: T_Lamb {t_lamb:.6} s, T_visc {t_visc:.6} s (sigma {sigma}, the drop as built: radius {radius:.6} m \
         = {:.5} R); errors against T_visc from fit starts 0.25 / 0.5 / 0.75 / 1 T_Lamb",
        radius / r_nominal
    );
    println!(
        "(only T_Lamb is checked against the histories: the viscosity, u0 and r0 of the linear reference are the \
         scene's given here, so pass the runs' --ca, --ca2-over-we and --set values)"
    );
    println!("history                        offset    from 0.25  0.5       0.75      1.0       spread   decay/s  beta/s   rms");
    let mut csv_text = String::from("run,model,err_025,err_05,err_075,err_1,spread,decay_rate,relax_rate,rms\n");
    let mut linear_csv = format!("run,{}\n", droplet::LinearClock::COLUMNS.join(","));
    let mut linear_rows = Vec::new();
    let mut charts = Vec::new();
    let t_last = histories.iter().filter_map(|(_, t, _)| t.last().copied()).fold(0.0, f64::max);
    let reference = droplet::reference_history(&sc, radius, sigma, t_last)?;
    let drop = droplet::reference_drop(&sc, radius, sigma);
    for (label, t, d) in &histories {
        let fits = droplet::refit(t, d, t_lamb, t_visc);
        let clock = match &drop {
            Some(p) => Some(droplet::linear_clock(t, d, t_lamb, t_visc, p, reference.as_ref())?),
            None => None,
        };
        // the history and both fits from 0.25 T_Lamb, over T_Lamb
        let mut series = vec![plots::Series {
            label: "recorded deformation".into(),
            points: t.iter().zip(d).map(|(t, d)| (t / t_lamb, *d)).collect(),
            style: plots::Style::Points,
        }];
        for f in &fits {
            if let Some(fit) = f.fit {
                let (name, style) = if f.offset == droplet::Offset::Constant {
                    ("constant offset", plots::Style::Dashed)
                } else {
                    ("relaxing offset", plots::Style::Line)
                };
                series.push(plots::Series {
                    label: format!("{name}: {:+.1}% vs T_visc", 100.0 * f.rel_error_viscous[0]),
                    points: t.iter().filter(|&&t| t >= fit.t0).map(|&t| (t / t_lamb, fit.eval(t))).collect(),
                    style,
                });
            }
        }
        if let (Some(h), Some(c)) = (&reference, &clock) {
            series.push(plots::Series {
                label: format!("linear theory, same start (fitted drop: {:+.1}% vs T_visc)", 100.0 * c.rel_error[0]),
                points: t.iter().map(|&t| (t / t_lamb, h.eval(t))).collect(),
                style: plots::Style::Line,
            });
            let cells: Vec<String> =
                c.row().iter().map(|x| if x.is_finite() { format!("{x:.6e}") } else { "no fit".to_string() }).collect();
            linear_csv.push_str(&format!("{},{}\n", label.replace(',', ";"), cells.join(",")));
            linear_rows.push((label.clone(), *c));
        }
        let png = out.join(format!("droplet_refit_{label}.png"));
        plots::line_chart(
            &png,
            &plots::Chart {
                title: format!("{label}: linear theory from 0, period fits from 0.25 T_Lamb"),
                x_label: "t / T_Lamb".into(),
                y_label: "deformation (Sxx - Syy)/(Sxx + Syy)".into(),
                series,
                ..Default::default()
            },
        )?;
        charts.push(png);
        for f in fits {
            let model = if f.offset == droplet::Offset::Constant { "const" } else { "relax" };
            let e = f.rel_error_viscous;
            let (decay, beta, rms) = f.fit.map_or((f64::NAN, f64::NAN, f64::NAN), |x| (x.decay, x.relax_rate, x.rms));
            println!(
                "{:<30} {:<9} {:<+10.4} {:<+9.4} {:<+9.4} {:<+9.4} {:<8.4} {:<8.3} {:<8.3} {:.2e}",
                label, model, e[0], e[1], e[2], e[3], f.window_spread, decay, beta, rms
            );
            let cells: Vec<String> = [e[0], e[1], e[2], e[3], f.window_spread, decay, beta, rms]
                .iter()
                .map(|x| format!("{x:.6e}"))
                .collect();
            csv_text.push_str(&format!("{},{model},{}\n", label.replace(',', ";"), cells.join(",")));
        }
    }
    crate::output::write_atomic(&out.join("droplet_refit.csv"), csv_text.as_bytes())?;
    if reference.is_some() {
        println!(
            "the fitted linear drop (the validation's verdict), D ~ A D_lin[m mu](t/s) + c: its period against T_visc \
             from fit starts 0 / 0.25 / 0.5 T_Lamb"
        );
        println!(
            "history                        from 0     0.25      0.5       spread   s       m      A      rms       D-D_lin"
        );
        for (label, c) in &linear_rows {
            let r = c.row();
            println!(
                "{:<30} {:<+10.4} {:<+9.4} {:<+9.4} {:<8.4} {:<7.4} {:<6.3} {:<6.3} {:<9.2e} {:.3}",
                label, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[8], r[10]
            );
        }
        crate::output::write_atomic(&out.join("droplet_refit_linear.csv"), linear_csv.as_bytes())?;
    } else {
        println!("no linear reference: the scene given does not start from eq. 18 (initial_velocity.kind)");
    }
    println!(
        "written {} and {} chart(s) droplet_refit_<history>.png",
        out.join("droplet_refit.csv").display(),
        charts.len()
    );
    Ok(())
}

/// Bounds of the analytic cases at their reference resolution (the targets):
/// Taylor-Green decay rate within 2% at 64^2; Poiseuille steady profile within 1% at 32 across.
pub const TG_BOUND: (u32, f64) = (64, 0.02);
pub const POISEUILLE_BOUND: (u32, f64) = (32, 0.01);
/// Hydrostatic tank: pressure gradient within 1% at 32 across (measured in docs/validation.md).
pub const HYDROSTATIC_BOUND: (u32, f64) = (32, 0.01);

fn validate_analytic(a: &ValidateArgs) -> Result<()> {
    use crate::output::plots;
    use crate::validate::analytic;
    let tg = a.case == "taylor-green";
    let ladder = if !a.ladder.is_empty() {
        a.ladder.clone()
    } else if tg {
        vec![32, 64, 128]
    } else {
        vec![16, 32, 64]
    };
    let run_one = |n: u32, opts: &RunOptions| match a.case.as_str() {
        "taylor-green" => analytic::taylor_green(n, &a.sets, opts),
        "poiseuille" => analytic::poiseuille(n, &a.sets, opts),
        _ => analytic::hydrostatic(n, &a.sets, opts),
    };
    let backends = if a.backends.is_empty() { vec![a.common.backend] } else { a.backends.clone() };
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join("validate").join(&a.case));
    crate::output::prepare_dir(&out)?;
    let mut rows = Vec::new();
    println!("case          backend  res   N        error      wall s   steps");
    for &b in &backends {
        let mut c = a.common.clone();
        c.backend = b;
        let opts = RunOptions {
            out_dir: None,
            backend: backend_options(&c, false)?,
            quiet: true,
            verbose: false,
            ..Default::default()
        };
        for &n in &ladder {
            let r = run_one(n, &opts)?;
            println!(
                "{:<13} {:<8} {:<5} {:<8} {:<10.3e} {:<8.2} {}",
                r.case, r.backend, r.resolution, r.particles, r.error, r.wall_seconds, r.steps
            );
            rows.push(r);
        }
    }
    let (ref_res, bound, what) = match a.case.as_str() {
        "taylor-green" => (TG_BOUND.0, TG_BOUND.1, "relative error of the energy decay rate"),
        "poiseuille" => (POISEUILLE_BOUND.0, POISEUILLE_BOUND.1, "L2 error of the steady profile / u_max"),
        _ => (HYDROSTATIC_BOUND.0, HYDROSTATIC_BOUND.1, "relative error of the pressure gradient"),
    };
    crate::output::write_atomic(
        &out.join(format!("{}.json", a.case)),
        serde_json::to_string_pretty(&rows)?.as_bytes(),
    )?;
    let table: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| vec![r.resolution as f64, r.particles as f64, r.error, r.wall_seconds, r.steps as f64])
        .collect();
    crate::output::write_atomic(
        &out.join(format!("{}.csv", a.case)),
        crate::output::csv::table(&["resolution", "particles", "error", "wall_s", "steps"], &table).as_bytes(),
    )?;
    let mut conv = Vec::new();
    let mut groups = Vec::new();
    for &b in &backends {
        let sub: Vec<_> = rows.iter().filter(|r| r.backend == format!("{b:?}").to_lowercase()).cloned().collect();
        if sub.len() >= 2 {
            println!("observed order ({:?}): {:.2}", b, analytic::observed_order(&sub));
        }
        conv.push(plots::Series {
            label: format!("{b:?}").to_lowercase(),
            points: sub.iter().map(|r| (r.resolution as f64, r.error)).collect(),
            style: plots::Style::LinePoints,
        });
        groups.push((format!("{b:?}").to_lowercase(), sub.iter().map(|r| (r.wall_seconds, r.error)).collect()));
    }
    plots::line_chart(
        &out.join(format!("{}_convergence.png", a.case)),
        &plots::Chart {
            title: format!("{}: {what}", a.case),
            x_label: "particles across".into(),
            y_label: "error".into(),
            log_x: true,
            log_y: true,
            series: conv,
            ..Default::default()
        },
    )?;
    accuracy_speed_chart(&out.join(format!("{}_error_vs_time.png", a.case)), &a.case, "error", groups)?;
    if !rows.iter().any(|r| r.resolution == ref_res) {
        println!("{}: bound not checked: the ladder lacks the reference resolution {ref_res}", a.case);
    }
    if let Some(r) = rows.iter().find(|r| r.resolution == ref_res) {
        let pass = r.error <= bound;
        println!(
            "{}: {what} at {ref_res} = {:.3e} (bound {bound}): {}",
            a.case,
            r.error,
            if pass { "pass" } else { "FAIL" }
        );
        if !pass {
            bail!("{}: {what} {:.3e} above the bound {bound} at resolution {ref_res}", a.case, r.error);
        }
    }
    Ok(())
}

/// Every validation case, in the order `validate all` runs them.
pub const ALL_CASES: [&str; 10] = [
    "cavity-re100",
    "taylor-green",
    "poiseuille",
    "hydrostatic",
    "droplet",
    "cavity-re1000",
    "cavity-re10000",
    "dambreak3d",
    "cavity3d-re100",
    "cavity3d-re1000",
];

/// The dam-break scene, built into the binary.
pub const DAMBREAK3D: &str = include_str!("../cases/dambreak3d.toml");
/// Bounds of `validate dambreak3d` (docs/validation.md): RMS of Z_sph - Z_exp over the compared
/// points (units of a), and the relative error of the surge speed dZ/dT.
pub const DAMBREAK_BOUND: f64 = 0.5;
pub const DAMBREAK_SPEED_BOUND: f64 = 0.2;

fn validate_dambreak(a: &ValidateArgs) -> Result<()> {
    use crate::validate::dambreak;
    let mut scene = Scene::from_toml(DAMBREAK3D, "dambreak3d")?.with_overrides(&a.sets)?;
    if scene.name.is_empty() {
        scene.name = "dambreak3d".into();
    }
    let (out, opts) = validation_run(a, "dambreak3d")?;
    let run = dambreak::run_case(&scene, &opts)?;
    let (e, res) = (&run.errors, &run.result);
    let label = format!("{} particles, a / dr = {:.0}", res.summary.particles, run.column.a / scene.spacing());
    dambreak::write_outputs(&out, &run, &label)?;
    let pass = e.rms <= DAMBREAK_BOUND && e.speed_error().abs() <= DAMBREAK_SPEED_BOUND;
    let record = serde_json::json!({
        "case": "dambreak3d",
        "reference": "Martin & Moyce (1952), Fig. 3, n^2 = 2 (digitised)",
        "column": run.column,
        "clamp_negative": scene.eos.clamp_negative,
        "errors": e,
        "bound_rms": DAMBREAK_BOUND,
        "bound_speed": DAMBREAK_SPEED_BOUND,
        "pass": pass,
        "initial_surface": run.initial_surface,
        "surface_at_T1": run.surface_at_t1,
    });
    write_record(&out, record, &res.summary, &scene, &a.sets)?;
    println!("series  T_exp   Z_exp   Z_sph   Z_sph-Z_exp");
    for p in &e.points {
        println!("{:<7} {:<7.3} {:<7.3} {:<7.3} {:+.3}", p.a_in, p.t_exp, p.z_exp, p.z_sph, p.z_sph - p.z_exp);
    }
    let s0 = &run.initial_surface;
    let s1 = &run.surface_at_t1;
    println!(
        "summation density at t = 0: min rho/rho0 {:.3}, {:.1}% of particles below 0.99 rho0; min p / (rho0 g H) {:.3} ({:.1}% under tension) at t = 0, {:.3} ({:.1}%) at T = 1",
        s0.min_density_ratio,
        100.0 * s0.low_density_fraction,
        s0.min_pressure_over_hydrostatic,
        100.0 * s0.tension_fraction,
        s1.min_pressure_over_hydrostatic,
        100.0 * s1.tension_fraction
    );
    println!(
        "dambreak3d: {} particles, {} points: RMS {:.3}, max {:.3}, bias {:+.3} (units of a), relative RMS {:.1}%; \
         surge speed dZ/dT {:.3} against {:.3} ({:+.1}%); bounds RMS {DAMBREAK_BOUND}, speed {:.0}%: {}",
        res.summary.particles,
        e.points.len(),
        e.rms,
        e.max,
        e.bias,
        100.0 * e.rms_relative,
        e.speed_sph,
        e.speed_exp,
        100.0 * e.speed_error(),
        100.0 * DAMBREAK_SPEED_BOUND,
        if pass { "pass" } else { "FAIL" }
    );
    if !pass {
        bail!(
            "dambreak3d: front RMS error {:.3} a (bound {DAMBREAK_BOUND}) or surge speed error {:+.1}% (bound {:.0}%) out of bounds",
            e.rms,
            100.0 * e.speed_error(),
            100.0 * DAMBREAK_SPEED_BOUND
        );
    }
    Ok(())
}

fn validate_all(a: &ValidateArgs) -> Result<()> {
    let cases: Vec<String> =
        if a.cases.is_empty() { ALL_CASES.iter().map(|s| s.to_string()).collect() } else { a.cases.clone() };
    if let Some(c) = cases.iter().find(|c| !ALL_CASES.contains(&c.as_str())) {
        bail!("--cases: unknown case `{c}`: choose from {}", ALL_CASES.join(", "));
    }
    let base = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join("validate"));
    crate::output::prepare_dir(&base)?;
    let mut rows = Vec::new();
    for c in &cases {
        println!("== {c}");
        let mut sub = a.clone();
        sub.case = c.clone();
        sub.out = Some(base.join(c));
        let t0 = std::time::Instant::now();
        let r = validate_cmd(sub);
        let secs = t0.elapsed().as_secs_f64();
        let (pass, note) = match &r {
            Ok(()) => (true, String::new()),
            Err(e) => (false, format!("{e:#}").replace('\n', " ")),
        };
        println!(
            "== {c}: {} in {secs:.1} s{}",
            if pass { "pass" } else { "FAIL" },
            if pass { String::new() } else { format!(": {note}") }
        );
        if let Some(d) = &a.docs {
            // a case that failed its bound still wrote its records: they go into the docs too
            let copied = record_into_docs(c, &base.join(c), &backend_tag(a), d)?;
            println!("== {c}: {copied} result files copied into {}", d.display());
        }
        rows.push(
            serde_json::json!({"case": c, "pass": pass, "wall_seconds": secs, "note": note, "folder": base.join(c)}),
        );
    }
    if let Some(d) = &a.docs {
        let root = d.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        let files: Vec<PathBuf> =
            crate::docs::DOC_FILES.iter().map(PathBuf::from).filter(|p| root.join(p).exists()).collect();
        let changed = crate::docs::regenerate(root, &files, false)?;
        println!("regenerated the tables of {} doc file(s), {} changed", files.len(), changed.len());
    }
    let mut md = String::from("| case | result | wall time (s) | note |\n|---|---|---|---|\n");
    for r in &rows {
        md.push_str(&format!(
            "| {} | {} | {:.1} | {} |\n",
            r["case"].as_str().unwrap_or(""),
            if r["pass"].as_bool().unwrap_or(false) { "pass" } else { "FAIL" },
            r["wall_seconds"].as_f64().unwrap_or(0.0),
            r["note"].as_str().unwrap_or("")
        ));
    }
    crate::output::write_atomic(&base.join("summary.md"), md.as_bytes())?;
    crate::output::write_atomic(&base.join("summary.json"), serde_json::to_string_pretty(&rows)?.as_bytes())?;
    let failed: Vec<&str> =
        rows.iter().filter(|r| !r["pass"].as_bool().unwrap_or(false)).filter_map(|r| r["case"].as_str()).collect();
    println!("summary in {}", base.join("summary.md").display());
    if !failed.is_empty() {
        bail!("{} of {} validation cases failed: {}", failed.len(), rows.len(), failed.join(", "));
    }
    Ok(())
}

/// "cpu" or "cuda": the backend `--backend` resolves to on this machine.
fn backend_tag(a: &ValidateArgs) -> String {
    match a.common.backend.resolve() {
        BackendChoice::Cuda => "cuda".into(),
        _ => "cpu".into(),
    }
}

/// Copy the result files of one validation case (folder `dir`) into `docs`/results under the
/// names the docs' generated tables read, and its PNG charts into `docs`/img/<case>-<tag>/.
/// Returns the number of files copied.
fn record_into_docs(case: &str, dir: &std::path::Path, tag: &str, docs: &std::path::Path) -> Result<usize> {
    let results = docs.join("results");
    let img = docs.join("img").join(format!("{case}-{tag}"));
    std::fs::create_dir_all(&results).with_context(|| format!("creating {}", results.display()))?;
    let pairs = [
        ("validation.json".to_string(), format!("{case}-{tag}.json")),
        (format!("{case}.json"), format!("{case}-{tag}.json")),
        ("ladder.csv".to_string(), format!("{case}-ladder-{tag}.csv")),
        ("droplet_sweep.csv".to_string(), format!("{case}-sweep-{tag}.csv")),
    ];
    let mut n = 0;
    for (from, to) in pairs {
        let src = dir.join(&from);
        if src.is_file() {
            std::fs::copy(&src, results.join(&to)).with_context(|| format!("copying {}", src.display()))?;
            n += 1;
        }
    }
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "png") {
                std::fs::create_dir_all(&img).with_context(|| format!("creating {}", img.display()))?;
                std::fs::copy(&p, img.join(e.file_name())).with_context(|| format!("copying {}", p.display()))?;
                n += 1;
            }
        }
    }
    Ok(n)
}

/// `--variant LABEL:KEY=VALUE[;KEY=VALUE...]` -> (label, the --set overrides).
fn parse_variant(s: &str) -> Result<(String, Vec<String>), String> {
    let (label, sets) = s
        .split_once(':')
        .ok_or_else(|| format!("{s}: give LABEL:KEY=VALUE[;KEY=VALUE...], e.g. shift6:particles.shifting=6"))?;
    let label = label.trim();
    if label.is_empty() || label.contains([',', '"', ' ']) {
        return Err(format!("{s}: the label before ':' must be a non-empty word (no spaces, commas or quotes)"));
    }
    let sets: Vec<String> = sets.split(';').map(str::trim).filter(|kv| !kv.is_empty()).map(String::from).collect();
    if let Some(kv) = sets.iter().find(|kv| !kv.contains('=')) {
        return Err(format!("{s}: `{kv}` is not KEY=VALUE"));
    }
    Ok((label.to_string(), sets))
}

/// A resolution ladder of one cavity case: each rung is a full validation run (its own folder);
/// the error is the mean of the RMS u and RMS v errors. Writes the ladder table and the
/// convergence and accuracy-against-speed charts.
fn validate_cavity_ladder(a: &ValidateArgs) -> Result<()> {
    use crate::output::plots;
    let base = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join("validate").join(&a.case));
    crate::output::prepare_dir(&base)?;
    // every (backend, block size) configuration runs every rung: one point each in the chart
    let backends = if a.backends.is_empty() { vec![a.common.backend] } else { a.backends.clone() };
    let blocks = if a.block_sizes.is_empty() { vec![a.common.block_size] } else { a.block_sizes.clone() };
    let densities: Vec<Option<&str>> =
        if a.densities.is_empty() { vec![None] } else { a.densities.iter().map(|d| Some(d.as_str())).collect() };
    if let Some(d) = a.densities.iter().find(|d| !crate::scene::DENSITY_FORMS.contains(&d.as_str())) {
        bail!("--densities: {d} is not a density form; give summation and/or continuity");
    }
    let variants: Vec<(String, Vec<String>)> =
        if a.variants.is_empty() { vec![(String::new(), Vec::new())] } else { a.variants.clone() };
    if let Some(v) = variants.iter().enumerate().find(|(i, v)| variants[..*i].iter().any(|w| w.0 == v.0)) {
        bail!("--variant: the label {} is given twice; give each variant its own label", v.1 .0);
    }
    /// One configuration of the ladder: every rung runs once with it.
    struct Config<'a> {
        backend: BackendChoice,
        block: u32,
        density: Option<&'a str>,
        /// The variant's --set overrides.
        sets: Vec<String>,
        label: String,
    }
    let mut configs: Vec<Config> = Vec::new();
    for (vlabel, vsets) in &variants {
        for &d in &densities {
            let mut suffix = match d {
                Some(d) if densities.len() > 1 => format!(" {d}"),
                _ => String::new(),
            };
            // a variant the command line named keeps its name, alone too
            if !a.variants.is_empty() {
                suffix.push_str(&format!(" {vlabel}"));
            }
            for &b in &backends {
                if b == BackendChoice::Cpu {
                    let label = format!("cpu{suffix}");
                    configs.push(Config {
                        backend: b,
                        block: a.common.block_size,
                        density: d,
                        sets: vsets.clone(),
                        label,
                    });
                } else {
                    for &bs in &blocks {
                        let tag = if blocks.len() > 1 {
                            format!("{b:?} b{bs}").to_lowercase()
                        } else {
                            format!("{b:?}").to_lowercase()
                        };
                        let label = format!("{tag}{suffix}");
                        configs.push(Config { backend: b, block: bs, density: d, sets: vsets.clone(), label });
                    }
                }
            }
        }
    }
    // a rung's configuration in the table: its label, but a sole configuration is named by the
    // backend it ran on (what `auto` resolved to), then what its label adds (a named variant)
    let rung_label = |kind: String, label: &str| match label.split_once(' ') {
        _ if configs.len() > 1 => label.to_string(),
        Some((_, rest)) => format!("{kind} {rest}"),
        None => kind,
    };
    struct Rung {
        n: u32,
        rms_u: f64,
        rms_v: f64,
        wall: f64,
        steps: f64,
        label: String,
        /// Why the run stopped before its end (the watchdog's message), if it did.
        stopped: Option<String>,
    }
    let mut rows: Vec<Rung> = Vec::new();
    for c in &configs {
        let tag = &c.label;
        for &n in &a.ladder {
            let mut sub = a.clone();
            sub.ladder.clear();
            sub.densities.clear();
            sub.variants.clear();
            sub.common.backend = c.backend;
            sub.common.block_size = c.block;
            sub.sets.extend(c.sets.iter().cloned());
            sub.sets.push(format!("particles.resolution={n}"));
            if let Some(d) = c.density {
                sub.sets.push(format!("density={d:?}"));
            }
            // a named variant keeps its name in the folder even when it is the only one, so rungs
            // of one variant run in separate calls land where scripts/re10000_ladder_records.sh
            // reads them (nN_BACKEND_LABEL)
            let dir = if configs.len() > 1 || !a.variants.is_empty() {
                base.join(format!("n{n}_{}", tag.replace(' ', "_")))
            } else {
                base.join(format!("n{n}"))
            };
            sub.out = Some(dir.clone());
            sub.quiet = true;
            // a coarse rung may fail the bound (the table says so); a rung the watchdog stopped
            // (a void, a density blow-up: a fine rung may lose stability first) is a row of the
            // table too, and the ladder goes on; any other run that wrote no record (no GPU, a
            // bad scene) stops the ladder with its error
            let started = std::time::Instant::now();
            let r = validate_cmd(sub);
            let record = dir.join("validation.json");
            if !record.exists() {
                let e = match r {
                    Err(e) => e,
                    Ok(()) => bail!("{} ladder, {n} across on {tag}: no {} was written", a.case, record.display()),
                };
                let Some(f) = e.downcast_ref::<crate::solver::watchdog::RunFailure>() else {
                    return Err(e.context(format!("{} ladder, {n} across on {tag}", a.case)));
                };
                // the full message (with its resume hint) once; the table gets the short form
                eprintln!("{} ladder, {n} across on {tag}: {}", a.case, f.message);
                let why = format!("stopped at t = {:.3} s after {} steps: {}", f.t, f.step, f.mode.name());
                rows.push(Rung {
                    n,
                    rms_u: f64::NAN,
                    rms_v: f64::NAN,
                    wall: started.elapsed().as_secs_f64(),
                    steps: f.step as f64,
                    // as a record's backend kind: the backend `auto` ran on
                    label: rung_label(format!("{:?}", c.backend.resolve()).to_lowercase(), tag),
                    stopped: Some(why),
                });
                continue;
            }
            let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&record)?)?;
            let e = &rec["errors"];
            let kind = rec["backend"]["kind"].as_str().unwrap_or("").to_string();
            rows.push(Rung {
                n,
                rms_u: e["rms_u"].as_f64().unwrap_or(f64::NAN),
                rms_v: e["rms_v"].as_f64().unwrap_or(f64::NAN),
                wall: rec["wall_seconds"].as_f64().unwrap_or(f64::NAN),
                steps: rec["steps"].as_f64().unwrap_or(f64::NAN),
                label: rung_label(kind, tag),
                stopped: None,
            });
        }
    }
    println!("{} ladder: N across, RMS u, RMS v, wall s, steps, configuration", a.case);
    for r in &rows {
        match &r.stopped {
            None => println!("{:<5} {:.4} {:.4} {:.1} {} {}", r.n, r.rms_u, r.rms_v, r.wall, r.steps, r.label),
            Some(why) => println!("{:<5} - - {:.1} {} {} ({why})", r.n, r.wall, r.steps, r.label),
        }
    }
    let err = |r: &Rung| 0.5 * (r.rms_u + r.rms_v);
    // the order and the charts are of the rungs that ran to their end; the convergence chart
    // and the order are of the first configuration with such a rung
    let ran = rows.iter().find(|r| r.stopped.is_none()).map_or(rows[0].label.clone(), |r| r.label.clone());
    let first: Vec<&Rung> = rows.iter().filter(|r| r.label == ran && r.stopped.is_none()).collect();
    let xs: Vec<f64> = first.iter().map(|r| (r.n as f64).ln()).collect();
    let ys: Vec<f64> = first.iter().map(|r| err(r).ln()).collect();
    if first.len() >= 2 {
        println!(
            "observed order of the mean RMS error ({}): {:.2}",
            ran,
            -crate::validate::analytic::least_squares_slope(&xs, &ys)
        );
    }
    let labels: Vec<String> =
        configs.iter().map(|c| if configs.len() > 1 { c.label.clone() } else { rows[0].label.clone() }).collect();
    let mut csv = String::from("resolution,rms_u,rms_v,wall_s,steps,configuration,stopped\n");
    for r in &rows {
        let why = r.stopped.as_deref().unwrap_or("").replace(['"', '\n'], "'");
        csv.push_str(&format!(
            "{},{:.7e},{:.7e},{:.7e},{},{},\"{why}\"\n",
            r.n, r.rms_u, r.rms_v, r.wall, r.steps, r.label
        ));
    }
    crate::output::write_atomic(&base.join("ladder.csv"), csv.as_bytes())?;
    if first.is_empty() {
        bail!("{} ladder: every rung stopped before its end; ladder.csv in {} says where", a.case, base.display());
    }
    plots::line_chart(
        &base.join("ladder_convergence.png"),
        &plots::Chart {
            title: format!("{}: RMS error against Ghia ({ran})", a.case),
            x_label: "particles across".into(),
            y_label: "RMS error / U".into(),
            log_x: true,
            log_y: true,
            series: vec![
                plots::Series {
                    label: "RMS u".into(),
                    points: first.iter().map(|r| (r.n as f64, r.rms_u)).collect(),
                    style: plots::Style::LinePoints,
                },
                plots::Series {
                    label: "RMS v".into(),
                    points: first.iter().map(|r| (r.n as f64, r.rms_v)).collect(),
                    style: plots::Style::LinePoints,
                },
            ],
            ..Default::default()
        },
    )?;
    let groups = labels
        .iter()
        .map(|l| {
            let pts = rows.iter().filter(|r| &r.label == l && r.stopped.is_none()).map(|r| (r.wall, err(r)));
            (l.clone(), pts.collect::<Vec<_>>())
        })
        .filter(|g| !g.1.is_empty()) // a configuration whose every rung stopped has no point
        .collect();
    accuracy_speed_chart(&base.join("ladder_error_vs_time.png"), &a.case, "mean RMS error / U", groups)?;
    let stopped: Vec<String> =
        rows.iter().filter(|r| r.stopped.is_some()).map(|r| format!("{} across on {}", r.n, r.label)).collect();
    if !stopped.is_empty() {
        bail!(
            "{} ladder: {} of {} rungs stopped before their end ({}); the table and charts in {} hold the others",
            a.case,
            stopped.len(),
            rows.len(),
            stopped.join(", "),
            base.display()
        );
    }
    Ok(())
}

/// The accuracy-against-speed chart of a ladder: error against wall time (log-log), one point
/// series per configuration, and the Pareto front over all points (dashed; the `sphgpu docs`
/// charts mark it the same way).
fn accuracy_speed_chart(path: &Path, case: &str, y_label: &str, groups: Vec<(String, Vec<(f64, f64)>)>) -> Result<()> {
    use crate::output::plots;
    let mut series: Vec<plots::Series> = groups
        .into_iter()
        .map(|(label, points)| plots::Series { label, points, style: plots::Style::Points })
        .collect();
    crate::validate::analytic::mark_pareto_front(&mut series);
    plots::line_chart(
        path,
        &plots::Chart {
            title: format!("{case}: accuracy against speed"),
            x_label: "wall time (s)".into(),
            y_label: y_label.into(),
            log_x: true,
            log_y: true,
            series,
            ..Default::default()
        },
    )
}

/// Output folder (--out, else out/validate/<case>) and run options of a single validation run.
fn validation_run(a: &ValidateArgs, case: &str) -> Result<(PathBuf, RunOptions)> {
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join("validate").join(case));
    let opts = RunOptions {
        out_dir: Some(out.clone()),
        backend: backend_options(&a.common, false)?,
        quiet: a.quiet,
        verbose: false,
        overrides: a.sets.clone(),
        ..Default::default()
    };
    Ok((out, opts))
}

/// Write a case's validation.json: its own fields plus the run's size, time and backend.
fn write_record(
    out: &std::path::Path,
    mut record: serde_json::Value,
    s: &crate::output::report::RunSummary,
    scene: &Scene,
    sets: &[String],
) -> Result<()> {
    if let Some(m) = record.as_object_mut() {
        // what ran: the --set overrides (a ladder's variant and resolution among them; a
        // resumed run's: its checkpoint's, then this call's) and the whole scene after them (a
        // resumed run's scene is its checkpoint's)
        m.insert("overrides".into(), serde_json::json!(sets));
        m.insert("scene".into(), serde_json::to_value(scene)?);
        // a resumed run's cost is the whole run's, from t = 0 (the accuracy-speed charts read
        // these); this call's part is kept beside it
        m.insert("wall_seconds".into(), serde_json::json!(s.total_wall_seconds));
        m.insert("particles".into(), serde_json::json!(s.particles));
        m.insert("steps".into(), serde_json::json!(s.total_steps));
        if s.total_steps != s.steps || s.total_wall_seconds != s.wall_seconds {
            m.insert("this_call".into(), serde_json::json!({"steps": s.steps, "wall_seconds": s.wall_seconds}));
            if s.total_wall_seconds == s.wall_seconds {
                m.insert(
                    "wall_seconds_from".into(),
                    serde_json::json!("this call only: the earlier calls' wall time was not recorded"),
                );
            }
        }
        m.insert("t_end".into(), serde_json::json!(s.t_end));
        m.insert("backend".into(), serde_json::to_value(&s.backend)?);
    }
    crate::output::write_atomic(&out.join("validation.json"), serde_json::to_string_pretty(&record)?.as_bytes())
}

fn validate_cmd(a: ValidateArgs) -> Result<()> {
    check_checkpoint_every(a.checkpoint_every.unwrap_or(0.0))?;
    let cavity = CASES.iter().any(|c| c.name == a.case);
    let one_cavity = a.ladder.is_empty() && cavity;
    if a.error_every.unwrap_or(0.0) != 0.0 && !cavity {
        let names: Vec<&str> = CASES.iter().map(|c| c.name).collect();
        bail!("--error-every applies to the cavity cases ({}), not to `{}`", names.join(", "), a.case);
    }
    if (a.resume || a.checkpoint_every.unwrap_or(0.0) > 0.0 || a.init_from.is_some()) && !one_cavity {
        let names: Vec<&str> = CASES.iter().map(|c| c.name).collect();
        bail!(
            "--resume, --init-from and --checkpoint-every apply to one cavity case without --ladder ({}), not to `{}`",
            names.join(", "),
            a.case
        );
    }
    if a.resume && a.init_from.is_some() {
        bail!(
            "give --resume (continue the run in --out) or --init-from DIR (start a new one from DIR's state), not both"
        );
    }
    let cavity_ladder = cavity && !a.ladder.is_empty();
    if !a.densities.is_empty() && !cavity_ladder {
        bail!("--densities applies to a cavity case with --ladder; for one run give --set 'density=\"continuity\"'");
    }
    if !a.variants.is_empty() && !cavity_ladder {
        bail!("--variant applies to a cavity case with --ladder; for one run give the overrides with --set");
    }
    if (a.ca.is_some() || a.ca2_over_we.is_some() || !a.refit.is_empty()) && a.case != "droplet" {
        bail!(
            "--ca, --ca2-over-we and --refit apply to the droplet case (`sphgpu validate droplet`), not to `{}`",
            a.case
        );
    }
    if a.case == "all" {
        return validate_all(&a);
    }
    if a.case == "droplet" {
        return validate_droplet(&a);
    }
    if a.case == "dambreak3d" {
        return validate_dambreak(&a);
    }
    if a.case == "taylor-green" || a.case == "poiseuille" || a.case == "hydrostatic" {
        return validate_analytic(&a);
    }
    if !a.ladder.is_empty() && a.case.starts_with("cavity") {
        return validate_cavity_ladder(&a);
    }
    let case = CASES.iter().find(|c| c.name == a.case).ok_or_else(|| {
        let names: Vec<&str> = CASES.iter().map(|c| c.name).collect();
        anyhow!(
            "unknown validation case `{}`: choose one of {}, dambreak3d, droplet, taylor-green, poiseuille, hydrostatic, all",
            a.case,
            names.join(", ")
        )
    })?;
    let mut scene = Scene::from_toml(case.scene, case.name)?.with_overrides(&a.sets)?;
    if scene.name.is_empty() {
        scene.name = case.name.into();
    }
    let (out, mut opts) = validation_run(&a, case.name)?;
    opts.checkpoint_every = a.checkpoint_every.unwrap_or(0.0);
    let mut error_every = a.error_every.unwrap_or(0.0);
    let mut resumed_at = None;
    if a.resume {
        let path = out.join("checkpoint.bin");
        if !path.exists() {
            bail!(
                "--resume: no checkpoint in {} (write one with --checkpoint-every, or stop a run with Ctrl-C; give the folder with --out)",
                out.display()
            );
        }
        let (s, (c, meta)) = read_resume(&out)?;
        let s = s.with_overrides(&a.sets)?;
        if s.name != scene.name {
            bail!(
                "--resume: the checkpoint in {} is of scene `{}`, not of case {} (scene `{}`): give the case it was written by",
                out.display(),
                s.name,
                case.name,
                scene.name
            );
        }
        check_before_average_window("--resume", c.t, s.time.t_end)?;
        resumed_at = Some(c.t);
        scene = s;
        // the intervals the run was started with, unless given anew
        let mut kept = Vec::new();
        opts.checkpoint_every =
            resumed_interval("--checkpoint-every", a.checkpoint_every, meta.checkpoint_every, &mut kept);
        error_every = resumed_interval("--error-every", a.error_every, meta.error_every, &mut kept);
        say_kept_intervals(&kept, a.quiet);
        opts.overrides = meta.overrides_then(&a.sets);
        opts.resume = Some((c, meta));
    }
    if let Some(src) = &a.init_from {
        let (c, meta) = init_from_other_resolution(src, &out, &scene, &opts, &a.sets)?;
        resumed_at = Some(c.t);
        opts.overrides = meta.overrides.clone();
        opts.resume = Some((c, meta));
    }
    // a run begun by --init-from says so in the records of every call
    let initialised_from = opts.resume.as_ref().and_then(|(_, m)| m.initialised_from.clone());
    opts.continue_with = Some(format!("sphgpu validate {} --resume --out {}", case.name, out.display()));
    opts.error_every = error_every;
    let history = if error_every != 0.0 {
        cavity::ErrorHistory::check(error_every, scene.output_interval())?;
        Some(cavity::ErrorHistory { every: error_every, path: out.join("error_history.csv"), resumed_at })
    } else {
        None
    };
    on_interrupt_checkpoint();
    let run = cavity::run_case_against(&scene, &opts, case.re, case.reference, history.as_ref())?;
    if history.is_some() && !run.history.is_empty() {
        cavity::write_history_chart(
            &out.join("error_history.png"),
            &run.history,
            scene.dim as usize,
            case.re,
            case.bound,
        )?;
    }
    let (err, res) = (&run.errors, &run.result);
    let label = format!("{} particles, mean of {} samples", res.summary.particles, run.average.samples);
    cavity::write_profiles(&out, &run.average, &label)?;
    cavity::write_field_map(
        &out,
        &run.params,
        &run.result.last,
        scene.max_wall_speed(),
        50,
        &format!(
            "cavity Re {}: |u|/U on a 50 x 50 grid{}, t = {:.1} s",
            case.re,
            if scene.dim == 3 { " (plane y = 0.5)" } else { "" },
            run.result.last.time
        ),
    )?;
    let w = if scene.dim == 3 { "w" } else { "v" };
    let trend = cavity::EnergyTrend::of(&res.history);
    let record = serde_json::json!({
        "case": case.name,
        "reference": case.reference.label(),
        "second_profile": if scene.dim == 3 { "w(x) on z = 0.5, y = 0.5 (the errors' v fields)" } else { "v(x) on y = 0.5" },
        "errors": err,
        "bound_rms": case.bound,
        "averaged_samples": run.average.samples,
        "average_window": cavity::AVERAGE_WINDOW,
        "pass": err.rms_u <= case.bound && err.rms_v <= case.bound,
        "resumed_at": resumed_at,
        "initialised_from": initialised_from,
        "kinetic_energy": trend,
        "error_history": history.as_ref().map(|h| serde_json::json!({
            "every": h.every,
            "file": "error_history.csv",
            "rows": run.history.len(),
        })),
    });
    write_record(&out, record, &res.summary, &scene, &opts.overrides)?;
    println!("case            Re     N        RMS u    max u    RMS {w}    max {w}    bound   result");
    let pass = err.rms_u <= case.bound && err.rms_v <= case.bound;
    println!(
        "{:<15} {:<6} {:<8} {:<8.4} {:<8.4} {:<8.4} {:<8.4} {:<7.3} {}",
        case.name,
        case.re,
        res.summary.particles,
        err.rms_u,
        err.max_u,
        err.rms_v,
        err.max_v,
        case.bound,
        if pass { "pass" } else { "FAIL" }
    );
    for e in &err.excluded {
        println!("  left out: {e}");
    }
    if let Some(e) = &trend {
        // a run with the test off (steady_tol = 0, the paper's fixed-length cases) is judged by
        // the case files' tolerance
        let tol = if scene.time.steady_tol > 0.0 { scene.time.steady_tol } else { cavity::CASE_STEADY_TOL };
        // judged as the steady-state test judges: by the slope fitted over its window
        let (rate, fitted) = match (e.window_s, e.window_rate_per_s) {
            (Some(w), Some(r)) => (r, format!(", |dE/dt|/E fitted over the last {w:.1} s {r:.1e} per s")),
            _ => (e.rate_per_s.abs(), String::new()),
        };
        let steady = if res.summary.steady_state_reached {
            "steady: the steady-state test stopped the run".to_string()
        } else if rate < tol {
            format!("changing by less than {tol:e} per s")
        } else {
            format!("not steady (over {tol:e} per s), so the flow and its error still change with time")
        };
        println!(
            "  kinetic energy {:.4e} {} at t = {:.1} s, {:+.2}% over the last {:.1} s ({:.1e} per s){fitted}: {steady}",
            e.final_value,
            if scene.dim == 3 { "J" } else { "J/m" },
            res.summary.t_end,
            100.0 * e.relative_change,
            e.over_s,
            e.rate_per_s
        );
    }
    if let Some(h) = &history {
        println!(
            "  error history: {} rows, every {} s, in {} and error_history.png",
            run.history.len(),
            h.every,
            h.path.display()
        );
    }
    if !pass {
        bail!("{}: RMS error above the bound {} (u {:.4}, {w} {:.4})", case.name, case.bound, err.rms_u, err.rms_v);
    }
    Ok(())
}

fn info_cmd(c: CommonArgs) -> Result<()> {
    backend_options(&c, false)?;
    println!("sphgpu {}", env!("CARGO_PKG_VERSION"));
    println!("cpu backend: {}", crate::backend::cpu::cpu_name());
    crate::backend::cuda::print_info(c.block_size);
    Ok(())
}

fn bench_cmd(a: BenchArgs) -> Result<()> {
    if let Some(t) = a.threads {
        if t == 0 {
            bail!("--threads 0: give at least one thread");
        }
        let _ = rayon::ThreadPoolBuilder::new().num_threads(t).build_global();
    }
    let three = a.dim == 3;
    let sizes = match (a.sizes.is_empty(), three) {
        (false, _) => a.sizes,
        (true, false) => crate::bench::DEFAULT_SIZES.to_vec(),
        (true, true) => crate::bench::DEFAULT_SIZES_3D.to_vec(),
    };
    let cpu_max =
        a.cpu_max.unwrap_or(if three { crate::bench::DEFAULT_CPU_MAX_3D } else { crate::bench::DEFAULT_CPU_MAX });
    let cfg = crate::bench::BenchConfig {
        dim: a.dim,
        backends: crate::bench::resolve_backends(&a.backends)?,
        sizes,
        cpu_max,
        block_size: a.block_size,
        block_sizes: a.block_sizes,
        block_sweep_n: a.block_sweep_n,
        h_over_dr: a.h_over_dr,
        cells_per_support: a.cells_per_support,
        x_split: a.x_split,
        density: a.density,
        fast_math: a.fast_math,
        steps: a.steps,
        warmup: a.warmup,
        out: a.out,
        quiet: a.quiet,
    };
    crate::bench::bench(&cfg)?;
    Ok(())
}

/// Parse the command line and run; errors are returned for `main` to print on one line.
pub fn main_with_args<I, T>(args: I) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            // --help and --version print and succeed; usage errors print clap's message
            if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                bail!(
                    "no command given: use `sphgpu run [SCENE]`, `sphgpu validate CASE`, `sphgpu bench` or `sphgpu info` (see `sphgpu --help`)"
                );
            }
            if e.use_stderr() {
                // clap's message spans several lines; keep the problem and its hints on one
                let msg = e.to_string();
                let parts: Vec<&str> = msg
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
                    .collect();
                let line = parts.join(" ").trim_start_matches("error: ").to_string();
                bail!("{line} (see `sphgpu --help`)");
            }
            let _ = e.print();
            return Ok(());
        }
    };
    match cli.cmd {
        Command::Run(a) => run_cmd(a),
        Command::Validate(a) => validate_cmd(a),
        Command::Stability(a) => stability_cmd(a),
        Command::Info(c) => info_cmd(c),
        Command::Bench(a) => bench_cmd(a),
        Command::Docs(a) => docs_cmd(a),
        Command::MpiRun(a) => mpi_run_cmd(a), // MPI (issue #7)
    }
}

/// The binary's entry: one-line error, exit code 1.
pub fn main() -> std::process::ExitCode {
    match main_with_args(std::env::args_os()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            if e.downcast_ref::<solver::Interrupted>().is_some() {
                eprintln!("sphgpu: {msg}");
                return std::process::ExitCode::from(130);
            }
            eprintln!("error: {msg}");
            std::process::ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shipped validation case parses, passes the scene checks, has the Reynolds number
    /// its reference table is read at, and runs longer than the averaging window.
    #[test]
    fn every_validation_case_is_a_valid_scene_at_its_reynolds_number() {
        for c in &CASES {
            let s = crate::scene::Scene::from_toml(c.scene, c.name).unwrap_or_else(|e| panic!("{}: {e:#}", c.name));
            s.validate().unwrap_or_else(|e| panic!("{}: {e:#}", c.name));
            let re = s.reynolds();
            assert!((re - c.re as f64).abs() <= 1e-9 * c.re as f64, "{}: Re {re} against the table's {}", c.name, c.re);
            assert!(s.time.t_end > cavity::AVERAGE_WINDOW, "{}: t_end {}", c.name, s.time.t_end);
            // the tolerance a run with the test off is judged by is the case files' own
            assert_eq!(s.time.steady_tol, cavity::CASE_STEADY_TOL, "{}", c.name);
            c.reference.tables(c.re).unwrap_or_else(|e| panic!("{}: {e:#}", c.name));
        }
        // the Re 10000 case ships the setting that passed its bound (docs/validation.md)
        let s = crate::scene::Scene::from_toml(CASES[2].scene, CASES[2].name).unwrap();
        assert_eq!(CASES[2].name, "cavity-re10000");
        assert_eq!((s.particles.transport_pressure, s.eos.background_pressure, s.time.t_end), (100.0, 0.0, 250.0));
    }

    #[test]
    fn a_case_folder_lands_under_the_names_the_docs_tables_read() {
        let root = std::env::temp_dir().join(format!("sphgpu-record-{}", std::process::id()));
        let case = root.join("out").join("cavity-re100");
        std::fs::create_dir_all(case.join("rung_32")).unwrap();
        std::fs::write(case.join("validation.json"), "{}").unwrap();
        std::fs::write(case.join("ladder.csv"), "resolution\n32\n").unwrap();
        std::fs::write(case.join("profiles.png"), [0u8; 4]).unwrap();
        std::fs::write(case.join("rung_32").join("field.png"), [0u8; 4]).unwrap(); // not copied
        let docs = root.join("docs");
        assert_eq!(record_into_docs("cavity-re100", &case, "cuda", &docs).unwrap(), 3);
        assert!(docs.join("results/cavity-re100-cuda.json").is_file());
        assert!(docs.join("results/cavity-re100-ladder-cuda.csv").is_file());
        assert!(docs.join("img/cavity-re100-cuda/profiles.png").is_file());
        assert!(!docs.join("img/cavity-re100-cuda/field.png").exists());
        std::fs::remove_dir_all(&root).ok();
    }
}
