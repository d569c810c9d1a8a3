//! Happy paths of the command line: `sphgpu run` writes its files, the `--dt`/`--t-end` shortcuts
//! take effect, `info` and `--help` succeed. The runs use the default cavity at 16 x 16 = 256
//! particles for 0.02 s on the CPU backend (well under a second in release mode).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh, empty folder under the system temp dir, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("sphgpu-cli-test-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }
    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The sphgpu binary with `args`, run from the repository root.
fn command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sphgpu"));
    c.args(args).current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn sphgpu(args: &[&str]) -> Output {
    command(args).output().expect("sphgpu binary runs")
}

fn assert_ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `sphgpu validate cavity-re100 --backend cpu -q LEAD --set time.steady_tol=0 EXTRA --out OUT`:
/// the small cavity validations of the resume, error-history and --init-from tests (LEAD first,
/// since a record lists the overrides in the order given).
fn validate_re100(lead: &[&str], extra: &[&str], out: &Path) -> Output {
    let base = ["validate", "cavity-re100", "--backend", "cpu", "-q"];
    sphgpu(&[&base[..], lead, &["--set", "time.steady_tol=0"], extra, &["--out", out.to_str().unwrap()]].concat())
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&read(&dir.join("summary.json"))).expect("summary.json is JSON")
}

/// Data rows of diagnostics.csv, each parsed to numbers, without the last column (wall_s, the
/// wall clock, which differs between two runs of one scene); checks the header on the way and
/// that the wall clock starts at 0 and never runs back.
fn diagnostics(dir: &Path) -> Vec<Vec<f64>> {
    let text = read(&dir.join("diagnostics.csv"));
    let mut lines = text.lines();
    let header = lines.next().expect("diagnostics.csv has a header");
    assert_eq!(
        header,
        "t,dt,step,kinetic_energy,max_speed,max_density_dev,mean_density_dev,particles,wall_crossings,min_neighbours,max_neighbours,wall_s"
    );
    assert_eq!(header, sphgpu::output::csv::HEADER);
    let ncol = header.split(',').count();
    let mut rows: Vec<Vec<f64>> = lines
        .map(|l| {
            let row: Vec<f64> = l.split(',').map(|x| x.parse().unwrap_or_else(|_| panic!("`{x}` in `{l}`"))).collect();
            assert_eq!(row.len(), ncol, "row `{l}`");
            assert!(row.iter().all(|x| x.is_finite()), "non-finite value in `{l}`");
            row
        })
        .collect();
    let wall: Vec<f64> = rows.iter_mut().map(|r| r.pop().unwrap()).collect();
    assert_eq!(wall.first(), Some(&0.0), "wall_s starts at 0");
    assert!(wall.windows(2).all(|w| w[1] >= w[0]), "wall_s runs back: {wall:?}");
    rows
}

