//! MPI domain decomposition (`sphgpu mpi-run`, feature `mpi`) on the CPU backend: `mpirun -n
//! 1/2/3` on a 48 x 48 cavity gives the fields of a single-process `sphgpu run` after 400 fixed
//! steps, conserves particle count and mass, and a rank that dies or hangs stops the job with an
//! error within a bounded time.
//!
//! These tests need OpenMPI's `mpirun` (.ci/run installs it); without it they fail, they do
//! not skip. On another machine (the GPU one) the copied test executable finds the binary in
//! SPHGPU_EXE and the cases in the current directory; SPHGPU_MPI_TEST_BACKEND=cuda runs the
//! ranks and the reference on the GPU.
#![cfg(feature = "mpi")]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// The sphgpu binary: SPHGPU_EXE, else the one cargo built for this test.
fn bin() -> String {
    std::env::var("SPHGPU_EXE").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sphgpu").to_string())
}

/// The backend of the ranks and the reference (SPHGPU_MPI_TEST_BACKEND, default cpu).
fn backend() -> String {
    std::env::var("SPHGPU_MPI_TEST_BACKEND").unwrap_or_else(|_| "cpu".into())
}

/// The repository root: the build's, or the current directory where that does not exist.
fn root() -> PathBuf {
    let r = Path::new(env!("CARGO_MANIFEST_DIR"));
    if r.join("cases").is_dir() {
        r.to_path_buf()
    } else {
        std::env::current_dir().unwrap()
    }
}

/// The test scene: the Re = 100 cavity at 48 x 48, dt = 5e-4 s fixed, 400 steps to t = 0.2 s.
fn scene_args() -> Vec<String> {
    let mut a = vec![root().join("cases/cavity_re100.toml").display().to_string()];
    for s in [
        "particles.resolution=48",
        "time.steady_tol=0",
        "time.dt=5e-4",
        "time.t_end=0.2",
        "output.interval=0.1",
        "output.vtk_interval=0.2",
    ] {
        a.push("--set".into());
        a.push(s.into());
    }
    a.extend(["--backend".to_string(), backend(), "-q".to_string()]);
    a
}

