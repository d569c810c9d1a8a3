//! Checkpoint/restart: a resumed CPU run is bit-identical to an uninterrupted one; the CLI
//! resumes a run folder; Ctrl-C writes a checkpoint and exits with 130.

mod common;

use sphgpu::backend::BackendChoice;
use sphgpu::scene::Scene;
use sphgpu::solver::{self, RunOptions};
use std::path::PathBuf;
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sphgpu-ck-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn scene(t_end: f64, extra: &[&str]) -> Scene {
    let mut sets: Vec<String> =
        vec!["particles.resolution=24".into(), format!("time.t_end={t_end}"), "output.vtk=false".into()];
    sets.extend(extra.iter().map(|s| s.to_string()));
    Scene::default_cavity().with_overrides(&sets).unwrap()
}

/// A CPU `run` to t = 100 s at `resolution` across in `dir`, sent `sigints` SIGINTs `gap_ms`
/// apart 1.5 s after its start: it must exit with 130, say where its checkpoint went and leave
/// one past t = 0.
fn interrupted_run_leaves_a_checkpoint(dir: &std::path::Path, resolution: u32, sigints: usize, gap_ms: u64) {
    let child = Command::new(common::sphgpu_exe().as_str())
        .args(["run", "--t-end", "100", "--out", dir.to_str().unwrap()])
        .args(["--backend", "cpu", "-q", "--set", &format!("particles.resolution={resolution}")])
        .args(["--set", "output.vtk=false"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = child.id().to_string();
    for _ in 0..sigints {
        let _ = Command::new("kill").args(["-INT", &pid]).status();
        std::thread::sleep(std::time::Duration::from_millis(gap_ms));
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "stderr: {err}");
    assert!(err.contains("checkpoint written to"), "stderr: {err}");
    let (c, _) = sphgpu::output::checkpoint::read(&dir.join("checkpoint.bin")).unwrap();
    assert!(c.t > 0.0 && c.step > 0);
}

fn resumed_equals_uninterrupted(choice: BackendChoice, extra: &[&str], exact: bool) {
    let Some(b) = common::backend(choice) else { return };
    let opts = |dir: Option<PathBuf>| RunOptions { out_dir: dir, backend: b, quiet: true, ..Default::default() };
    let full = solver::run(&scene(0.4, extra), &opts(None)).unwrap().last.by_id();
    let tag: String = extra.concat().chars().filter(|c| c.is_ascii_alphanumeric()).collect();
    let dir = tmp(&format!("{choice:?}-{tag}"));
    let first = RunOptions { checkpoint_every: 0.2, overrides: vec!["a=1".into()], ..opts(Some(dir.clone())) };
    let r1 = solver::run(&scene(0.2, extra), &first).unwrap();
    let ck = sphgpu::output::checkpoint::read(&dir.join("checkpoint.bin")).unwrap();
    assert!((ck.0.t - 0.2).abs() < 1e-12 && ck.1.output_index == 2, "checkpoint at t = {}", ck.0.t);
    // the checkpoint carries the run's overrides and its wall time so far
    assert_eq!(ck.1.overrides, ["a=1"]);
    assert!(ck.1.wall_s > 0.0 && ck.1.wall_s <= r1.summary.wall_seconds, "checkpoint wall_s {}", ck.1.wall_s);
    let wall_before = ck.1.wall_s;
    let sc =
        Scene::from_toml(&ck.1.scene_toml, "checkpoint").unwrap().with_overrides(&["time.t_end=0.4".into()]).unwrap();
    let second = RunOptions { resume: Some(ck), ..opts(Some(dir.clone())) };
    let res = solver::run(&sc, &second).unwrap();
    // the summary counts the whole run from t = 0 beside this call's part
    let s = &res.summary;
    assert_eq!(s.total_steps, r1.summary.steps + s.steps, "total steps");
    assert!((s.total_wall_seconds - (wall_before + s.wall_seconds)).abs() < 1e-9, "total wall");
    let part = res.last.by_id();
    assert_eq!(part.step, full.step, "steps");
    assert_eq!(part.time, full.time);
    if exact {
        assert!(part.pos == full.pos && part.vel == full.vel && part.rho == full.rho, "resumed run differs");
    } else {
        let d: f32 = part.vel.iter().zip(&full.vel).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(d < 1e-5, "resumed GPU run: max velocity difference {d}");
    }
    // the diagnostics table continues across the restart: one row per output time
    let csv = std::fs::read_to_string(dir.join("diagnostics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 5, "{csv}");
    let _ = std::fs::remove_dir_all(dir);
}

/// A backend restored from a checkpoint reports that state before its first step: the same
/// neighbour counts, density deviation and energy as the backend that wrote it. This is the row
/// a run resumed between two outputs writes at its checkpoint time; it had no neighbour counts
/// and the initial lattice's density (session 28, a 512^2 GPU resume). Also from a checkpoint
/// whose particles are not in cell order (reversed), which the restore sorts.
fn restored_backend_reports_the_checkpointed_state(opts: sphgpu::backend::BackendOptions, extra: &[&str]) {
    let sc = scene(1.0, extra);
    let mut be = solver::build(&sc, &opts).unwrap();
    assert_eq!(be.advance(f64::INFINITY, 300).unwrap(), 300);
    let want = be.diagnostics().unwrap();
    let ck = be.checkpoint().unwrap();
    if sc.position_carry() {
        assert!(ck.carry.iter().any(|&e| e != 0.0), "the test needs nonzero position remainders");
    }
    assert!(want.max_density_dev > 1e-4, "the test needs a density off the lattice's: {}", want.max_density_dev);
    let d = ck.dim;
    let rev = |v: &[f32], w: usize| -> Vec<f32> { v.chunks_exact(w).rev().flatten().copied().collect() };
    let reversed = sphgpu::backend::Checkpoint {
        id: ck.id.iter().rev().copied().collect(),
        pos: rev(&ck.pos, d),
        vel: rev(&ck.vel, d),
        acc: rev(&ck.acc, d),
        phase: ck.phase.iter().rev().copied().collect(),
        shift: rev(&ck.shift, d),
        sigma: rev(&ck.sigma, 1),
        dsig: rev(&ck.dsig, 1),
        carry: rev(&ck.carry, d),
        ..ck.clone()
    };
    for (label, c) in [("as written", &ck), ("reversed", &reversed)] {
        let mut fresh = solver::build(&sc, &opts).unwrap();
        fresh.restore(c).unwrap();
        let got = fresh.diagnostics().unwrap();
        let what = format!("{:?} {extra:?}, checkpoint {label}", opts.choice);
        assert_eq!((got.t, got.step, got.particles), (want.t, want.step, want.particles), "{what}");
        assert_eq!(got.neighbours_min.count, want.neighbours_min.count, "{what}: fewest neighbours");
        assert_eq!(got.neighbours_max.count, want.neighbours_max.count, "{what}: most neighbours");
        // the density summed in another order (reversed, or on the GPU) differs in the last
        // bits of an f32 (|rho/rho0 - 1| is O(1e-2) here); the stale value was 1.2e-7
        let dev = |a: f64, b: f64| (a - b).abs() <= 1e-6;
        assert!(dev(got.max_density_dev, want.max_density_dev), "{what}: {got:?} vs {want:?}");
        assert!(dev(got.mean_density_dev, want.mean_density_dev), "{what}: {got:?} vs {want:?}");
        let e = (got.kinetic_energy - want.kinetic_energy).abs() / want.kinetic_energy;
        assert!(e < 1e-9, "{what}: kinetic energy off by {e:.1e} relative");
        // every particle keeps its own state through the reordering (matched by id)
        let back = fresh.checkpoint().unwrap();
        let mut at = vec![0usize; ck.id.len()];
        for (i, &id) in ck.id.iter().enumerate() {
            at[id as usize] = i;
        }
        for (j, &id) in back.id.iter().enumerate() {
            let i = at[id as usize];
            let same = |v: &[f32], w: &[f32], k: usize| v.is_empty() || v[i * k..(i + 1) * k] == w[j * k..(j + 1) * k];
            assert!(same(&ck.pos, &back.pos, d) && same(&ck.vel, &back.vel, d), "{what}: particle {id}");
            assert!(same(&ck.acc, &back.acc, d) && same(&ck.shift, &back.shift, d), "{what}: particle {id}");
            assert!(same(&ck.sigma, &back.sigma, 1) && same(&ck.dsig, &back.dsig, 1), "{what}: particle {id}");
            assert!(same(&ck.carry, &back.carry, d), "{what}: particle {id}'s position remainder");
            assert!(ck.phase.is_empty() || ck.phase[i] == back.phase[j], "{what}: particle {id}'s phase");
        }
        // the density a snapshot reports (the VTK frames', the summation's rho) is the state's too
        let (rho0, rho1) = (be.snapshot().unwrap().by_id().rho, fresh.snapshot().unwrap().by_id().rho);
        let worst = rho0.iter().zip(&rho1).map(|(a, b)| (a - b).abs() / a).fold(0.0f32, f32::max);
        assert!(worst < 1e-6, "{what}: snapshot density off by {worst:.1e} relative");
        if opts.choice == BackendChoice::Cpu && label == "as written" {
            assert_eq!((got.max_density_dev, got.mean_density_dev), (want.max_density_dev, want.mean_density_dev));
        }
    }
}

per_backend!(restored_backend_reports_the_checkpointed_state_summation, |o| {
    restored_backend_reports_the_checkpointed_state(o, &[])
});
per_backend!(restored_backend_reports_the_checkpointed_state_continuity_shifting, |o| {
    restored_backend_reports_the_checkpointed_state(o, &["density=\"continuity\"", "particles.shifting=6"])
});

#[test]
fn resumed_cpu_run_is_bit_identical() {
    resumed_equals_uninterrupted(BackendChoice::Cpu, &[], true);
}

#[test]
fn resumed_cpu_run_with_shifting_is_bit_identical() {
    resumed_equals_uninterrupted(BackendChoice::Cpu, &["particles.shifting=2"], true);
}

#[test]
fn resumed_cpu_run_with_the_continuity_density_is_bit_identical() {
    resumed_equals_uninterrupted(BackendChoice::Cpu, &["density=\"continuity\""], true);
}

/// The continuity density with shifting: the shift the last drift applied is not state (the
/// sort carries it from the checkpointed shift each step), so a resumed run is still exact.
#[test]
fn resumed_cpu_run_with_the_continuity_density_and_shifting_is_bit_identical() {
    resumed_equals_uninterrupted(BackendChoice::Cpu, &["density=\"continuity\"", "particles.shifting=6"], true);
}

/// The compensated drift's position remainders are state: the checkpoint carries them.
#[test]
fn resumed_cpu_run_with_the_position_carry_is_bit_identical() {
    resumed_equals_uninterrupted(BackendChoice::Cpu, &["particles.position_carry=\"on\""], true);
}

#[test]
fn resumed_gpu_run_with_the_position_carry_matches_within_float_tolerance() {
    resumed_equals_uninterrupted(BackendChoice::Cuda, &["particles.position_carry=\"on\""], false);
}

per_backend!(restored_backend_reports_the_checkpointed_state_position_carry, |o| {
    restored_backend_reports_the_checkpointed_state(o, &["particles.position_carry=\"on\"", "particles.shifting=2"])
});

#[test]
fn resumed_gpu_run_with_the_continuity_density_and_shifting_matches_within_float_tolerance() {
    resumed_equals_uninterrupted(BackendChoice::Cuda, &["density=\"continuity\"", "particles.shifting=6"], false);
}

#[test]
fn resumed_gpu_run_with_the_continuity_density_matches_within_float_tolerance() {
    resumed_equals_uninterrupted(BackendChoice::Cuda, &["density=\"continuity\""], false);
}

#[test]
fn resumed_gpu_run_matches_within_float_tolerance() {
    resumed_equals_uninterrupted(BackendChoice::Cuda, &[], false);
}

#[test]
fn cli_resume_and_ctrl_c() {
    let exe = common::sphgpu_exe();
    let exe = exe.as_str();
    let dir = tmp("cli");
    let d = dir.to_str().unwrap();
    let common = ["--backend", "cpu", "-q", "--set", "particles.resolution=24", "--set", "output.vtk=false"];
    let st = Command::new(exe)
        .args(["run", "--t-end", "0.2", "--checkpoint-every", "0.1", "--out", d])
        .args(common)
        .status()
        .unwrap();
    assert!(st.success());
    let st = Command::new(exe).args(["run", "--resume", d, "--t-end", "0.3"]).args(common).status().unwrap();
    assert!(st.success());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!((summary["t_end"].as_f64().unwrap() - 0.3).abs() < 1e-9, "{summary}");
    // the resumed run kept --checkpoint-every 0.1: its checkpoint is at its end, not at 0.2
    let (c, m) = sphgpu::output::checkpoint::read(&dir.join("checkpoint.bin")).unwrap();
    assert!(
        (c.t - 0.3).abs() < 1e-9 && m.checkpoint_every == 0.1,
        "checkpoint at t = {}, every {}",
        c.t,
        m.checkpoint_every
    );
    // Ctrl-C: a long run, interrupted, leaves a checkpoint and exits with 130
    let dir2 = tmp("sigint");
    interrupted_run_leaves_a_checkpoint(&dir2, 24, 1, 0);
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(dir2);
}

/// `timeout -s INT` sends SIGINT twice, to the run and then to its process group (coreutils
/// 9.1, seen with strace); unless the two happen to merge, the second used to be taken for a
/// second Ctrl-C and killed the run before it wrote its checkpoint (a 512^2 CPU resume lost its
/// stop this way). Two SIGINTs 20 ms apart, as such a pair when the first is handled at once,
/// must still leave the checkpoint and exit with 130. At 128^2 the run checks for Ctrl-C every
/// 200 steps, some 0.3-0.5 s on two cores, so the second signal comes while it is still stepping.
#[test]
fn two_sigints_in_a_row_as_timeout_sends_them_still_leave_a_checkpoint() {
    let dir = tmp("double-sigint");
    interrupted_run_leaves_a_checkpoint(&dir, 128, 2, 20);
    let _ = std::fs::remove_dir_all(dir);
}

/// A checkpoint of an older build holds no wall time (wall_s = 0): the resumed run's total then
/// starts from the last wall_s of its diagnostics.csv at or before the checkpoint.
#[test]
fn an_older_checkpoint_takes_the_earlier_wall_time_from_diagnostics() {
    let Some(b) = common::backend(BackendChoice::Cpu) else { return };
    let dir = tmp("old-wall");
    let opts = RunOptions { out_dir: Some(dir.clone()), backend: b, quiet: true, ..Default::default() };
    solver::run(&scene(0.2, &[]), &RunOptions { checkpoint_every: 0.2, ..opts.clone() }).unwrap();
    let mut ck = sphgpu::output::checkpoint::read(&dir.join("checkpoint.bin")).unwrap();
    ck.1.wall_s = 0.0;
    let rows = sphgpu::output::csv::parse_diagnostics(&std::fs::read_to_string(dir.join("diagnostics.csv")).unwrap());
    let (t_row, wall_row) = rows.last().map(|d| (d.t, d.wall_s)).unwrap();
    assert!((t_row - 0.2).abs() < 1e-9 && wall_row > 2e-3, "last row t = {t_row}, wall_s = {wall_row}");
    let sc =
        Scene::from_toml(&ck.1.scene_toml, "checkpoint").unwrap().with_overrides(&["time.t_end=0.3".into()]).unwrap();
    let res = solver::run(&sc, &RunOptions { resume: Some(ck), ..opts }).unwrap();
    let s = &res.summary;
    assert!(
        (s.total_wall_seconds - (wall_row + s.wall_seconds)).abs() < 1e-3,
        "total {} s, diagnostics' {wall_row} s + this call's {} s",
        s.total_wall_seconds,
        s.wall_seconds
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// summary.json's two memory figures: `memory_allocated_bytes`, the buffers by construction
/// (on the GPU the sum of `device_bytes`, which the driver's figure rounds up to its allocation
/// granularity and so never undercuts), and `memory_bytes`, the backend's own figure (on the
/// CPU the same sum).
#[test]
fn the_summary_gives_the_allocated_bytes_beside_the_backend_figure() {
    for choice in [BackendChoice::Cpu, BackendChoice::Cuda] {
        let Some(b) = common::backend(choice) else { continue };
        let sc = scene(0.01, &[]);
        let s = solver::run(&sc, &RunOptions { backend: b, quiet: true, ..Default::default() }).unwrap().summary;
        let n = s.particles as usize;
        assert_eq!(n, 576);
        match choice {
            BackendChoice::Cuda => {
                let p = sphgpu::setup::params(&sc, n).unwrap();
                assert_eq!(s.memory_allocated_bytes, sphgpu::backend::cuda::device_bytes(&p, n, 2).0);
                assert!(
                    s.memory_bytes >= s.memory_allocated_bytes,
                    "driver figure {} below the buffers' {}",
                    s.memory_bytes,
                    s.memory_allocated_bytes
                );
            }
            _ => assert_eq!(s.memory_allocated_bytes, s.memory_bytes),
        }
        // tens of bytes a particle and the cell tables: not nothing, and well under 10 kB
        assert!(s.memory_allocated_bytes > 40 * n as u64 && s.memory_allocated_bytes < 10_000 * n as u64);
    }
}

#[test]
fn device_memory_is_80_bytes_a_particle_plus_8_a_cell_in_2d() {
    // the sum behind the out-of-memory check (and the driver figure of docs/performance.md)
    let scene = Scene::default_cavity().with_overrides(&["particles.resolution=2048".into()]).unwrap();
    let p = sphgpu::setup::params(&scene, 2048 * 2048).unwrap();
    let (bytes, per) = sphgpu::backend::cuda::device_bytes(&p, 2048 * 2048, 2);
    // 4M particles: the automatic grid has cells of h (2 lattice spacings) across and h/2 along x
    // (the x split of 2 in 2D)
    let cells = p.ncell_total as u64 + 1;
    assert_eq!((p.cell_div, p.cell_div_x), (2, 4));
    assert_eq!(cells, 2048 * 1024 + 1);
    assert_eq!(bytes, 80 * 2048 * 2048 + 8 * cells + 4 * cells.div_ceil(4096) + 1024);
    assert_eq!(per, 85);
    // the continuity density: the step's copy of sigma and its rate, 8 bytes a particle more
    let sc = scene.with_overrides(&["density=\"continuity\"".into()]).unwrap();
    let pc = sphgpu::setup::params(&sc, 2048 * 2048).unwrap();
    let (bc, _) = sphgpu::backend::cuda::device_bytes(&pc, 2048 * 2048, 2);
    assert_eq!(bc - bytes, 8 * 2048 * 2048);
}

#[test]
fn gpu_out_of_memory_names_the_particle_count_that_fits() {
    if common::backend(BackendChoice::Cuda).is_none() {
        return;
    }
    // 2048^2 particles at 85 bytes (80 + the cell tables of the automatic grid, cells of h by h/2)
    // need 0.31 GiB; pretend 100 MB are free. The figures come from device_bytes, which the
    // test above checks against the buffer list.
    let scene = sphgpu::scene::Scene::default_cavity().with_overrides(&["particles.resolution=2048".into()]).unwrap();
    let p = sphgpu::setup::params(&scene, 2048 * 2048).unwrap();
    let (bytes, per) = sphgpu::backend::cuda::device_bytes(&p, 2048 * 2048, 2);
    assert_eq!(per, 85);
    let out = Command::new(common::sphgpu_exe())
        .args(["run", "--backend", "cuda", "-q", "--set", "particles.resolution=2048", "--t-end", "0.001"])
        .args(["--out", tmp("oom").to_str().unwrap()])
        .env("SPHGPU_GPU_FREE_BYTES", "100000000")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let need = format!(
        "GPU out of memory: 4194304 particles need {:.2} GiB ({per} bytes each, cell tables included)",
        bytes as f64 / 1073741824.0
    );
    let fits = format!("enough for about {} particles; lower particles.resolution", (1e8 * 0.98 / per as f64) as u64);
    assert!(
        err.contains(&need) && err.contains(&fits) && !err.contains("panicked"),
        "{err}\nexpected: {need} ... {fits}"
    );
}

/// A checkpointing run that the steady-state test stops leaves its checkpoint at the stop, not
/// at the last multiple of --checkpoint-every before it: the steady state is what one resumes or
/// refines from (`validate --init-from`).
#[test]
fn a_run_stopped_as_steady_leaves_its_checkpoint_at_the_stop() {
    let Some(b) = common::backend(BackendChoice::Cpu) else { return };
    let dir = tmp("steady-stop");
    let sc = scene(20.0, &["particles.resolution=16", "time.steady_tol=0.05"]);
    let opts =
        RunOptions { out_dir: Some(dir.clone()), backend: b, quiet: true, checkpoint_every: 5.0, ..Default::default() };
    let r = solver::run(&sc, &opts).unwrap();
    assert!(r.summary.steady_state_reached, "{}", r.summary.stop_reason);
    let t = r.summary.t_end;
    assert!(t < 5.0, "stopped at {t} s, before the first checkpoint time (5 s)");
    let (c, meta) = sphgpu::output::checkpoint::read(&dir.join("checkpoint.bin")).unwrap();
    assert!((c.t - t).abs() < 1e-9 && c.step == r.summary.total_steps, "checkpoint at {} s, step {}", c.t, c.step);
    assert_eq!(meta.output_index, (t / sc.output_interval()).round() as usize);
    let _ = std::fs::remove_dir_all(dir);
}
