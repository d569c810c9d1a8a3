//! Bad input gets a one-line error that names the problem and the fix, exit code 1, no panic.
//!
//! Table-driven: every scene case is a small TOML file `tests/bad/NAME.toml` (cases/cavity_re100.toml
//! at 16 x 16 with one thing broken) run through the real binary as
//! `sphgpu run tests/bad/NAME.toml --backend cpu --out <tmp> -q`; every command-line case is an
//! argument list. Each must exit 1 with exactly one stderr line `error: ...` that contains the
//! expected fragment, print nothing on stdout, write no frame (it fails before a simulation) and
//! show no panic. A bounded fuzz test then throws a few thousand mutated scene texts at the
//! library's parser, validation and particle setup and checks that none of them panics.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Scene-file cases: file in tests/bad/ and a fragment of the error line (after `error: `).
const SCENE_CASES: &[(&str, &str)] = &[
    ("does_not_exist.toml", "scene file tests/bad/does_not_exist.toml not found (list the cases with `ls cases/`)"),
    // `dim = = 2` on line 4: the second `=` is column 7
    ("syntax_error.toml", "tests/bad/syntax_error.toml: line 4, column 7: extra `=`"),
    (
        "unknown_key.toml",
        "tests/bad/unknown_key.toml: line 5, column 1: unknown field `foo`, expected one of `version`, `name`, \
         `dim`, `domain`, `particles`, `phase`, `fill`, `eos`, `viscous_term`, `density`, `density_resum`, `gravity`, `surface_tension`, `initial_velocity`, `time`, `output` (remove it or fix its spelling",
    ),
    (
        "unknown_key_nested.toml",
        "tests/bad/unknown_key_nested.toml: line 13, column 1: unknown field `spacing`, expected one of `resolution`, \
         `h_over_dr`, `shifting`, `transport_pressure`, `cells_per_support`, `x_split`, `position_carry` (remove it or fix its spelling",
    ),
    ("missing_time.toml", "tests/bad/missing_time.toml: missing field `time`: add it (docs/scenes.md lists every key)"),
    ("wrong_version.toml", "scene version 2 is not supported: this build reads version 1 (set version = 1)"),
    ("dim_4.toml", "dim = 4: must be 2 or 3 (set dim = 2"),
    ("size_entries.toml", "domain.size has 3 entries but dim = 2: give one side length per axis"),
    ("viscosity_negative.toml", "phase[0].viscosity = -0.01: must be a positive dynamic viscosity (Pa s)"),
    ("viscosity_zero.toml", "phase[0].viscosity = 0: must be a positive dynamic viscosity (Pa s)"),
    ("density_negative.toml", "phase[0].density = -1: must be a positive density (kg/m^3)"),
    ("density_zero.toml", "phase[0].density = 0: must be a positive density (kg/m^3)"),
    ("resolution_zero.toml", "particles.resolution = 0: give the number of particles across the box (e.g. 64)"),
    ("h_over_dr_small.toml", "particles.h_over_dr = 0.5: must be >= 1 (the kernel needs neighbours; the paper uses 2)"),
    ("h_over_dr_nan.toml", "particles.h_over_dr = NaN: must be >= 1"),
    ("h_over_dr_large.toml", "particles.h_over_dr = 5: above 4 the neighbour count explodes; use 1.3 to 3"),
    ("x_split_range.toml", "particles.x_split = 9: must be 0 (automatic) or 1 to 4"),
    (
        "fill_outside.toml",
        "fill[0] (min [2.0, 2.0], max [3.0, 3.0]) lies entirely outside the box [0, 1] x [0, 1]: move it inside or remove it",
    ),
    (
        "fill_bad_phase.toml",
        "fill[0].phase = 1: only 1 phase(s) declared: use a phase index from 0 to 0 or add a [[phase]]",
    ),
    ("sound_speed_negative.toml", "eos.sound_speed = -10: must be positive (m/s); about 10x the largest flow speed"),
    ("gamma_range.toml", "eos.gamma = 0.5: must lie in [1, 10] (7 for water)"),
    ("gamma_large.toml", "eos.gamma = 12: must lie in [1, 10] (7 for water)"),
    ("t_end_zero.toml", "time.t_end = 0: must be a positive time (s)"),
    ("t_end_negative.toml", "time.t_end = -1: must be a positive time (s)"),
    ("dt_negative.toml", "time.dt = -0.001: must be >= 0 (s); 0 selects the adaptive step"),
    // 64 x 64 cavity: h = 1/32 m, acoustic limit 0.25 h / (c0 + U) = 7.1e-4 s
    ("dt_unstable.toml", "time.dt = 1e-2 s is 14.1x the acoustic (CFL) limit 7.10"),
    ("dt_unstable.toml", "the run would blow up; lower dt or set time.dt = 0 (adaptive)"),
    (
        "size_not_multiple.toml",
        "domain.size[1] = 0.53 is not a whole number of particle spacings dr = 0.0625 (size[0]/resolution): \
         change the box or the resolution",
    ),
    (
        "box_too_small.toml",
        "domain.size[1] = 0.25 is smaller than two kernel supports (4h = 0.5000): raise the resolution or lower h_over_dr",
    ),
    ("wall_z_2d.toml", "domain.wall_velocity.z_min/z_max given in a 2D scene: remove them or set dim = 3"),
    ("too_many_phases.toml", "5 phases given: at most 4 are supported"),
    (
        "clamp_negative_type.toml",
        "tests/bad/clamp_negative_type.toml: line 22, column 18: invalid type: string \"yes\", expected a boolean",
    ),
];