#[test]
fn run_writes_all_outputs() {
    let tmp = TempDir::new("run");
    let out = tmp.path().join("out");
    let o = sphgpu(&[
        "run",
        "--backend",
        "cpu",
        "-q",
        "--t-end",
        "0.02",
        "--set",
        "particles.resolution=16",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o, "sphgpu run");
    assert!(o.stderr.is_empty(), "-q prints nothing: {}", String::from_utf8_lossy(&o.stderr));

    let pvd = read(&out.join("particles.pvd"));
    assert!(pvd.contains("<VTKFile") && pvd.contains("frame_00000.vtu"), "{pvd}");

    let vtu = read(&out.join("frame_00000.vtu"));
    assert!(vtu.trim_start().starts_with("<?xml") || vtu.trim_start().starts_with("<VTKFile"), "not XML");
    assert!(vtu.contains("<VTKFile") && vtu.contains("UnstructuredGrid"), "not a VTU file");
    assert!(vtu.contains("NumberOfPoints=\"256\""), "frame_00000.vtu lacks NumberOfPoints=\"256\"");
    assert!(vtu.trim_end().ends_with("</VTKFile>"), "VTU not closed");

    let rows = diagnostics(&out);
    assert!(rows.len() > 1, "diagnostics.csv has {} data rows", rows.len());
    let last = rows.last().unwrap();
    assert!((last[0] - 0.02).abs() < 1e-9, "last row at t = {}", last[0]);
    assert!(last[2] > 0.0, "no steps in the last row");
    assert_eq!(last[7], 256.0, "particles column");
    assert!(last[3] > 0.0, "the lid puts kinetic energy in: {}", last[3]);

    let s = summary(&out);
    assert_eq!(s["particles"], 256, "{s}");
    assert!(s["steps"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(s["dim"], 2);
    assert_eq!(s["scene"], "cavity_re100");
    assert_eq!(s["backend"]["kind"], "cpu");
    assert!((s["t_end"].as_f64().unwrap() - 0.02).abs() < 1e-9, "{s}");
    // the wall-time split: stepping, checks, outputs; each non-negative, summing to the wall time
    let w = &s["wall_split"];
    let parts: Vec<f64> = ["advance_s", "checks_s", "outputs_s"].iter().map(|k| w[k].as_f64().unwrap()).collect();
    assert!(parts.iter().all(|&x| x >= 0.0) && parts[0] > 0.0, "{w}");
    let wall = s["wall_seconds"].as_f64().unwrap();
    assert!((parts.iter().sum::<f64>() - wall).abs() < 1e-9 * wall.max(1.0), "{w} vs {wall}");

    // no temporary files left behind by the atomic writes
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.ends_with(".part"), "left over: {name}");
    }
}

/// Without a terminal (stderr is a pipe here) a run prints plain progress lines: with
/// SPHGPU_PROGRESS_SECONDS = 0 one at every output time, the last at 100%.
#[test]
fn a_run_without_a_terminal_prints_progress_lines() {
    let o = command(&[
        "run",
        "--backend",
        "cpu",
        "--t-end",
        "0.02",
        "--set",
        "particles.resolution=16",
        "--set",
        "output.interval=0.005",
    ])
    .env("SPHGPU_PROGRESS_SECONDS", "0")
    .output()
    .expect("sphgpu binary runs");
    assert_ok(&o, "sphgpu run");
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("sphgpu: t = ")).collect();
    assert_eq!(lines.len(), 4, "one progress line per output (0.005 s to 0.02 s): {err}");
    assert!(lines[0].contains("t = 0.005000 of 0.020000 s (25.0%)"), "{}", lines[0]);
    assert!(lines[3].contains("(100.0%)") && lines[3].contains("eta 0:00:00"), "{}", lines[3]);
}

#[test]
fn dt_and_t_end_shortcuts_take_effect() {
    let tmp = TempDir::new("dt");
    let out = tmp.path().join("out");
    // the library entry, in process: the same path as the binary's main
    sphgpu::cli::main_with_args([
        "sphgpu",
        "run",
        "--backend",
        "cpu",
        "-q",
        "--dt",
        "1e-4",
        "--t-end",
        "0.01",
        "--set",
        "particles.resolution=16",
        "--out",
        out.to_str().unwrap(),
    ])
    .expect("sphgpu run via main_with_args");
    let s = summary(&out);
    assert!((s["t_end"].as_f64().unwrap() - 0.01).abs() < 1e-12, "t_end: {s}");
    // a fixed step of 1e-4 s to 0.01 s: 100 steps (a 101st if rounding leaves a sliver)
    let steps = s["steps"].as_u64().unwrap();
    assert!((100..=101).contains(&steps), "steps = {steps} for dt = 1e-4 s, t_end = 0.01 s");
    let rows = diagnostics(&out);
    // rows after the initial one report the last step: dt, or less where it was shortened to land on an output time
    assert!(rows[1..].iter().all(|r| r[1] > 0.0 && r[1] <= 1e-4 * (1.0 + 1e-6)), "dt column: {rows:?}");
}

#[test]
fn info_succeeds() {
    let o = sphgpu(&["info"]);
    assert_ok(&o, "sphgpu info");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.starts_with(&format!("sphgpu {}", env!("CARGO_PKG_VERSION"))), "{text}");
    assert!(text.contains("cpu backend:"), "{text}");
    assert!(text.contains("cuda backend:"), "{text}");
}

#[test]
fn help_and_version_succeed() {
    let o = sphgpu(&["--help"]);
    assert_ok(&o, "sphgpu --help");
    let text = String::from_utf8_lossy(&o.stdout);
    for word in ["run", "validate", "info"] {
        assert!(text.contains(word), "--help does not list `{word}`:\n{text}");
    }
    let o = sphgpu(&["run", "--help"]);
    assert_ok(&o, "sphgpu run --help");
    let text = String::from_utf8_lossy(&o.stdout);
    for flag in ["--backend", "--block-size", "--set", "--t-end", "--dt", "--out"] {
        assert!(text.contains(flag), "run --help does not list `{flag}`");
    }
    let o = sphgpu(&["--version"]);
    assert_ok(&o, "sphgpu --version");
    assert!(String::from_utf8_lossy(&o.stdout).contains(env!("CARGO_PKG_VERSION")));
}