fn tmp(name: &str) -> PathBuf {
    let t = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let base = if t.parent().is_some_and(|p| p.is_dir()) { t.to_path_buf() } else { std::env::temp_dir() };
    let d = base.join(format!("mpi_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `mpirun -n N sphgpu mpi-run ARGS`, one rayon thread per rank, with a hard wall-clock limit.
fn mpirun(n: usize, args: &[String], env: &[(&str, &str)], limit: Duration) -> (Output, Duration) {
    let probe = Command::new("mpirun").arg("--version").output();
    assert!(
        probe.as_ref().is_ok_and(|o| o.status.success()),
        "`mpirun` is not available: install OpenMPI (apt-get install openmpi-bin libopenmpi-dev), as .ci/run does"
    );
    let mut c = Command::new("timeout");
    c.arg(format!("{}", limit.as_secs()))
        .arg("mpirun")
        .args(["--oversubscribe", "--bind-to", "none", "-n", &n.to_string(), &bin(), "mpi-run"])
        .args(args)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("RAYON_NUM_THREADS", "1");
    for (k, v) in env {
        c.env(k, v);
    }
    let t0 = Instant::now();
    let out = c.output().expect("cannot start `timeout mpirun`");
    (out, t0.elapsed())
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Minimal base64 decoder (the VTU writer's alphabet, with padding).
fn unbase64(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => 0,
    };
    let mut out = Vec::new();
    for ch in s.as_bytes().chunks(4) {
        let n = ch.iter().fold(0u32, |acc, &c| (acc << 6) | val(c) as u32);
        let pad = ch.iter().filter(|&&c| c == b'=').count();
        let b = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&b[..3 - pad]);
    }
    out
}

/// The named DataArray of a .vtu as 32-bit words (the 4-byte length header dropped).
fn array(vtu: &str, name: &str) -> Vec<u32> {
    let key = format!("Name=\"{name}\"");
    let at = vtu.find(&key).unwrap_or_else(|| panic!("no DataArray {name}"));
    let start = vtu[at..].find('>').unwrap() + at + 1;
    let end = vtu[start..].find('<').unwrap() + start;
    let bytes = unbase64(&vtu[start..end]);
    bytes[4..].chunks(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

/// Particle fields by id: (position 3, velocity 3, density).
type Fields = HashMap<u32, ([f32; 3], [f32; 3], f32)>;

fn read_vtu(path: &Path, into: &mut Fields) {
    let t = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let f = |v: Vec<u32>| v.into_iter().map(f32::from_bits).collect::<Vec<f32>>();
    let (id, pos, vel, rho) =
        (array(&t, "id"), f(array(&t, "Points")), f(array(&t, "velocity")), f(array(&t, "density")));
    for (k, &i) in id.iter().enumerate() {
        let p = [pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]];
        let v = [vel[3 * k], vel[3 * k + 1], vel[3 * k + 2]];
        assert!(into.insert(i, (p, v, rho[k])).is_none(), "particle {i} appears twice ({})", path.display());
    }
}

/// The fields of a .pvtu: its pieces read and joined.
fn read_pvtu(path: &Path) -> Fields {
    let t = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut all = Fields::new();
    let mut pieces = 0;
    for line in t.lines().filter(|l| l.contains("<Piece Source=")) {
        let src = line.split('"').nth(1).unwrap();
        read_vtu(&path.parent().unwrap().join(src), &mut all);
        pieces += 1;
    }
    assert!(pieces > 0, "{} names no pieces", path.display());
    all
}

/// Relative L2 differences (velocity, density, position) of `b` against `a`, matched by id.
fn rel_l2(a: &Fields, b: &Fields) -> (f64, f64, f64) {
    let (mut dv, mut nv, mut dr, mut nr, mut dx, mut nx) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (id, (pa, va, ra)) in a {
        let (pb, vb, rb) = b.get(id).unwrap_or_else(|| panic!("particle {id} is missing"));
        for k in 0..3 {
            dv += ((va[k] - vb[k]) as f64).powi(2);
            nv += (va[k] as f64).powi(2);
            dx += ((pa[k] - pb[k]) as f64).powi(2);
            nx += (pa[k] as f64).powi(2);
        }
        dr += ((ra - rb) as f64).powi(2);
        nr += (*ra as f64).powi(2);
    }
    ((dv / nv).sqrt(), (dr / nr).sqrt(), (dx / nx).sqrt())
}

fn summary(dir: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&t).expect("summary.json parses")
}

/// Parity with one process. Bound: the ranks see the same neighbours but in another order (their
/// arrays hold other particle sets), so each neighbour sum differs by float32 rounding, ~1e-7
/// relative, which the impulsively started lid amplifies over 400 steps. Measured (48 x 48, 400
/// steps, docs/mpi.md): velocity 3.5e-5 to 4.3e-5, density 6e-7 to 7e-7, position 1.8e-7, and
/// the same with a halo of 4h, 5h or 8h (so it is rounding, not the halo); one process is bit
/// for bit. A halo one layer short (3h) gives velocity 3.2e-4, 2h gives 0.31: the velocity bound
/// 1e-4 sits between rounding and a missing layer.
#[test]
fn mpirun_1_2_3_match_a_single_process() {
    let args = scene_args();
    let ref_dir = tmp("ref");
    let out = Command::new(bin())
        .arg("run")
        .args(&args)
        .arg("--out")
        .arg(&ref_dir)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("run sphgpu");
    assert!(out.status.success(), "reference run failed: {}", text(&out));
    let mut reference = Fields::new();
    read_vtu(&ref_dir.join("frame_00002.vtu"), &mut reference);
    assert_eq!(reference.len(), 48 * 48);
    {
        let s = std::fs::read_to_string(ref_dir.join("summary.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(v["steps"], 400, "the reference took {} steps", v["steps"]);
        assert_eq!(v["particles"], 48 * 48);
    }
    for n in [1usize, 2, 3] {
        let dir = tmp(&format!("n{n}"));
        let mut a = args.clone();
        a.extend(["--out".to_string(), dir.display().to_string(), "--balance-every".into(), "50".into()]);
        let (o, took) = mpirun(n, &a, &[], Duration::from_secs(300));
        assert!(o.status.success(), "mpirun -n {n} failed: {}", text(&o));
        let s = summary(&dir);
        assert_eq!(s["ranks"], n as u64);
        assert_eq!(s["steps"], 400, "mpirun -n {n} took {} steps", s["steps"]);
        assert_eq!(s["particles_initial"], 48 * 48);
        assert_eq!(s["particles_final"], 48 * 48, "particle count not conserved with {n} ranks");
        let (m0, m1) = (s["mass_initial"].as_f64().unwrap(), s["mass_final"].as_f64().unwrap());
        assert!(m0 > 0.0 && (m1 - m0).abs() <= 1e-12 * m0, "mass {m0} -> {m1} with {n} ranks");
        if n > 1 {
            let halo = s["per_rank"][0]["halo_particles_mean"].as_f64().unwrap();
            assert!(halo > 100.0, "rank 0 had a mean halo of {halo} particles: the decomposition did not happen");
        }
        let fields = read_pvtu(&dir.join("frame_00002.pvtu"));
        assert_eq!(fields.len(), 48 * 48, "the pieces of {n} ranks hold {} particles", fields.len());
        let (ev, er, ex) = rel_l2(&reference, &fields);
        eprintln!(
            "mpirun -n {n}: relative L2 velocity {ev:.3e}, density {er:.3e}, position {ex:.3e} ({:.1} s)",
            took.as_secs_f64()
        );
        assert!(ev < 1e-4 && er < 2e-6 && ex < 2e-6, "-n {n}: velocity {ev:e}, density {er:e}, position {ex:e}");
    }
}

/// A rank that exits without MPI_Finalize: mpirun stops the others (non-zero, quickly).
#[test]
fn a_dead_rank_stops_the_job() {
    let dir = tmp("die");
    let mut a = scene_args();
    a.extend(["--out".to_string(), dir.display().to_string()]);
    let env = [("SPHGPU_MPI_DIE_AT_STEP", "20"), ("SPHGPU_MPI_DIE_RANK", "1"), ("SPHGPU_MPI_TIMEOUT", "10")];
    let (o, took) = mpirun(3, &a, &env, Duration::from_secs(120));
    let t = text(&o);
    eprintln!("dead rank: exit {:?} after {:.2} s", o.status.code(), took.as_secs_f64());
    assert!(!o.status.success(), "the job succeeded although rank 1 died: {t}");
    assert_ne!(o.status.code(), Some(124), "the job hung until the test's 120 s limit: {t}");
    assert!(took < Duration::from_secs(30), "stopping took {took:?}");
    assert!(t.contains("rank 1: SPHGPU_MPI_DIE_AT_STEP=20"), "{t}");
    assert!(summary_missing(&dir), "a failed job wrote summary.json");
}

/// A rank that stops answering: the others time out (SPHGPU_MPI_TIMEOUT) and abort, naming it.
#[test]
fn a_hung_rank_times_out_with_its_name() {
    let dir = tmp("hang");
    let mut a = scene_args();
    a.extend(["--out".to_string(), dir.display().to_string()]);
    let env = [("SPHGPU_MPI_HANG_AT_STEP", "20"), ("SPHGPU_MPI_DIE_RANK", "1"), ("SPHGPU_MPI_TIMEOUT", "3")];
    let (o, took) = mpirun(2, &a, &env, Duration::from_secs(120));
    let t = text(&o);
    eprintln!("hung rank: exit {:?} after {:.2} s", o.status.code(), took.as_secs_f64());
    assert!(!o.status.success(), "{t}");
    assert_ne!(o.status.code(), Some(124), "the job hung until the test's 120 s limit: {t}");
    assert!(took >= Duration::from_secs(3) && took < Duration::from_secs(30), "stopping took {took:?}");
    assert!(t.contains("error: rank 0 of 2: no message from rank 1 for 3 s"), "{t}");
}

/// More ranks than the halo allows: one clear line from rank 0, no panic.
#[test]
fn too_many_ranks_is_a_clear_error() {
    let mut a = scene_args();
    a.extend([
        "--set".to_string(),
        "particles.resolution=16".into(),
        "--out".into(),
        tmp("narrow").display().to_string(),
    ]);
    let (o, _) = mpirun(3, &a, &[], Duration::from_secs(120));
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("less than the halo width") && t.contains("use at most 1 ranks"), "{t}");
    assert_eq!(t.matches("error:").count(), 1, "one error line expected: {t}");
    assert!(!t.contains("panicked"), "{t}");
}

fn summary_missing(dir: &Path) -> bool {
    !dir.join("summary.json").exists()
}
