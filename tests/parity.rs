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

/// CPU and GPU snapshots after each of `steps` against (velocity, density) bounds of relative L2
/// difference: same particle count, step and time; one line printed per step under `label`; the
/// failures as text.
fn compare(label: &str, c: &[Snapshot], g: &[Snapshot], steps: &[u64], bounds: &[(f64, f64)]) -> Vec<String> {
    let mut failures = Vec::new();
    for (k, &s) in steps.iter().enumerate() {
        assert_eq!(c[k].len(), g[k].len(), "particle count");
        assert_eq!((c[k].step, g[k].step), (s, s));
        assert!((c[k].time - g[k].time).abs() < 1e-12, "time {} vs {}", c[k].time, g[k].time);
        let dv = common::rel_l2(&c[k].vel, &g[k].vel);
        let dr = common::rel_l2(&c[k].rho, &g[k].rho);
        let dx = common::rel_l2(&c[k].pos, &g[k].pos);
        eprintln!("{label} after {s:>4} steps: rel L2 velocity {dv:.3e}, density {dr:.3e}, position {dx:.3e}");
        if dv > bounds[k].0 || dr > bounds[k].1 {
            failures.push(format!(
                "{label} after {s} steps: velocity {dv:.3e} (bound {:.0e}), density {dr:.3e} (bound {:.0e})",
                bounds[k].0, bounds[k].1
            ));
        }
    }
    failures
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
    let failures = compare("parity (tpp 1)", &c, &g, &steps, &[(1e-6, 1e-7), (1e-5, 1e-7), (2e-2, 1e-4)]);
    assert!(failures.is_empty(), "{failures:?}");
}