/// A command-line case. In `args`, `{out}` is a fresh folder that does not exist yet and `{file}` a
/// regular file; every fragment of `expect` must appear in the error line.
struct CliCase {
    args: &'static [&'static str],
    expect: &'static [&'static str],
    /// Only meaningful where no CUDA device is usable.
    needs_no_gpu: bool,
}

const fn cli(args: &'static [&'static str], expect: &'static [&'static str]) -> CliCase {
    CliCase { args, expect, needs_no_gpu: false }
}

/// The scene of the command-line cases: the default cavity, small and short.
const SMALL: [&str; 4] = ["--set", "particles.resolution=16", "--t-end", "0.01"];

const BLOCK_MSG: &str =
    "threads per block: must be a multiple of the warp size 32 between 32 and 1024 (see `sphgpu --help`)";

const CLI_CASES: &[CliCase] = &[
    cli(
        &["bench", "--dim", "3", "--sizes", "4000", "--backends", "cpu", "--out", "{out}"],
        &["--sizes: 4000 is not a perfect cube; the 3D cavity lays out cbrt(N) x cbrt(N) x cbrt(N) particles, \
           use 3375 (15^3) or 4096 (16^3)"],
    ),
    cli(
        &["bench", "--dim", "4", "--backends", "cpu", "--out", "{out}"],
        &["--dim 4: the benchmark cavity is 2D or 3D (give --dim 2 or --dim 3)"],
    ),
    cli(
        &["validate", "dambreak3d", "--backend", "cpu", "-q", "--out", "{out}", "--set", "gravity=[0.0,-9.81,0.0]"],
        &["dambreak3d: gravity = [0.0, -9.81, 0.0]: the case needs gravity along -z, e.g. gravity = [0.0, 0.0, -9.81]"],
    ),
    cli(
        &["validate", "dambreak3d", "--backend", "cpu", "-q", "--out", "{out}", "--set", "fill.0.min=[0.05,0.0,0.0]"],
        &["dambreak3d: fill[0].min = [0.05, 0.0, 0.0]: the column must stand on the floor against the wall x = 0 \
           (min x = z = 0)"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--block-size", "100"],
        &["invalid value '100' for '--block-size <BLOCK_SIZE>': 100 ", BLOCK_MSG],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--block-size", "2048"],
        &["invalid value '2048' for '--block-size <BLOCK_SIZE>': 2048 ", BLOCK_MSG],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--block-size", "0"],
        &["invalid value '0' for '--block-size <BLOCK_SIZE>': 0 ", BLOCK_MSG],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--block-size", "abc"],
        &["invalid value 'abc' for '--block-size <BLOCK_SIZE>': `abc` is not a whole number"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "eos.nope=1"],
        &["--set eos.nope=1: unknown key `eos.nope` (no `nope` in the scene; see docs/scenes.md)"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "phase.1.viscosity=0.1"],
        &["--set phase.1.viscosity=0.1: unknown key `phase.1.viscosity` (no `1` in the scene"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "eos.sound_speed"],
        &["--set eos.sound_speed: expected key=value, e.g. --set eos.sound_speed=20"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "particles.resolution=-3"],
        &["--set particles.resolution=-3: invalid value: integer `-3`, expected u32 (docs/scenes.md gives each key's type)"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "phase.0.density=dense"],
        &["--set phase.0.density=dense: invalid type: string \"dense\", expected f64"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "particles.resolution=100000000"],
        &["particles.resolution = 100000000 give 1.000e16 particles, above this build's limit of 2^31: \
           lower the resolution or shrink the box"],
    ),
    // --t-end and --dt go through --set: Rust's `NaN` spelling must still reach validation
    cli(&["run", "--backend", "cpu", "-q", "--out", "{out}", "--t-end", "nan"], &["time.t_end = NaN: must be a positive time (s)"]),
    // `--t-end -1` (with a space) is taken by clap for an unknown flag `-1`; `=` passes the value
    cli(&["run", "--backend", "cpu", "-q", "--out", "{out}", "--t-end=-1"], &["time.t_end = -1: must be a positive time (s)"]),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--dt=-0.5"],
        &["time.dt = -0.5: must be >= 0 (s); 0 selects the adaptive step"],
    ),
    CliCase {
        args: &["run", "--backend", "cuda", "-q", "--out", "{out}", "--set", "particles.resolution=16", "--t-end", "0.01"],
        expect: &["--backend cuda: no usable GPU (", "); run with --backend cpu or --backend auto"],
        needs_no_gpu: true,
    },
    cli(&["run", "--backend", "cpu", "-q", "--out", "{out}", "--threads", "0"], &["--threads 0: give at least one thread"]),
    cli(&["info", "--threads", "0"], &["--threads 0: give at least one thread"]),
    cli(&["frobnicate"], &["unrecognized subcommand 'frobnicate' (see `sphgpu --help`)"]),
    cli(&["run", "--bogus"], &["unexpected argument '--bogus' found"]),
    cli(&["run", "--t-end", "soon"], &["invalid value 'soon' for '--t-end <SECONDS>'"]),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "/proc/sphgpu-test"],
        &["cannot create output folder /proc/sphgpu-test: ", "(choose another with --out)"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{file}/sub"],
        &["cannot create output folder ", "/sub: ", "/file is a file, not a folder (choose another with --out)"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{file}"],
        &["cannot create output folder ", "/file is a file, not a folder (choose another with --out)"],
    ),
    cli(
        &["run", "tests/bad", "--backend", "cpu", "-q", "--out", "{out}"],
        &["cannot read scene file tests/bad: "],
    ),
    cli(
        &["stability", "--case", "droplet", "--density-ratios", "0.5", "--backend", "cpu", "--out", "{out}"],
        &["--density-ratios: give rho_D / rho_G values >= 1, comma-separated"],
    ),
    cli(
        &["stability", "--case", "droplet", "--periods", "0", "--backend", "cpu", "--out", "{out}"],
        &["--periods 0: must be positive (Lamb periods)"],
    ),
    cli(
        &["run", "cases/droplet.toml", "--backend", "cpu", "-q", "--out", "{out}", "--set", "surface_tension.curvature=\"mean\"", "--t-end", "0.001"],
        &["surface_tension.curvature = \"mean\": choose one of \"particle\", \"interface\", \"interface_mean\", \"tangent\", \"tangent_mean\""],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "density=\"sum\"", "--t-end", "0.01"],
        &["density = \"sum\": choose \"summation\" or \"continuity\""],
    ),
    cli(
        &["run", "cases/droplet.toml", "--backend", "cpu", "-q", "--out", "{out}", "--set", "density=\"continuity\"", "--t-end", "0.001"],
        &["density = \"continuity\" with 2 phases: the continuity density is for single-phase scenes; use \"summation\" (Hu & Adams) for multiphase flow"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "particles.transport_pressure=-1", "--t-end", "0.01"],
        &["particles.transport_pressure = -1: must be a finite pressure >= 0 Pa (0 = off; rho0 c0^2 / 10 to rho0 c0^2 typical)"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "particles.transport_pressure=100", "--set", "particles.shifting=6", "--t-end", "0.01"],
        &["particles.shifting = 6 and particles.transport_pressure = 100: both shift the particles each drift; set one of them to 0"],
    ),
    cli(
        &["run", "--backend", "cpu", "-q", "--out", "{out}", "--set", "particles.position_carry=\"yes\"", "--t-end", "0.01"],
        &["particles.position_carry = \"yes\": must be one of [\"auto\", \"on\", \"off\"] (\"auto\": on with more than one phase)"],
    ),
    cli(
        &["run", "cases/droplet.toml", "--backend", "cpu", "-q", "--out", "{out}", "--set", "phase.1.initial_pressure=50", "--t-end", "0.001"],
        &["phase[1].initial_pressure = 50 Pa: must be finite and within 10% of the Tait stiffness B = rho_max c0^2 / gamma = 76.1904 Pa"],
    ),
    cli(
        &["run", "cases/droplet.toml", "--backend", "cpu", "-q", "--out", "{out}", "--set", "particles.transport_pressure=100", "--t-end", "0.001"],
        &["particles.transport_pressure with 2 phases: its shift would move particles across the interface; use it in single-phase scenes"],
    ),
    cli(
        &["validate", "cavity-re100", "--densities", "summation,continuity", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--densities applies to a cavity case with --ladder; for one run give --set 'density=\"continuity\"'"],
    ),
    cli(
        &["validate", "cavity-re100", "--ladder", "16", "--densities", "summation,sum", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--densities: sum is not a density form; give summation and/or continuity"],
    ),
    cli(
        &["validate", "cavity-re100", "--variant", "shift6:particles.shifting=6", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--variant applies to a cavity case with --ladder; for one run give the overrides with --set"],
    ),
    cli(
        &["validate", "cavity-re100", "--ladder", "16", "--variant", "a:", "--variant", "a:particles.shifting=6", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--variant: the label a is given twice; give each variant its own label"],
    ),
    cli(
        &["validate", "cavity-re100", "--ladder", "16", "--variant", "shift6", "--backend", "cpu", "-q", "--out", "{out}"],
        &["shift6: give LABEL:KEY=VALUE[;KEY=VALUE...], e.g. shift6:particles.shifting=6"],
    ),
    cli(
        &["validate", "cavity-re100", "--ladder", "16", "--variant", "s:particles.shifting", "--backend", "cpu", "-q", "--out", "{out}"],
        &["s:particles.shifting: `particles.shifting` is not KEY=VALUE"],
    ),
    cli(
        &["validate", "cavity-re100", "--resume", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--resume: no checkpoint in ", " (write one with --checkpoint-every, or stop a run with Ctrl-C; give the folder with --out)"],
    ),
    cli(
        &["validate", "droplet", "--resume", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--resume, --init-from and --checkpoint-every apply to one cavity case without --ladder (cavity-re100, "],
    ),
    cli(
        &["validate", "cavity-re100", "--init-from", "{out}", "--backend", "cpu", "-q", "--out", "{out}/new"],
        &["--init-from: no checkpoint in ", " (a validation writes one with --checkpoint-every, or on Ctrl-C)"],
    ),
    cli(
        &["validate", "cavity-re100", "--resume", "--init-from", "{out}", "--backend", "cpu", "-q", "--out", "{out}"],
        &["give --resume (continue the run in --out) or --init-from DIR (start a new one from DIR's state), not both"],
    ),
    cli(
        &["validate", "cavity-re100", "--checkpoint-every=-1", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--checkpoint-every -1: give a simulated time >= 0 (s)"],
    ),
    cli(
        &["validate", "droplet", "--refit", "README.md", "--out", "{out}"],
        &["the history README.md: not a droplet history (header `# sphgpu`, expected `t,t_over_T_lamb,deformation`)"],
    ),
    cli(
        &["validate", "droplet", "--refit", "docs/results/droplet-history-40-cpu.csv", "--sigma", "2", "--out", "{out}"],
        &["the history docs/results/droplet-history-40-cpu.csv was run with T_Lamb = 0.208364 s, the scene given here \
           has 0.146332 s (0.147336 s at the nominal radius): give the run's --sigma, --resolution and --set overrides"],
    ),
    cli(
        &["validate", "droplet", "--refit", "docs/results/droplet-history-40-cpu.csv", "--sigma", "1,2", "--out", "{out}"],
        &["--refit takes one --sigma (the histories' run), not 2"],
    ),
    cli(
        &["validate", "droplet", "--refit", "tests/bad/no_such_history.csv", "--out", "{out}"],
        &["reading the history tests/bad/no_such_history.csv: "],
    ),
    cli(
        &["validate", "droplet", "--ca", "0", "--resolution", "40", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--ca 0: the capillary number mu_D u0 / sigma must be positive (the paper's is 0.065)"],
    ),
    cli(
        &["validate", "droplet", "--ca2-over-we=-1", "--resolution", "40", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--ca2-over-we -1: Ca^2/We = mu_D^2 / (R sigma rho_D) must be positive (the paper's is 0.055)"],
    ),
    cli(
        &["validate", "cavity-re100", "--ca", "0.05", "--backend", "cpu", "-q", "--out", "{out}"],
        &["--ca, --ca2-over-we and --refit apply to the droplet case (`sphgpu validate droplet`), not to `cavity-re100`"],
    ),
    cli(
        &["validate", "nosuchcase", "--backend", "cpu", "-q", "--out", "{out}"],
        &["unknown validation case `nosuchcase`: choose one of cavity-re100, cavity-re1000, cavity-re10000, cavity3d-re100, cavity3d-re1000, dambreak3d, droplet, taylor-green, poiseuille, hydrostatic, all"],
    ),
];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty scratch folder under the system temp dir.
fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sphgpu-bad-input-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run the binary; check the house rule and the fragments. Returns a failure description.
fn check(label: &str, args: &[String], expect: &[&str], out: Option<&Path>) -> Option<String> {
    let o = Command::new(env!("CARGO_BIN_EXE_sphgpu"))
        .args(args)
        .current_dir(root())
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("sphgpu binary runs");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut why = Vec::new();
    if o.status.code() != Some(1) {
        why.push(format!("exit status {:?}, expected 1", o.status.code()));
    }
    if stderr.lines().count() != 1 || !stderr.ends_with('\n') {
        why.push(format!("stderr has {} lines, expected exactly one", stderr.lines().count()));
    }
    if !stderr.starts_with("error: ") {
        why.push("stderr does not start with `error: `".into());
    }
    for f in expect {
        if !stderr.contains(f) {
            why.push(format!("missing fragment `{f}`"));
        }
    }
    if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") {
        why.push("it panicked".into());
    }
    if !stdout.is_empty() {
        why.push(format!("stdout not empty: {stdout:?}"));
    }
    if let Some(dir) = out.filter(|d| d.is_dir()) {
        let written: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".vtu") || n.ends_with(".pvd") || n.ends_with(".csv") || n.ends_with(".json"))
            .collect();
        if !written.is_empty() {
            why.push(format!("a simulation ran and wrote {written:?}"));
        }
    }
    if why.is_empty() {
        None
    } else {
        Some(format!("{label}: {}\n    args: {args:?}\n    stderr: {stderr}", why.join("; ")))
    }
}

fn report(failures: Vec<String>, total: usize) {
    assert!(failures.is_empty(), "{} of {total} bad-input cases failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn bad_scene_files_fail_with_one_line() {
    let tmp = scratch("scenes");
    let mut failures = Vec::new();
    for (k, (file, expect)) in SCENE_CASES.iter().enumerate() {
        let out = tmp.join(format!("out{k}"));
        let args: Vec<String> = vec![
            "run".into(),
            format!("tests/bad/{file}"),
            "--backend".into(),
            "cpu".into(),
            "--out".into(),
            out.display().to_string(),
            "-q".into(),
        ];
        failures.extend(check(file, &args, &[expect], Some(&out)));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    report(failures, SCENE_CASES.len());
}

#[test]
fn bad_command_lines_fail_with_one_line() {
    let tmp = scratch("cli");
    let file = tmp.join("file");
    std::fs::write(&file, b"a regular file, not a folder\n").unwrap();
    let gpu = sphgpu::backend::cuda::device_available();
    let mut failures = Vec::new();
    let mut ran = 0;
    for (k, c) in CLI_CASES.iter().enumerate() {
        if c.needs_no_gpu && gpu {
            eprintln!("skipped {:?}: a CUDA device is usable here", c.args);
            continue;
        }
        let out = tmp.join(format!("out{k}"));
        let mut args: Vec<String> = c
            .args
            .iter()
            .map(|a| a.replace("{out}", &out.display().to_string()).replace("{file}", &file.display().to_string()))
            .collect();
        // keep every case that gets as far as a scene small and short
        if c.args[0] == "run" && !c.args.iter().any(|a| a.starts_with("--set") || a.starts_with("--t-end")) {
            args.extend(SMALL.iter().map(|s| s.to_string()));
        }
        failures.extend(check(&format!("case {k}"), &args, c.expect, Some(&out)));
        ran += 1;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    report(failures, ran);
}

/// Every file in tests/bad/ is used by the table, and the table names no file that is missing
/// (except the one that tests a missing file).
#[test]
fn bad_folder_matches_the_table() {
    let mut on_disk: Vec<String> = std::fs::read_dir(root().join("tests/bad"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    on_disk.sort();
    for f in &on_disk {
        assert!(SCENE_CASES.iter().any(|(n, _)| n == f), "tests/bad/{f} is not in SCENE_CASES");
    }
    for (n, _) in SCENE_CASES {
        assert_eq!(on_disk.contains(&n.to_string()), *n != "does_not_exist.toml", "tests/bad/{n}");
    }
}

// ---------------------------------------------------------------------------------------------
// Bounded fuzz / property test
// ---------------------------------------------------------------------------------------------

/// xorshift64* (deterministic, no crates).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }
}

/// Values that replace a number in the scene text.
const VALUES: &[&str] = &[
    "-1",
    "0",
    "0.0",
    "-0.0",
    "1",
    "2",
    "3",
    "4",
    "5",
    "7",
    "16",
    "17",
    "32",
    "63",
    "64",
    "65",
    "-64",
    "0.5",
    "1.5",
    "0.99",
    "2.5",
    "1e-9",
    "-1e-9",
    "1e9",
    "1e308",
    "-1e308",
    "1e-308",
    "4294967295",
    "4294967296",
    "-2147483648",
    "99999999999999999999",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "+inf",
    "NaN",
    "Infinity",
    "",
    "\"\"",
    "\"1\"",
    "[]",
    "[1.0]",
    "[1.0, 1.0, 1.0]",
    "[[]]",
    "{}",
    "true",
    "0x10",
    "1_000",
    "1__0",
    "1.",
    ".5",
    "1e",
    "--1",
    "0.015625",
    "0.53",
    "12.0",
    "-10.0",
    "0.01",
];

/// Bytes and snippets inserted or substituted at random.
const SNIPPETS: &[&str] = &[
    "=",
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    ".",
    ",",
    "\"",
    "'",
    "#",
    "\n",
    " ",
    "\t",
    "-",
    "+",
    "0",
    "9",
    "e",
    "x",
    "_",
    "\\",
    "é",
    "\u{0}",
    "\r",
    "\u{feff}",
    "\"\"\"",
    "'''",
    "dim = 3\n",
    "[[fill]]\nmin = [0.0, 0.0]\nmax = [0.5, 0.5]\n",
    "[[phase]]\ndensity = 1.0\nviscosity = 0.01\n",
    "gravity = [0.0, -9.81]\n",
    "z_max = [1.0, 0.0]\n",
    "\n[domain]\n",
    "phase = 3\n",
    "wall_velocity.z_min = [0.0, 0.0, 1.0]\n",
];

/// Dotted keys for random `--set` overrides (real ones and junk).
const SET_KEYS: &[&str] = &[
    "version",
    "dim",
    "name",
    "domain.size",
    "domain.size.0",
    "domain.wall_velocity.y_max",
    "domain.wall_velocity.y_max.0",
    "particles.resolution",
    "particles.h_over_dr",
    "density",
    "phase.0.density",
    "phase.0.viscosity",
    "phases.0.viscosity",
    "phase.1.density",
    "phase",
    "phase.0",
    "eos",
    "eos.sound_speed",
    "eos.gamma",
    "eos.background_pressure",
    "time.t_end",
    "time.dt",
    "time.cfl",
    "time.steady_tol",
    "output.interval",
    "output.vtk",
    "gravity",
    "fill",
    "",
    ".",
    "eos..gamma",
    "domain.size.9",
    "time.t_end.x",
];

/// Byte spans of the numbers in `text` (a digit run with signs, dots, exponents and underscores).
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_digit() && (i == 0 || !(text[i - 1].is_ascii_alphanumeric() || text[i - 1] == b'_')) {
            let start = if i > 0 && text[i - 1] == b'-' { i - 1 } else { i };
            let mut j = i;
            while j < text.len() && (text[j].is_ascii_digit() || b".eE_+-".contains(&text[j])) {
                j += 1;
            }
            spans.push((start, j));
            i = j;
        } else {
            i += 1;
        }
    }
    spans
}

fn mutate(rng: &mut Rng, base: &str) -> String {
    let mut t: Vec<u8> = base.as_bytes().to_vec();
    for _ in 0..1 + rng.below(4) {
        let n = t.len().max(1);
        match rng.below(9) {
            0 => {
                // delete a few bytes
                let a = rng.below(n);
                let b = (a + 1 + rng.below(8)).min(t.len());
                t.drain(a.min(t.len())..b);
            }
            1 => {
                // duplicate a stretch (repeated keys, tables, values)
                let a = rng.below(n);
                let b = (a + 1 + rng.below(40)).min(t.len());
                let piece: Vec<u8> = t[a.min(t.len())..b].to_vec();
                let at = rng.below(t.len() + 1);
                t.splice(at..at, piece);
            }
            2 => {
                // replace one byte by a snippet
                let a = rng.below(n).min(t.len());
                let s = rng.pick(SNIPPETS).as_bytes();
                t.splice(a..(a + 1).min(t.len()), s.iter().copied());
            }
            3 => {
                // insert a snippet
                let a = rng.below(t.len() + 1);
                let s = rng.pick(SNIPPETS).as_bytes();
                t.splice(a..a, s.iter().copied());
            }
            4 => {
                // delete or duplicate a whole line
                let starts: Vec<usize> = std::iter::once(0)
                    .chain(t.iter().enumerate().filter(|(_, &c)| c == b'\n').map(|(i, _)| i + 1))
                    .collect();
                let k = rng.below(starts.len());
                let a = starts[k].min(t.len());
                let b = starts.get(k + 1).copied().unwrap_or(t.len()).min(t.len());
                if rng.below(2) == 0 {
                    t.drain(a..b);
                } else {
                    let line: Vec<u8> = t[a..b].to_vec();
                    t.splice(a..a, line);
                }
            }
            _ => {
                // replace a numeric value (four times as likely as each of the others)
                let spans = numbers(&t);
                if !spans.is_empty() {
                    let (a, b) = *rng.pick(&spans);
                    let v = rng.pick(VALUES).as_bytes();
                    t.splice(a..b, v.iter().copied());
                }
            }
        }
    }
    String::from_utf8_lossy(&t).into_owned()
}

#[derive(Default, Debug)]
struct Tally {
    parse_err: usize,
    invalid: usize,
    setup_err: usize,
    setup_ok: usize,
    skipped_large: usize,
    set_calls: usize,
}

/// Parse, validate and (when small) set up one scene text; errors must be single lines.
fn exercise(text: &str, rng_set: (usize, usize), tally: &mut Tally) -> Result<(), String> {
    use sphgpu::scene::Scene;
    let one_line = |stage: &str, e: anyhow::Error| -> Result<(), String> {
        let m = format!("{e:#}");
        if m.contains('\n') || m.is_empty() {
            return Err(format!("{stage} error is not one line: {m:?}"));
        }
        Ok(())
    };
    let scene = match Scene::from_toml(text, "fuzz.toml") {
        Ok(s) => s,
        Err(e) => {
            tally.parse_err += 1;
            return one_line("from_toml", e);
        }
    };
    // a random --set on whatever parsed
    let kv = format!("{}={}", SET_KEYS[rng_set.0 % SET_KEYS.len()], VALUES[rng_set.1 % VALUES.len()]);
    tally.set_calls += 1;
    if let Err(e) = scene.with_overrides(&[kv]) {
        one_line("with_overrides", e)?;
    }
    if let Err(e) = scene.validate() {
        tally.invalid += 1;
        return one_line("validate", e);
    }
    let lattice: f64 = scene.domain.size.iter().map(|s| (s / scene.spacing()).round()).product();
    if scene.particles.resolution > 64 || lattice > 64.0 * 64.0 * 64.0 {
        tally.skipped_large += 1;
        return Ok(());
    }
    match sphgpu::setup::particles(&scene) {
        Ok(set) => match sphgpu::setup::params(&scene, set.len()) {
            Ok(_) => tally.setup_ok += 1,
            Err(e) => {
                tally.setup_err += 1;
                one_line("setup::params", e)?;
            }
        },
        Err(e) => {
            tally.setup_err += 1;
            one_line("setup::particles", e)?;
        }
    }
    Ok(())
}

#[test]
fn mutated_scenes_never_panic() {
    // SPHGPU_FUZZ_N=1000000 for a long hunt; the default keeps the test well under a second
    let n_cases: usize = std::env::var("SPHGPU_FUZZ_N").ok().and_then(|s| s.parse().ok()).unwrap_or(6000);
    let seed: u64 =
        std::env::var("SPHGPU_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0x5eed_5a9e_0000_0001);
    let base = sphgpu::scene::DEFAULT_SCENE;
    let mut rng = Rng(seed | 1);
    let mut tally = Tally::default();
    let mut problems: Vec<String> = Vec::new();
    let t0 = std::time::Instant::now();
    for i in 0..n_cases {
        let text = mutate(&mut rng, base);
        let set = (rng.below(1 << 16), rng.below(1 << 16));
        let r = catch_unwind(AssertUnwindSafe(|| exercise(&text, set, &mut tally)));
        match r {
            Ok(Ok(())) => {}
            Ok(Err(m)) => problems.push(format!("case {i}: {m}\n--- scene text ---\n{text}")),
            Err(_) => problems.push(format!("case {i}: PANIC\n--- scene text ---\n{text}")),
        }
        if problems.len() >= 5 {
            break;
        }
    }
    eprintln!("{n_cases} mutated scenes in {:.2} s: {tally:?}", t0.elapsed().as_secs_f64());
    assert!(problems.is_empty(), "{} mutated scenes misbehaved:\n{}", problems.len(), problems.join("\n\n"));
    // the mutations reach every stage, so the test is not vacuous
    assert!(tally.parse_err > n_cases / 20, "{tally:?}");
    assert!(tally.invalid > n_cases / 20, "{tally:?}");
    assert!(tally.setup_ok > n_cases / 20, "{tally:?}");
}
