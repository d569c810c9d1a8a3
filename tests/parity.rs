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
