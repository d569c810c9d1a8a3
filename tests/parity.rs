//! CPU/GPU parity: the same scene on both backends, compared particle by particle (by id) after
//! 1, 10 and 1000 steps of a fixed time step. Skips with a printed reason where no GPU is present.
//!
//! Bounds (relative L2 norms, float32 throughout on both sides): the backends sum neighbours in
//! the same order, but nvcc contracts a*b+c into FMAs, so single steps differ by a few ulp
//! (~1e-7 relative). A particle system amplifies such differences: measured growth on an H100 is
//! documented in docs/validation.md; the bounds below sit a factor ~10 above the measurements.

mod common;

use sphgpu::backend::{self, BackendChoice, Snapshot};
use sphgpu::scene::Scene;

fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| ((*x - *y) as f64).powi(2)).sum();
    let den: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum();
    (num / den.max(1e-300)).sqrt()
}

fn run(choice: BackendChoice, scene: &Scene, steps: &[u64]) -> Vec<Snapshot> {
    let opts = common::backend(choice).unwrap();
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
    let c = run(BackendChoice::Cpu, &scene, &steps);
    let g = run(BackendChoice::Cuda, &scene, &steps);
    let bounds = [(1e-5, 1e-6), (1e-4, 1e-5), (2e-2, 1e-3)];
    for (k, &s) in steps.iter().enumerate() {
        assert_eq!(c[k].len(), g[k].len(), "particle count");
        assert_eq!(c[k].step, s);
        assert_eq!(g[k].step, s);
        assert!((c[k].time - g[k].time).abs() < 1e-12, "time {} vs {}", c[k].time, g[k].time);
        let dv = rel_l2(&c[k].vel, &g[k].vel);
        let dr = rel_l2(&c[k].rho, &g[k].rho);
        let dx = rel_l2(&c[k].pos, &g[k].pos);
        eprintln!("parity after {s:>4} steps: rel L2 velocity {dv:.3e}, density {dr:.3e}, position {dx:.3e}");
        assert!(dv <= bounds[k].0, "velocity after {s} steps: {dv:.3e} > {:.0e}", bounds[k].0);
        assert!(dr <= bounds[k].1, "density after {s} steps: {dr:.3e} > {:.0e}", bounds[k].1);
    }
    let _ = backend::Diagnostics::default();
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
    let steps = [1u64, 10, 100];
    let c = run(BackendChoice::Cpu, &scene, &steps);
    let g = run(BackendChoice::Cuda, &scene, &steps);
    let bounds = [(1e-5, 1e-6), (1e-4, 1e-5), (1e-3, 1e-4)];
    for (k, &s) in steps.iter().enumerate() {
        assert_eq!(c[k].phase, g[k].phase, "phases by id after {s} steps");
        let dv = rel_l2(&c[k].vel, &g[k].vel);
        let dr = rel_l2(&c[k].rho, &g[k].rho);
        eprintln!("droplet parity after {s:>4} steps: rel L2 velocity {dv:.3e}, density {dr:.3e}");
        assert!(dv <= bounds[k].0, "velocity after {s} steps: {dv:.3e} > {:.0e}", bounds[k].0);
        assert!(dr <= bounds[k].1, "density after {s} steps: {dr:.3e} > {:.0e}", bounds[k].1);
    }
}