/// `--fast-math` changes only the CUDA kernels: with the CPU backend the run says so and gives
/// the same result, bit for bit, as without it.
#[test]
fn fast_math_on_the_cpu_backend_is_a_note_and_changes_nothing() {
    let tmp = TempDir::new("fastmath");
    let run = |out: &Path, extra: &[&str]| {
        let mut a = vec!["run", "--backend", "cpu", "-q", "--t-end", "0.02", "--set", "particles.resolution=16"];
        a.extend_from_slice(extra);
        a.extend(["--out", out.to_str().unwrap()]);
        sphgpu(&a)
    };
    let (a, b) = (tmp.path().join("ieee"), tmp.path().join("fast"));
    let o = run(&a, &[]);
    assert_ok(&o, "sphgpu run");
    let o = run(&b, &["--fast-math"]);
    assert_ok(&o, "sphgpu run --fast-math");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("note: --fast-math changes the CUDA kernels only"), "{err}");
    assert_eq!(diagnostics(&a), diagnostics(&b), "the CPU backend must not change with --fast-math");
}

/// `validate cavity-* --checkpoint-every` then `--resume` with a later end time gives the
/// uninterrupted validation's errors and diagnostics bit for bit (CPU backend, 16 x 16 Re 100
/// cavity: both fail the 64^2 bound, so only the files are compared), and the averaging window
/// must lie after the checkpoint.
#[test]
fn validate_resume_repeats_the_uninterrupted_run() {
    let tmp = TempDir::new("validate-resume");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let with = |extra: &[&str], out: &Path| validate_re100(&["--set", "particles.resolution=16"], extra, out);
    with(&["--set", "time.t_end=3"], &a);
    with(&["--set", "time.t_end=1", "--checkpoint-every", "1"], &b);
    assert!(b.join("checkpoint.bin").exists(), "the first part leaves a checkpoint");
    let early = with(&["--resume", "--set", "time.t_end=2"], &b);
    let err = String::from_utf8_lossy(&early.stderr);
    assert!(
        err.contains("not before the averaging window of the last 1 s before the end time 2 s"),
        "a resume inside the averaging window is refused: {err}"
    );
    with(&["--resume", "--set", "time.t_end=3"], &b);
    let rec = |d: &Path| -> serde_json::Value { serde_json::from_str(&read(&d.join("validation.json"))).unwrap() };
    let (ra, rb) = (rec(&a), rec(&b));
    assert_eq!(ra["errors"], rb["errors"], "the resumed validation's errors are the uninterrupted one's");
    assert_eq!(ra["averaged_samples"], rb["averaged_samples"]);
    assert_eq!(rb["resumed_at"], serde_json::json!(1.0));
    // the record says what ran: the overrides of both calls (the checkpoint's, then this
    // call's) and the whole scene after them (the resumed run's scene is its checkpoint's, with
    // this call's end time)
    let sets: Vec<&str> = rb["overrides"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(
        sets,
        [
            "particles.resolution=16",
            "time.steady_tol=0",
            "time.t_end=1",
            "particles.resolution=16",
            "time.steady_tol=0",
            "time.t_end=3"
        ]
    );
    // and what the whole run cost, from t = 0: the uninterrupted run's steps, with this call's
    // share beside them
    assert_eq!(rb["steps"], ra["steps"], "a resumed record counts the steps from t = 0");
    assert!(ra.get("this_call").is_none(), "a run that did not resume has no this_call");
    let part = &rb["this_call"];
    let (n_all, n_part) = (rb["steps"].as_u64().unwrap(), part["steps"].as_u64().unwrap());
    assert!(n_part > 0 && n_part < n_all, "this call's steps {n_part} of {n_all}");
    let (w_all, w_part) = (rb["wall_seconds"].as_f64().unwrap(), part["wall_seconds"].as_f64().unwrap());
    assert!(w_part > 0.0 && w_all > w_part, "this call's wall time {w_part} s of {w_all} s");
    assert_eq!(rb["scene"]["particles"]["resolution"], serde_json::json!(16));
    assert_eq!(rb["scene"]["time"]["t_end"], serde_json::json!(3.0));
    assert_eq!(ra["scene"], rb["scene"], "the resumed run's scene is the uninterrupted one's");
    assert!(ra["errors"]["rms_u"].as_f64().unwrap() > 0.0);
    // every column but wall_s (the wall clock) bit for bit: the same printed digits parse to the same f64
    assert_eq!(diagnostics(&a), diagnostics(&b), "diagnostics bit for bit");
}

/// `validate --error-every`: the rows at each interval, the last one the final comparison's
/// errors to the printed digits (same window, same samples); a resume keeps the rows up to its
/// checkpoint, redoes the rest (the row whose window holds the restored state has one sample
/// fewer, since that state is not observed; the later rows are the uninterrupted run's); and the
/// intervals it cannot take are refused with the fix.
#[test]
fn validate_error_history_tracks_the_error_and_survives_a_resume() {
    let tmp = TempDir::new("error-history");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let with = |extra: &[&str], out: &Path| validate_re100(&["--set", "particles.resolution=16"], extra, out);
    let rows = |d: &Path| -> Vec<Vec<f64>> {
        let text = read(&d.join("error_history.csv"));
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("t,step,rms_u,max_u,rms_v,max_v,samples,kinetic_energy"));
        lines.map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect()).collect()
    };
    let o = with(&["--set", "time.t_end=4", "--error-every", "1"], &a);
    assert!(String::from_utf8_lossy(&o.stdout).contains("error history: 4 rows, every 1 s"), "{o:?}");
    let ra = rows(&a);
    assert_eq!(ra.iter().map(|r| r[0]).collect::<Vec<_>>(), [1.0, 2.0, 3.0, 4.0]);
    assert!(ra.iter().all(|r| r[6] == 11.0), "11 outputs in each 1 s window: {ra:?}");
    // the error falls while the flow spins up, and the kinetic energy grows
    assert!(ra.windows(2).all(|w| w[1][2] < w[0][2] && w[1][4] < w[0][4] && w[1][7] > w[0][7]), "{ra:?}");
    let rec: serde_json::Value = serde_json::from_str(&read(&a.join("validation.json"))).unwrap();
    let last = &ra[3];
    for (k, col) in [("rms_u", 2), ("max_u", 3), ("rms_v", 4), ("max_v", 5)] {
        let e = rec["errors"][k].as_f64().unwrap();
        assert!((last[col] - e).abs() <= 1e-6 * e, "{k}: last row {} against the final comparison's {e}", last[col]);
    }
    assert_eq!(rec["error_history"]["rows"], serde_json::json!(4));
    assert!(a.join("error_history.png").exists());
    // how steady the compared flow was: the energy's change over the last half of this short
    // run (t = 2 to 4), the history's own energy column
    let ke = &rec["kinetic_energy"];
    let f = |k: &str| ke[k].as_f64().unwrap_or_else(|| panic!("kinetic_energy.{k} in {ke}"));
    assert!((f("final_value") - last[7]).abs() <= 1e-9 * last[7], "{ke}");
    assert_eq!(f("over_s"), 2.0, "{ke}");
    let rel = last[7] / ra[1][7] - 1.0;
    assert!(rel > 0.0 && (f("relative_change") - rel).abs() <= 1e-6 * rel, "{ke} against {rel}");
    assert!((f("rate_per_s") - rel / 2.0).abs() <= 1e-6 * rel, "{ke}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("over the last 2.0 s"), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("not steady"), "{o:?}");
    // a resume at t = 2 keeps the rows to 2 (the first call's, written before it stopped)
    with(&["--set", "time.t_end=2", "--error-every", "1", "--checkpoint-every", "1"], &b);
    assert_eq!(rows(&b), ra[..2].to_vec(), "the first call's rows are the uninterrupted run's");
    with(&["--resume", "--set", "time.t_end=4", "--error-every", "1"], &b);
    let rb = rows(&b);
    assert_eq!(rb.len(), 4);
    assert_eq!(rb[..2], ra[..2], "the rows before the checkpoint are kept");
    assert_eq!(rb[2][6], 10.0, "the window after the checkpoint misses the restored state");
    assert_eq!(rb[3], ra[3], "a window wholly after the checkpoint is the uninterrupted run's");
    // the resumed record's energy trend reaches back into the first call's diagnostics (read
    // back from diagnostics.csv, which keeps 10 significant digits)
    let recb: serde_json::Value = serde_json::from_str(&read(&b.join("validation.json"))).unwrap();
    for k in ["final_value", "over_s", "relative_change", "rate_per_s", "window_s", "window_rate_per_s"] {
        let (x, y) = (recb["kinetic_energy"][k].as_f64().unwrap(), rec["kinetic_energy"][k].as_f64().unwrap());
        assert!((x - y).abs() <= 1e-8 * y.abs(), "kinetic_energy.{k}: resumed {x} against uninterrupted {y}");
    }
    // intervals it cannot take
    for (every, msg) in [("0.5", "at least the averaging window"), ("1.05", "not a whole number of output intervals")] {
        let o = with(&["--set", "time.t_end=2", "--error-every", every], &tmp.path().join("c"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(msg), "--error-every {every}: {err}");
    }
    let o = sphgpu(&["validate", "poiseuille", "--error-every", "1"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--error-every applies to the cavity cases"));
}

/// `sphgpu validate cavity-re100 --backend cpu -q` with `args` into a fresh folder: the folder,
/// the output, and the lines of its ladder.csv.
fn cavity_ladder(tag: &str, args: &[&str]) -> (TempDir, Output, Vec<String>) {
    let dir = TempDir::new(tag);
    let out = dir.path().to_str().unwrap().to_string();
    let mut all = vec!["validate", "cavity-re100", "--backend", "cpu", "-q", "--out", &out];
    all.extend_from_slice(args);
    let o = sphgpu(&all);
    let csv = read(&dir.path().join("ladder.csv"));
    (dir, o, csv.lines().map(String::from).collect())
}

/// A cavity ladder whose fine rung the watchdog stops (sound speed 1.2 m/s for a lid of 1 m/s:
/// the density deviates 23% at 24 across after 7 steps, while 16 across runs its 0.15 s) keeps
/// the coarse rung's errors, writes the stopped rung as a row with its reason, and exits
/// non-zero naming it.
#[test]
fn ladder_records_a_rung_the_watchdog_stopped_and_goes_on() {
    let (dir, o, rows) = cavity_ladder(
        "ladder-stop",
        &["--ladder", "24,16", "--set", "eos.sound_speed=1.2", "--set", "time.t_end=0.15"],
    );
    assert!(!o.status.success(), "a stopped rung must fail the ladder");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("1 of 2 rungs stopped before their end (24 across on cpu)"), "stderr: {err}");
    assert_eq!(rows[0], "resolution,rms_u,rms_v,wall_s,steps,configuration,stopped");
    assert_eq!(rows.len(), 3, "{rows:?}");
    // the stopped rung ran first: the ladder went on to the next
    assert!(
        rows[1].starts_with("24,NaN,NaN,")
            && rows[1].ends_with(",cpu,\"stopped at t = 0.100 s after 7 steps: density deviation\""),
        "{}",
        rows[1]
    );
    let f: Vec<&str> = rows[2].split(',').collect();
    assert_eq!(f[0], "16");
    let (u, v): (f64, f64) = (f[1].parse().unwrap(), f[2].parse().unwrap());
    assert!(u > 0.0 && u < 1.0 && v > 0.0 && v < 1.0, "RMS errors of the 16 rung: {u} {v}");
    assert!(rows[2].ends_with(",cpu,\"\""), "{}", rows[2]);
    assert!(dir.path().join("ladder_error_vs_time.png").exists());
}

/// `--variant LABEL:KEY=VALUE[;...]` runs every rung once per variant with its overrides: here
/// the scene as given, and one with the sound speed of the test above, which the watchdog stops
/// at 16 across (density deviation at t = 0.2 s) while the plain variant runs its 0.25 s.
#[test]
fn ladder_variants_apply_their_overrides() {
    let (dir, o, rows) = cavity_ladder(
        "ladder-variant",
        &[
            "--ladder",
            "16",
            "--set",
            "time.t_end=0.25",
            "--variant",
            "plain:",
            "--variant",
            "soft:eos.sound_speed=1.2;eos.gamma=7",
        ],
    );
    assert!(!o.status.success(), "the soft variant's stop must fail the ladder");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("1 of 2 rungs stopped before their end (16 across on cpu soft)"), "stderr: {err}");
    assert_eq!(rows.len(), 3, "{rows:?}");
    assert!(rows[1].starts_with("16,") && rows[1].ends_with(",cpu plain,\"\""), "{}", rows[1]);
    assert!(rows[2].ends_with(",cpu soft,\"stopped at t = 0.200 s after 10 steps: density deviation\""), "{}", rows[2]);
    // each rung's record names its overrides: the ladder's, the variant's, then the resolution
    let rec = |d: &str| -> serde_json::Value {
        serde_json::from_str(&read(&dir.path().join(d).join("validation.json"))).unwrap()
    };
    let plain = rec("n16_cpu_plain");
    assert_eq!(plain["overrides"], serde_json::json!(["time.t_end=0.25", "particles.resolution=16"]));
    assert_eq!(plain["scene"]["particles"]["resolution"], serde_json::json!(16));
    assert_ne!(plain["scene"]["eos"]["sound_speed"], serde_json::json!(1.2));
}

/// One named variant alone keeps its name in the rung folder (nN_BACKEND_LABEL), so the rungs of
/// a variant run in separate calls sit where the records script looks for them.
#[test]
fn a_single_variant_names_its_rung_folder() {
    let (dir, o, rows) = cavity_ladder(
        "ladder-one-variant",
        &["--ladder", "16", "--set", "time.t_end=0.05", "--variant", "g7:eos.gamma=7"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert!(rows[1].contains(",cpu g7"), "the ladder's row names the variant: {}", rows[1]);
    let rec: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("n16_cpu_g7").join("validation.json"))).unwrap();
    assert_eq!(rec["scene"]["eos"]["gamma"], serde_json::json!(7.0));
    assert!(!dir.path().join("n16").exists());
}

/// `validate droplet --refit`: the recorded 100-across history of the better-conditioned drop
/// (docs/results), refitted through the command line with that case's overrides, gives the
/// periods of the scipy refit (docs/results/droplet-conditioning-interface-refit-cpu.csv: -6.63%
/// with a constant offset, -1.14% with a relaxing one, from 0.25 T_Lamb, against the nominal
/// radius) in droplet_refit.csv, moved to the drop as built: at 100 across it has 1.00521 R and
/// a viscous period 0.78% longer, so (1 - 0.0663) / 1.0078 - 1 = -7.35% and -1.90%.
#[test]
fn droplet_refit_of_a_recorded_history() {
    let tmp = TempDir::new("refit");
    let out = tmp.path().display().to_string();
    let o = sphgpu(&[
        "validate",
        "droplet",
        "--refit",
        "docs/results/droplet-conditioning-interface-history-100-cpu.csv",
        "--resolution",
        "100",
        "--set",
        "initial_velocity.amplitude=1.92022737",
        "--set",
        "phase.1.viscosity=0.02538762",
        "--set",
        "phase.0.viscosity=0.0002538762",
        "--out",
        &out,
    ]);
    assert_ok(&o, "validate droplet --refit");
    let text = read(&tmp.path().join("droplet_refit.csv"));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("run,model,err_025,err_05,err_075,err_1,spread,decay_rate,relax_rate,rms"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    assert_eq!(rows.len(), 2, "{text}");
    for (row, model, want) in [(&rows[0], "const", -0.07353), (&rows[1], "relax", -0.01905)] {
        assert_eq!(row[0], "droplet-conditioning-interface-history-100-cpu");
        assert_eq!(row[1], model);
        let err: f64 = row[2].parse().unwrap();
        assert!((err - want).abs() < 5e-4, "{model}: {err} vs {want}");
    }
    let png = tmp.path().join("droplet_refit_droplet-conditioning-interface-history-100-cpu.png");
    assert!(std::fs::metadata(&png).map(|m| m.len() > 10_000).unwrap_or(false), "no chart {}", png.display());
    // the verdict's fit, the linear drop of the same start: the record of
    // scripts/droplet_linear_records.sh (docs/results/droplet-linear-clock-conditioned.csv,
    // row interface-100-cpu: -2.03% from t = 0, spread 0.64%, m 1.48, against the nominal radius;
    // -2.81%, spread 0.65%, m 1.48 against the drop as built)
    let text = read(&tmp.path().join("droplet_refit_linear.csv"));
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("run,err_0,err_025,err_05,spread,time_scale,viscosity_factor,amplitude,offset,rms,decay,history_error")
    );
    let row: Vec<f64> = lines.next().unwrap().split(',').skip(1).map(|x| x.parse().unwrap()).collect();
    assert!((row[0] + 0.02810).abs() < 5e-4, "period error {}", row[0]);
    assert!((row[3] - 0.00650).abs() < 5e-4, "spread {}", row[3]);
    assert!((row[5] - 1.479).abs() < 0.01, "viscosity factor {}", row[5]);
}

/// A droplet validation whose scene has no eq. 18 start has no linear history to be judged
/// against: it is refused before it runs, with the key to fix.
#[test]
fn a_droplet_validation_without_the_eq18_start_is_refused() {
    let tmp = TempDir::new("droplet-rest");
    let out = tmp.path().display().to_string();
    let o = sphgpu(&[
        "validate",
        "droplet",
        "--backend",
        "cpu",
        "--set",
        "initial_velocity.kind=\"rest\"",
        "--resolution",
        "16",
        "--sigma",
        "1",
        "--out",
        &out,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a drop at rest was validated");
    assert!(err.contains("no eq. 18 start") && err.contains("initial_velocity.kind"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// A droplet validation stopped by Ctrl-C (SIGINT) keeps the deformation history it had measured,
/// in the format `--refit` reads, says where it is and exits with 130.
#[cfg(unix)]
#[test]
fn an_interrupted_droplet_validation_keeps_its_history() {
    let tmp = TempDir::new("droplet-int");
    let hist = tmp.path().join("droplet_history_sigma1.csv");
    let mut child = command(&[
        "validate",
        "droplet",
        "--backend",
        "cpu",
        "-q",
        "--resolution",
        "16",
        "--periods",
        "2.5",
        "--sigma",
        "1",
    ])
    .arg("--out")
    .arg(tmp.path())
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .expect("sphgpu binary runs");
    let rows = |p: &Path| std::fs::read_to_string(p).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0);
    let t0 = std::time::Instant::now();
    while rows(&hist) < 10 {
        assert!(child.try_wait().unwrap().is_none(), "the validation ended before 10 samples");
        assert!(t0.elapsed().as_secs() < 300, "no 10 history samples in 300 s");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().expect("kill runs");
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "exit code; stderr: {err}");
    assert!(err.contains("the deformation history up to here is in") && err.contains("--refit"), "{err}");
    assert!(err.contains("interrupted at t = "), "{err}");
    let text = read(&hist);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,t_over_T_lamb,deformation"));
    let data: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert!(data.len() >= 10, "{} rows", data.len());
    assert!(data.windows(2).all(|w| w[1][0] > w[0][0]), "times rise");
    // t / T_Lamb: one T_Lamb for every row, samples 0.02 T_Lamb apart
    let t_lamb = data[1][0] / data[1][1];
    assert!(data[1..].iter().all(|r| (r[0] / r[1] - t_lamb).abs() < 1e-6 * t_lamb), "T_Lamb column");
    assert!((data[1][1] - 0.02).abs() < 1e-6, "first sample at {} T_Lamb", data[1][1]);
}

/// `validate cavity-* --init-from DIR` (grid sequencing): a 24 x 24 validation started from a
/// 16 x 16 one's checkpoint at t = 2 s goes on from that time and step, keeps the coarse run's
/// diagnostics and error-history rows before it, and starts from the coarse flow: its first
/// output (0.1 s on) holds within 5% of the coarse run's last kinetic energy (measured +2.7%),
/// where the same lattice started from rest holds 16% of it. A source whose other settings
/// differ is refused with the key named, and so is the source's own folder as --out.
#[test]
fn validate_init_from_continues_a_coarser_run_on_a_finer_lattice() {
    let tmp = TempDir::new("validate-init-from");
    let (coarse, fine) = (tmp.path().join("coarse"), tmp.path().join("fine"));
    let with = |extra: &[&str], out: &Path| validate_re100(&[], extra, out);
    let fine_sets =
        ["--set", "particles.resolution=24", "--set", "time.t_end=4", "--error-every", "1", "--checkpoint-every", "1"];
    with(
        &["--set", "particles.resolution=16", "--set", "time.t_end=2", "--checkpoint-every", "1", "--error-every", "1"],
        &coarse,
    );
    assert!(coarse.join("checkpoint.bin").exists(), "the coarse run leaves a checkpoint");
    let o = with(&[&fine_sets[..], &["--init-from", coarse.to_str().unwrap()]].concat(), &fine);
    assert!(fine.join("validation.json").exists(), "{o:?}");
    let rec: serde_json::Value = serde_json::from_str(&read(&fine.join("validation.json"))).unwrap();
    let from = &rec["initialised_from"];
    assert_eq!(
        (from["resolution"].as_u64(), from["particles"].as_u64(), from["t"].as_f64()),
        (Some(16), Some(256), Some(2.0)),
        "{from}"
    );
    assert_eq!(rec["resumed_at"], serde_json::json!(2.0));
    assert_eq!(rec["particles"], serde_json::json!(576));
    let table = |d: &Path| -> Vec<Vec<f64>> {
        read(&d.join("diagnostics.csv"))
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.trim().parse::<f64>().unwrap()).collect())
            .collect()
    };
    let (dc, df) = (table(&coarse), table(&fine));
    let head: Vec<String> =
        read(&fine.join("diagnostics.csv")).lines().next().unwrap().split(',').map(str::to_string).collect();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap_or_else(|| panic!("{name} in {head:?}"));
    let (t, e, n, step) = (col("t"), col("kinetic_energy"), col("particles"), col("step"));
    // the rows to t = 2 are the coarse run's (wall clock aside); then the finer lattice
    assert_eq!(df.len(), 41, "outputs 0, 0.1, ..., 4 s");
    for (a, b) in dc.iter().zip(&df[..21]) {
        assert_eq!((a[t], a[e], a[n], a[step]), (b[t], b[e], b[n], b[step]));
    }
    assert!(df[21..].iter().all(|r| r[n] == 576.0 && r[step] > dc[20][step]));
    let ratio = df[21][e] / dc[20][e];
    assert!((ratio - 1.0).abs() < 0.05, "energy 0.1 s after the switch: {ratio} of the coarse run's last");
    let hist = read(&fine.join("error_history.csv"));
    let coarse_hist = read(&coarse.join("error_history.csv"));
    assert_eq!(hist.lines().count(), 5, "{hist}");
    assert_eq!(hist.lines().take(3).collect::<Vec<_>>(), coarse_hist.lines().take(3).collect::<Vec<_>>());
    // a resumed call's record still says where the run began (it said nothing before session 28)
    let o = validate_re100(&["--resume"], &["--set", "time.t_end=5.2"], &fine);
    let rec: serde_json::Value = serde_json::from_str(&read(&fine.join("validation.json"))).unwrap();
    assert_eq!(rec["t_end"], serde_json::json!(5.2), "{o:?}");
    assert_eq!(rec["resumed_at"], serde_json::json!(4.0));
    assert_eq!(rec["initialised_from"], *from, "the resumed record's initialised_from");
    // the same lattice from rest, 0.1 s in: almost no energy yet
    let rest = tmp.path().join("rest");
    with(&["--set", "particles.resolution=24", "--set", "time.t_end=0.1"], &rest);
    let dr = table(&rest);
    assert!(dr[1][e] < 0.25 * dc[20][e], "from rest: {} against {}", dr[1][e], dc[20][e]);
    // refused: other settings than the resolution and end time, and the source's own folder
    let other = tmp.path().join("other");
    let o = with(
        &[&fine_sets[..], &["--set", "particles.shifting=6", "--init-from", coarse.to_str().unwrap()]].concat(),
        &other,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("particles.shifting: 0.0 there, 6.0 here"), "{err}");
    let o = with(&[&fine_sets[..], &["--init-from", coarse.to_str().unwrap()]].concat(), &coarse);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("give the new run its own --out"), "{err}");
    let o = with(&[&fine_sets[..], &["--init-from", coarse.to_str().unwrap()]].concat(), &fine);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("already holds a run's checkpoint"), "{err}");
}

/// A resumed validation keeps the --checkpoint-every and --error-every it was started with
/// (they are in its checkpoint), unless given anew: before, a bare `--resume` (the command the
/// interrupt message names) went on without either, silently ending the error history.
#[test]
fn a_resumed_validation_keeps_its_checkpoint_and_error_intervals() {
    let tmp = TempDir::new("resume-keeps-intervals");
    let d = tmp.path().join("v");
    let base = ["validate", "cavity-re100", "--backend", "cpu", "--set", "time.steady_tol=0"];
    let out = ["--out", d.to_str().unwrap()];
    // 16^2 is far from Re 100's bound: the validation runs to its end and exits 1
    let call = |extra: &[&str]| -> Output {
        let o = sphgpu(&[&base[..], extra, &out[..]].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.code() == Some(1) && err.contains("RMS error above the bound"), "{extra:?}: {o:?}");
        o
    };
    call(&[
        "-q",
        "--set",
        "particles.resolution=16",
        "--set",
        "time.t_end=2",
        "--checkpoint-every",
        "1",
        "--error-every",
        "1",
    ]);
    let o = call(&["--resume", "--set", "time.t_end=4"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("resuming with --checkpoint-every 1 --error-every 1"), "stderr: {err}");
    let rows = |f: &str| -> Vec<f64> {
        read(&d.join(f)).lines().skip(1).map(|l| l.split(',').next().unwrap().parse::<f64>().unwrap()).collect()
    };
    assert_eq!(rows("error_history.csv"), [1.0, 2.0, 3.0, 4.0]);
    let (c, m) = sphgpu::output::checkpoint::read(&d.join("checkpoint.bin")).unwrap();
    // a run that checkpoints writes one at its end too; without the kept interval it would
    // have written none, and the checkpoint would still be the one at t = 2
    assert!((c.t - 4.0).abs() < 1e-9, "the checkpoint interval kept: last checkpoint at t = {}", c.t);
    assert_eq!((m.checkpoint_every, m.error_every), (1.0, 1.0));
    // given anew, 0 turns the error history off: no rows after t = 4
    call(&["-q", "--resume", "--set", "time.t_end=5.5", "--error-every", "0"]);
    assert_eq!(rows("error_history.csv"), [1.0, 2.0, 3.0, 4.0]);
    let (c, m) = sphgpu::output::checkpoint::read(&d.join("checkpoint.bin")).unwrap();
    assert!((c.t - 5.5).abs() < 1e-9, "checkpoint at t = {}", c.t);
    assert_eq!((m.checkpoint_every, m.error_every), (1.0, 0.0));
}