/// `density = "continuity"` (the reorder carries sigma and writes the predicted pressure, the
/// force pass sums the rate; the density pass only on every `density_resum`-th step): the bounds
/// of the summation above with one thread per particle, and the default thread groups after one
/// step; the option must move the GPU's densities as it moves the CPU's (5.1e-6 rel L2 after 10
/// steps on the CPU), within 25%. With `density_resum = 8`, after 7, 8 and 9 steps the densities
/// must agree to 1e-7: a re-summation one step off on either side would differ by the ~1e-6 that
/// separates the two forms after a few steps; the same after 3, 19 and 35 steps, where the GPU
/// runs its 16-step graphs (the density kernel only in the re-summing steps) from step 3 on.
#[test]
fn cpu_and_cuda_agree_with_the_continuity_density() {
    if common::backend(BackendChoice::Cuda).is_none() {
        return;
    }
    let base = Scene::default_cavity().with_overrides(&["time.dt=5e-4".into()]).unwrap();
    let scene = base.with_overrides(&["density=\"continuity\"".into()]).unwrap();
    let steps = [1u64, 10, 1000];
    let c = run(BackendChoice::Cpu, &scene, &steps, None);
    let g = run(BackendChoice::Cuda, &scene, &steps, Some(1));
    let ga = run(BackendChoice::Cuda, &scene, &[1], None);
    let (cs, gs) = (run(BackendChoice::Cpu, &base, &[10], None), run(BackendChoice::Cuda, &base, &[10], Some(1)));
    let mut failures =
        compare("continuity parity (tpp 1)", &c, &g, &steps, &[(1e-6, 1e-7), (1e-5, 1e-7), (2e-2, 1e-4)]);
    let (dv, dr) = (common::rel_l2(&c[0].vel, &ga[0].vel), common::rel_l2(&c[0].rho, &ga[0].rho));
    eprintln!("continuity parity (auto tpp) after 1 step: rel L2 velocity {dv:.3e}, density {dr:.3e}");
    if dv > 1e-4 || dr > 1e-6 {
        failures.push(format!("auto tpp: velocity {dv:.3e} (bound 1e-4), density {dr:.3e} (bound 1e-6)"));
    }
    let r8 = scene.with_overrides(&["density_resum=8".into()]).unwrap();
    let (c8, g8) = (run(BackendChoice::Cpu, &r8, &[7, 8, 9], None), run(BackendChoice::Cuda, &r8, &[7, 8, 9], Some(1)));
    // the density bound only (velocities as after 10 steps above)
    failures.extend(compare("continuity parity, re-summed every 8,", &c8, &g8, &[7, 8, 9], &[(1e-5, 1e-7); 3]));
    // the GPU's step graphs aligned to the re-summation (16 steps, the density kernel launched on
    // the two re-summing ones only), started off phase: 3 lone steps, then graphs from step 3
    let (ca, ga) =
        (run(BackendChoice::Cpu, &r8, &[3, 19, 35], None), run(BackendChoice::Cuda, &r8, &[3, 19, 35], Some(1)));
    failures.extend(compare(
        "continuity parity, aligned graphs from step 3,",
        &ca,
        &ga,
        &[3, 19, 35],
        &[(1e-5, 1e-7); 3],
    ));
    let (moved_cpu, moved_gpu) = (common::rel_l2(&cs[0].rho, &c[1].rho), common::rel_l2(&gs[0].rho, &g[1].rho));
    eprintln!("continuity vs summation after 10 steps: density moved {moved_cpu:.3e} (CPU) / {moved_gpu:.3e} (GPU)");
    if !(moved_cpu > 1e-6 && (moved_gpu / moved_cpu - 1.0).abs() < 0.25) {
        failures.push(format!("the option moves the CPU's density by {moved_cpu:.3e}, the GPU's by {moved_gpu:.3e}"));
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// Particle shifting in a single-phase box (the CUDA backend runs the single-phase body with the
/// grad C sum, `forces_shift_box_2d`, not the general body): the bounds of the summation above
/// with one thread per particle; and the shifting must move the GPU's particles as it moves the
/// CPU's, against the same scene without it after 100 steps, within 25%.
#[test]
fn cpu_and_cuda_agree_with_particle_shifting() {
    shift_parity("shifting", "particles.shifting=6");
}

/// The transport-velocity pressure (the same body and arrays as the shifting, another weight and
/// scale): the bounds of the shifting above. Not yet run on a GPU (written in session 14).
#[test]
fn cpu_and_cuda_agree_with_the_transport_pressure() {
    shift_parity("transport pressure", "particles.transport_pressure=100");
}

/// CPU/CUDA parity of the cavity at a fixed step with the shift option `set`, and the option
/// moves the particles alike on both (against the scene without it after 100 steps, within 25%).
fn shift_parity(label: &str, set: &str) {
    if common::backend(BackendChoice::Cuda).is_none() {
        return;
    }
    let base = Scene::default_cavity().with_overrides(&["time.dt=5e-4".into()]).unwrap();
    let scene = base.with_overrides(&[set.into()]).unwrap();
    let steps = [1u64, 10, 1000];
    let c = run(BackendChoice::Cpu, &scene, &steps, None);
    let g = run(BackendChoice::Cuda, &scene, &steps, Some(1));
    let mut failures =
        compare(&format!("{label} parity (tpp 1)"), &c, &g, &steps, &[(1e-6, 1e-7), (1e-5, 1e-7), (2e-2, 1e-4)]);
    // shifting A = 6 after 100 steps: 1.1e-4 on the CPU (after 10 only 2.8e-7, a few float32 roundings)
    let both = |sc: &Scene| (run(BackendChoice::Cpu, sc, &[100], None), run(BackendChoice::Cuda, sc, &[100], Some(1)));
    let ((cs, gs), (c100, g100)) = (both(&base), both(&scene));
    let (moved_cpu, moved_gpu) = (common::rel_l2(&cs[0].pos, &c100[0].pos), common::rel_l2(&gs[0].pos, &g100[0].pos));
    eprintln!("{label} vs none after 100 steps: positions moved {moved_cpu:.3e} (CPU) / {moved_gpu:.3e} (GPU)");
    if !(moved_cpu > 1e-5 && (moved_gpu / moved_cpu - 1.0).abs() < 0.25) {
        failures.push(format!("{label} moves the CPU's positions by {moved_cpu:.3e}, the GPU's by {moved_gpu:.3e}"));
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// The continuity density with shifting (sigma also takes the density change of the shift the
/// drift applied, read from the reorder's copy, as an increment): the bounds of the summation
/// above with one thread per particle after 1 and 10 steps (the densities agreed exactly there on
/// the H200), and a density bound of 5e-4 after 1000: the evolved density is state that
/// integrates the position differences through the shifts, where the summation recomputes it
/// from the positions. H200, the previous form (the shift's change folded into the rate):
/// velocity 9.2e-3, density 1.3e-4, positions 1.2e-4 after 1000 steps (the summation with
/// shifting: 3.0e-3, 3.2e-5, 5.3e-5).
#[test]
fn cpu_and_cuda_agree_with_the_continuity_density_and_shifting() {
    if common::backend(BackendChoice::Cuda).is_none() {
        return;
    }
    let sets = ["time.dt=5e-4".into(), "density=\"continuity\"".into(), "particles.shifting=6".into()];
    let scene = Scene::default_cavity().with_overrides(&sets).unwrap();
    let steps = [1u64, 10, 1000];
    let c = run(BackendChoice::Cpu, &scene, &steps, None);
    let g = run(BackendChoice::Cuda, &scene, &steps, Some(1));
    let failures =
        compare("continuity + shifting parity (tpp 1)", &c, &g, &steps, &[(1e-6, 1e-7), (1e-5, 1e-7), (2e-2, 5e-4)]);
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
    let dv = common::rel_l2(&c[0].vel, &g[0].vel);
    let dr = common::rel_l2(&c[0].rho, &g[0].rho);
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
    let dv = common::rel_l2(&c[0].vel, &g[0].vel);
    let dr = common::rel_l2(&c[0].rho, &g[0].rho);
    eprintln!("droplet parity after 1 step: rel L2 velocity {dv:.3e}, density {dr:.3e}");
    assert!(dv <= 5e-4 && dr <= 1e-6, "velocity {dv:.3e} (bound 5e-4), density {dr:.3e} (bound 1e-6)");
}

/// The droplet at 40 across (dt 5e-6) with `surface_tension.curvature = c`, one step on the CPU
/// and on the GPU; None without a GPU.
fn droplet_one_step(c: &str) -> Option<(Snapshot, Snapshot)> {
    common::backend(BackendChoice::Cuda)?;
    let sc = sphgpu::validate::droplet::scene(1.0, 40, 1.0)
        .unwrap()
        .with_overrides(&["time.dt=5e-6".into(), format!("surface_tension.curvature=\"{c}\"")])
        .unwrap();
    let (mut c, mut g) = (run(BackendChoice::Cpu, &sc, &[1], None), run(BackendChoice::Cuda, &sc, &[1], None));
    Some((c.remove(0), g.remove(0)))
}

/// The droplet with the curvature option `option` against `baseline`: the same bounds as the
/// default droplet above, and the option must move the GPU's velocities as it moves the CPU's,
/// within 25%, so it took effect there in the same way.
fn option_parity(option: &str, baseline: &str) {
    let (Some((c, g)), Some((c0, g0))) = (droplet_one_step(option), droplet_one_step(baseline)) else {
        return;
    };
    let dv = common::rel_l2(&c.vel, &g.vel);
    let dr = common::rel_l2(&c.rho, &g.rho);
    let (moved_cpu, moved_gpu) = (common::rel_l2(&c0.vel, &c.vel), common::rel_l2(&g0.vel, &g.vel));
    eprintln!(
        "droplet ({option} curvature) parity after 1 step: rel L2 velocity {dv:.3e}, density {dr:.3e}; against {baseline} the option moves the velocities by {moved_cpu:.3e} (CPU) / {moved_gpu:.3e} (GPU)"
    );
    assert!(dv <= 5e-4 && dr <= 1e-6, "velocity {dv:.3e} (bound 5e-4), density {dr:.3e} (bound 1e-6)");
    assert!(
        moved_cpu > 1e-4 && (moved_gpu / moved_cpu - 1.0).abs() < 0.25,
        "the option moves the CPU by {moved_cpu:.3e} and the GPU by {moved_gpu:.3e}"
    );
}

/// `surface_tension.curvature = "interface"` (the other phase's kernel share and the curvature
/// carried to the interface) against "particle" (it moves the CPU's velocities by 1.1e-3 rel L2
/// after one step).
#[test]
fn cpu_and_cuda_agree_on_the_droplet_with_the_curvature_at_the_interface() {
    option_parity("interface", "particle");
}

/// `surface_tension.curvature = "interface_mean"` (the kernel mean of the interface curvature, a
/// third pass) against "interface" (it moves the CPU's velocities by 8.9e-4 rel L2 after one step).
#[test]
fn cpu_and_cuda_agree_on_the_droplet_with_the_mean_interface_curvature() {
    option_parity("interface_mean", "interface");
}

/// `surface_tension.curvature = "tangent"` (the divergence normalised by the moment across the
/// normal; the droplet case's form) against "particle" (it moves the CPU's velocities by 3.4e-4
/// rel L2 after one step).
#[test]
fn cpu_and_cuda_agree_on_the_droplet_with_the_tangential_curvature() {
    option_parity("tangent", "particle");
}

/// `surface_tension.curvature = "tangent_mean"` (the tangential normalisation and the kernel
/// mean) against "particle" (it moves the CPU's velocities by 1.1e-3 rel L2 after one step).
#[test]
fn cpu_and_cuda_agree_on_the_droplet_with_the_mean_tangential_curvature() {
    option_parity("tangent_mean", "particle");
}

/// The default cavity (fixed dt 5e-4) on the CPU, advanced 5 steps, and on the GPU (one thread
/// per particle) at its start; None without a GPU.
fn cavity_on_both_after_5_steps() -> Option<(Box<dyn sphgpu::backend::Backend>, Box<dyn sphgpu::backend::Backend>)> {
    let mut go = common::backend(BackendChoice::Cuda)?;
    go.threads_per_particle = Some(1);
    let scene = Scene::default_cavity().with_overrides(&["time.dt=5e-4".into()]).unwrap();
    let mut cpu = sphgpu::solver::build(&scene, &common::backend(BackendChoice::Cpu).unwrap()).unwrap();
    let gpu = sphgpu::solver::build(&scene, &go).unwrap();
    assert_eq!(cpu.advance(f64::INFINITY, 5).unwrap(), 5);
    Some((cpu, gpu))
}

/// `Backend::reload` (MPI ranks change their particle set every step): shrinking, growing past
/// the buffers' capacity and shrinking again must give what the CPU backend gives from the same
/// particle sets (bounds of the 10-step comparison above).
#[test]
fn cpu_and_cuda_agree_after_reloads() {
    use sphgpu::backend::Checkpoint;
    let Some((mut cpu, mut gpu)) = cavity_on_both_after_5_steps() else { return };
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
        let dv = common::rel_l2(&a.1, &b.1);
        let dr = common::rel_l2(&a.2, &b.2);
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
    let dv = common::rel_l2(&c[0].vel, &g.vel);
    let dr = common::rel_l2(&c[0].rho, &g.rho);
    eprintln!("fast-math parity after 1 step: rel L2 velocity {dv:.3e}, density {dr:.3e}");
    assert!(dv > 1e-7, "velocity {dv:.3e}: no different from IEEE, so --fast-math did nothing");
    assert!(dv <= 1e-4 && dr <= 1e-6, "velocity {dv:.3e} (bound 1e-4), density {dr:.3e} (bound 1e-6)");
}

/// The slab exchange of `sphgpu mpi-run` (`Backend::slab_split` / `slab_append` /
/// `slab_state` / `set_next_dt`): the CUDA backend does it on the device (kernels/exchange.cu),
/// the CPU backend through its checkpoint (`backend::slab`'s rule). From the same state both must
/// send the same records in the same (stable) order, keep the same particles, report the same
/// own maxima, and step on alike (the bounds of the reload test above).
#[test]
fn cpu_and_cuda_agree_on_the_slab_exchange() {
    use sphgpu::backend::slab::{SlabCut, SlabMode, HALO_BIT};
    let Some((mut cpu, mut gpu)) = cavity_on_both_after_5_steps() else { return };
    let mut c = cpu.checkpoint().unwrap();
    // every seventh particle is a halo copy (dropped by the migrate split)
    for id in c.id.iter_mut() {
        if *id % 7 == 0 {
            *id |= HALO_BIT;
        }
    }
    cpu.restore(&c).unwrap();
    gpu.restore(&c).unwrap();
    // rank 1 of three slabs along x, [0.3, 0.6), halo 0.1 m
    let bounds = [0.0, 0.3, 0.6, 1.0];
    let cut = |mode: SlabMode| SlabCut {
        b0: 0.3,
        b1: 0.6,
        width: 0.1,
        axis: 0,
        mode: mode as u32,
        rank: 1,
        left: 0,
        right: 2,
        nbounds: 4,
    };
    let (a, b) = (
        cpu.slab_split(&cut(SlabMode::Migrate), &bounds).unwrap(),
        gpu.slab_split(&cut(SlabMode::Migrate), &bounds).unwrap(),
    );
    assert!(a.kept > 0 && !a.left.is_empty() && !a.right.is_empty(), "the cut moves particles both ways");
    assert_eq!(a, b, "migrate split: kept count and records");
    let (ha, hb) = (
        cpu.slab_split(&cut(SlabMode::Halo), &bounds).unwrap(),
        gpu.slab_split(&cut(SlabMode::Halo), &bounds).unwrap(),
    );
    assert!(!ha.left.is_empty() && !ha.right.is_empty() && ha.kept == a.kept);
    assert_eq!(ha, hb, "halo split: records");
    // the migrants come back, the left ones as halo copies
    for be in [&mut cpu, &mut gpu] {
        be.slab_append(&a.right, false).unwrap();
        be.slab_append(&a.left, true).unwrap();
    }
    let (sa, sb) = (cpu.snapshot().unwrap(), gpu.snapshot().unwrap());
    assert_eq!(sa.id, sb.id, "ids after the appends");
    assert_eq!(sa.pos, sb.pos, "positions after the appends");
    assert_eq!(sa.len(), a.kept + (a.left.len() + a.right.len()) / sphgpu::backend::slab::record_len(2, false, false));
    // more than the GPU's buffers hold (4096): its append goes through checkpoint and reload
    for be in [&mut cpu, &mut gpu] {
        be.slab_append(&ha.left, true).unwrap();
        be.slab_append(&ha.right, true).unwrap();
    }
    // in one canonical order (id, halo bit included, then position): the GPU's reload restores,
    // and a restore puts the particles in cell order (the appended ones are not), while the CPU
    // appends in place; the next step sorts both
    let canonical = |s: &Snapshot| {
        let d = s.dim;
        let mut k: Vec<usize> = (0..s.len()).collect();
        k.sort_by_key(|&i| (s.id[i], s.pos[d * i].to_bits(), s.pos[d * i + 1].to_bits()));
        let pick = |v: &[f32]| k.iter().flat_map(|&i| v[d * i..d * (i + 1)].to_vec()).collect::<Vec<_>>();
        (k.iter().map(|&i| s.id[i]).collect::<Vec<_>>(), pick(&s.pos), pick(&s.vel))
    };
    let (sa, sb) = (cpu.snapshot().unwrap(), gpu.snapshot().unwrap());
    assert!(sa.len() > 4096, "{} particles: the capacity is passed", sa.len());
    assert_eq!(canonical(&sa), canonical(&sb), "after growing past the capacity");
    let (ma, mb) = (cpu.slab_state().unwrap(), gpu.slab_state().unwrap());
    let close = |x: f32, y: f32| (x - y).abs() <= 1e-6 * x.abs().max(y.abs());
    assert!(close(ma.u2max, mb.u2max) && close(ma.a2max, mb.a2max), "own maxima: {ma:?} against {mb:?}");
    assert_eq!((ma.t, ma.step), (mb.t, mb.step));
    for be in [&mut cpu, &mut gpu] {
        be.set_next_dt(2.5e-4).unwrap();
        assert_eq!(be.advance(f64::INFINITY, 2).unwrap(), 2);
    }
    let (ta, tb) = (cpu.time(), gpu.time());
    // the set step (2.5e-4), then the scene's fixed one (5e-4)
    assert!((ta - tb).abs() < 1e-12 && (ta - ma.t - 7.5e-4).abs() < 1e-9, "time {ta} / {tb}: the set step was taken");
    let sorted = |s: Snapshot| {
        let mut k: Vec<usize> = (0..s.len()).collect();
        k.sort_by_key(|&i| s.id[i]);
        (
            k.iter().map(|&i| s.id[i]).collect::<Vec<_>>(),
            k.iter().flat_map(|&i| s.vel[2 * i..2 * i + 2].to_vec()).collect::<Vec<_>>(),
        )
    };
    let (va, vb) = (sorted(cpu.snapshot().unwrap()), sorted(gpu.snapshot().unwrap()));
    assert_eq!(va.0, vb.0);
    let dv = common::rel_l2(&va.1, &vb.1);
    eprintln!(
        "slab exchange parity: {} kept, {} + {} words out; 2 steps after: velocity {dv:.3e}",
        a.kept,
        a.left.len(),
        a.right.len()
    );
    assert!(dv <= 1e-5, "velocity {dv:.3e} after the exchange (bound 1e-5)");
}
