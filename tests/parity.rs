//! CPU/GPU parity: the same scene on both backends, compared particle by particle (by id) after
//! 1, 10 and 1000 steps of a fixed time step. Skips with a printed reason where no GPU is present.
//!
//! Bounds (relative L2 norms, float32 throughout on both sides). With one thread per particle
//! the GPU sums neighbours in the CPU's order and differs only by FMA contraction: measured
//! 5.5e-8 / 1.1e-6 / 3.3e-3 in velocity and 0 / 8.8e-9 / 6.4e-6 in density after 1 / 10 / 1000
//! steps (H200; the first kernels on an H100 gave 3.8e-3 and 1.1e-5 after 1000). By default small N splits each particle's neighbours over up to 32
//! threads and adds the partial sums as a tree, a different order of terms that nearly cancel in
//! the resting lattice: 1.9e-5 (velocity) and 1.4e-7 (density) after one step at N = 4096, and
//! 7.7e-5 / 1.0e-7 for the droplet (H200). The bounds sit ~5-20x above the measurements; the
//! particle system amplifies differences chaotically, hence the looser bound after 1000 steps.

mod common;

use sphgpu::backend::{BackendChoice, Snapshot};
use sphgpu::scene::Scene;

fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| ((*x - *y) as f64).powi(2)).sum();
    let den: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum();
    (num / den.max(1e-300)).sqrt()
}

fn run(choice: BackendChoice, scene: &Scene, steps: &[u64], tpp: Option<u32>) -> Vec<Snapshot> {
    let mut opts = common::backend(choice).unwrap();
    opts.threads_per_particle = tpp;
    let mut be = sphgpu::solver::build(scene, &opts).unwrap();
    let mut out = Vec::new();
    let mut done = 0;
    for &s in steps {
        let k = be.advance(f64::INFINITY, s - done).unwrap();
        assert_eq!(k, s - done);
        done = s;
        out.push(be.snapshot().unwrap().by_id());
    }
    out
}

#[test]
fn cpu_and_cuda_agree_after_1_10_1000_steps() {
    if common::backend(BackendChoice::Cuda).is_none() {
        return;
    }
    let scene = Scene::default_cavity().with_overrides(&["time.dt=5e-4".into()]).unwrap();
    let steps = [1u64, 10, 1000];
    let c = run(BackendChoice::Cpu, &scene, &steps, None);
    // one thread per particle: the GPU sums neighbours in the CPU's order
    let g = run(BackendChoice::Cuda, &scene, &steps, Some(1));
    let bounds = [(1e-6, 1e-7), (1e-5, 1e-7), (2e-2, 1e-4)];
    let mut failures = Vec::new();
    for (k, &s) in steps.iter().enumerate() {
        assert_eq!(c[k].len(), g[k].len(), "particle count");
        assert_eq!(c[k].step, s);
        assert_eq!(g[k].step, s);
        assert!((c[k].time - g[k].time).abs() < 1e-12, "time {} vs {}", c[k].time, g[k].time);
        let dv = rel_l2(&c[k].vel, &g[k].vel);
        let dr = rel_l2(&c[k].rho, &g[k].rho);
        let dx = rel_l2(&c[k].pos, &g[k].pos);
        eprintln!("parity (tpp 1) after {s:>4} steps: rel L2 velocity {dv:.3e}, density {dr:.3e}, position {dx:.3e}");
        if dv > bounds[k].0 || dr > bounds[k].1 {
            failures.push(format!(
                "after {s} steps: velocity {dv:.3e} (bound {:.0e}), density {dr:.3e} (bound {:.0e})",
                bounds[k].0, bounds[k].1
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// The default small-N configuration (neighbours split over up to 32 threads per particle, then
/// a tree sum): a different summation order, so a looser one-step bound.
#[test]
fn cpu_and_cuda_agree_with_thread_groups() {
    if common::backend(BackendChoice::Cuda).is_none() {
        return;
    }
    let scene = Scene::default_cavity().with_overrides(&["time.dt=5e-4".into()]).unwrap();
    let c = run(BackendChoice::Cpu, &scene, &[1], None);
    let g = run(BackendChoice::Cuda, &scene, &[1], None);
    let dv = rel_l2(&c[0].vel, &g[0].vel);
    let dr = rel_l2(&c[0].rho, &g[0].rho);
    eprintln!("parity (auto tpp) after 1 step: rel L2 velocity {dv:.3e}, density {dr:.3e}");
    assert!(dv <= 1e-4 && dr <= 1e-6, "velocity {dv:.3e} (bound 1e-4), density {dr:.3e} (bound 1e-6)");
}

/// Two phases with surface tension (the droplet at 40 x 40): exercises the phase arrays, the
/// harmonic-mean viscosity and the colour-gradient and curvature kernels on both backends.
#[test]
fn cpu_and_cuda_agree_on_the_droplet() {
    if common::backend(BackendChoice::Cuda).is_none() {
        return;
    }
    let scene =
        sphgpu::validate::droplet::scene(1.0, 40, 1.0).unwrap().with_overrides(&["time.dt=5e-6".into()]).unwrap();
    let c = run(BackendChoice::Cpu, &scene, &[1], None);
    let g = run(BackendChoice::Cuda, &scene, &[1], None);
    assert_eq!(c[0].phase, g[0].phase, "phases by id");
    let dv = rel_l2(&c[0].vel, &g[0].vel);
    let dr = rel_l2(&c[0].rho, &g[0].rho);
    eprintln!("droplet parity after 1 step: rel L2 velocity {dv:.3e}, density {dr:.3e}");
    assert!(dv <= 5e-4 && dr <= 1e-6, "velocity {dv:.3e} (bound 5e-4), density {dr:.3e} (bound 1e-6)");
}

/// `Backend::reload` (MPI ranks change their particle set every step): shrinking, growing past
/// the buffers' capacity and shrinking again must give what the CPU backend gives from the same
/// particle sets (bounds of the 10-step comparison above).
#[test]
fn cpu_and_cuda_agree_after_reloads() {
    use sphgpu::backend::Checkpoint;
    let Some(mut go) = common::backend(BackendChoice::Cuda) else { return };
    go.threads_per_particle = Some(1);
    let scene = Scene::default_cavity().with_overrides(&["time.dt=5e-4".into()]).unwrap();
    let mut cpu = sphgpu::solver::build(&scene, &common::backend(BackendChoice::Cpu).unwrap()).unwrap();
    let mut gpu = sphgpu::solver::build(&scene, &go).unwrap();
    assert_eq!(cpu.advance(f64::INFINITY, 5).unwrap(), 5);
    let full = cpu.checkpoint().unwrap();
    let (n, d) = (full.id.len(), full.dim);
    let pick = |idx: &[usize], moved: &[usize]| -> Checkpoint {
        let mut c = Checkpoint { id: Vec::new(), pos: Vec::new(), vel: Vec::new(), acc: Vec::new(), ..full.clone() };
        for (k, &i) in idx.iter().chain(moved).enumerate() {
            let copy = k >= idx.len();
            c.id.push(if copy { (n + k) as u32 } else { full.id[i] });
            for a in 0..d {
                // copies sit half a lattice spacing (1/128 m at 64 across) off their originals
                let off = if copy { 0.5 / 64.0 } else { 0.0 };
                c.pos.push((full.pos[i * d + a] + off).min(1.0 - 1e-4));
                c.vel.push(full.vel[i * d + a]);
                c.acc.push(full.acc[i * d + a]);
            }
        }
        c
    };
    let sub = pick(&(0..n).filter(|i| i % 5 != 0).collect::<Vec<_>>(), &[]);
    let big = pick(&(0..n).collect::<Vec<_>>(), &(0..n).filter(|i| i % 3 == 0).collect::<Vec<_>>());
    for (what, c) in [("shrunk", &sub), ("grown past the capacity", &big), ("shrunk again", &sub)] {
        cpu.reload(c).unwrap();
        gpu.reload(c).unwrap();
        assert_eq!(cpu.advance(f64::INFINITY, 2).unwrap(), 2);
        assert_eq!(gpu.advance(f64::INFINITY, 2).unwrap(), 2);
        // ids are not 0..n here (a subset, and copies numbered from n), so sort by id
        let sorted = |s: Snapshot| {
            let mut k: Vec<usize> = (0..s.len()).collect();
            k.sort_by_key(|&i| s.id[i]);
            let ids: Vec<u32> = k.iter().map(|&i| s.id[i]).collect();
            let vel: Vec<f32> = k.iter().flat_map(|&i| s.vel[i * d..(i + 1) * d].to_vec()).collect();
            let rho: Vec<f32> = k.iter().map(|&i| s.rho[i]).collect();
            (ids, vel, rho)
        };
        let (a, b) = (sorted(cpu.snapshot().unwrap()), sorted(gpu.snapshot().unwrap()));
        assert_eq!(a.0, b.0, "{what}: ids");
        assert_eq!(a.0.len(), c.id.len(), "{what}: particle count");
        let dv = rel_l2(&a.1, &b.1);
        let dr = rel_l2(&a.2, &b.2);
        eprintln!("reload parity, {what} ({} particles), 2 steps: velocity {dv:.3e}, density {dr:.3e}", a.0.len());
        assert!(dv <= 1e-5 && dr <= 1e-7, "{what}: velocity {dv:.3e} (bound 1e-5), density {dr:.3e} (bound 1e-7)");
    }
}

/// `--fast-math` (flush-to-zero, approximate square root and division): measurably different
/// from the IEEE kernels, and close to the CPU. Measured on the H100 with these NVRTC options
/// (scripts/gpu_session12.sh): velocity 1.3e-5 and density 6.5e-8 after one step; bounds ~8x and
/// ~15x above. The lower bound shows the option took effect (IEEE: 5.4e-8).
#[test]
fn cuda_fast_math_stays_close_to_the_cpu() {
    let Some(mut go) = common::backend(BackendChoice::Cuda) else { return };
    go.threads_per_particle = Some(1);
    go.fast_math = true;
    let scene = Scene::default_cavity().with_overrides(&["time.dt=5e-4".into()]).unwrap();
    let c = run(BackendChoice::Cpu, &scene, &[1], None);
    let mut gpu = sphgpu::solver::build(&scene, &go).unwrap();
    assert_eq!(gpu.advance(f64::INFINITY, 1).unwrap(), 1);
    assert!(gpu.info().kernels.unwrap_or_default().contains("-prec-div=false"), "the kernels were not recompiled");
    let g = gpu.snapshot().unwrap().by_id();
    let dv = rel_l2(&c[0].vel, &g.vel);
    let dr = rel_l2(&c[0].rho, &g.rho);
    eprintln!("fast-math parity after 1 step: rel L2 velocity {dv:.3e}, density {dr:.3e}");
    assert!(dv > 1e-7, "velocity {dv:.3e}: no different from IEEE, so --fast-math did nothing");
    assert!(dv <= 1e-4 && dr <= 1e-6, "velocity {dv:.3e} (bound 1e-4), density {dr:.3e} (bound 1e-6)");
}
