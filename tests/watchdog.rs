//! The watchdog stops a failing run with a diagnosis instead of writing garbage: the cavity at
//! 24 x 24 with a fixed dt of 8x the stability limit fails (density deviation, measured at step
//! ~30-100 on the CPU), while 0.5x runs to the end; the failure names the mode, the step, the
//! worst particle, and writes the failing state and the diagnostics so far.

mod common;

use sphgpu::backend::BackendChoice;
use sphgpu::solver::{self, watchdog::RunFailure, RunOptions};
use sphgpu::stability::{point, StabilityConfig};

#[test]
fn too_large_a_step_fails_with_a_named_mode_and_a_small_one_does_not() {
    let b = common::backend(BackendChoice::Cpu).unwrap();
    let cfg = StabilityConfig {
        dt_factors: vec![],
        c_over_u: vec![],
        reynolds: vec![],
        resolutions: vec![],
        t_end: 1.0,
        shifting: 0.0,
        backend: b,
    };
    let bad = point(&cfg, 100.0, 24, 10.0, 8.0).unwrap();
    assert_ne!(bad.outcome, "stable");
    assert!(bad.failed_step.is_some_and(|s| s > 0 && s < 1000), "{bad:?}");
    let good = point(&cfg, 100.0, 24, 10.0, 0.5).unwrap();
    assert_eq!(good.outcome, "stable", "{good:?}");
    assert!(good.max_density_dev < 0.05, "{good:?}");
}

#[test]
fn failure_message_names_mode_step_and_worst_particle_and_keeps_the_state() {
    let b = common::backend(BackendChoice::Cpu).unwrap();
    let dir = std::env::temp_dir().join(format!("sphgpu-watchdog-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scene = sphgpu::scene::Scene::default_cavity()
        .with_overrides(&["particles.resolution=24".into(), "time.dt=0.02".into(), "time.unchecked_dt=true".into()])
        .unwrap();
    let e =
        solver::run(&scene, &RunOptions { out_dir: Some(dir.clone()), backend: b, quiet: true, ..Default::default() })
            .err()
            .expect("dt = 0.02 s (~11x the limit) must fail");
    let f = e.downcast_ref::<RunFailure>().expect("a RunFailure");
    let msg = f.to_string();
    assert!(
        msg.contains(&format!("step {}", f.step)) && msg.contains(f.mode.name()) && msg.contains("worst particle id"),
        "{msg}"
    );
    // a time-step failure names the time-step remedies, not shifting
    assert!(msg.ends_with("Lower time.dt or time.cfl, or raise eos.sound_speed"), "{msg}");
    // a density failure's worst particle is the one whose deviation tripped it: its rho/rho0
    // is 1 -+ the deviation the message gives
    if f.mode == sphgpu::solver::watchdog::Mode::DensityDeviation {
        let num = |after: &str, until: char| -> f64 {
            let rest = &msg[msg.find(after).unwrap_or_else(|| panic!("`{after}` in {msg}")) + after.len()..];
            rest[..rest.find(until).unwrap()].trim().parse().unwrap()
        };
        let dev = num("density deviates ", '%') / 100.0;
        let ratio = num("at the worst particle rho/rho0 = ", ',');
        assert!(((ratio - 1.0).abs() - dev).abs() < 2e-3, "rho/rho0 {ratio} against the deviation {dev}: {msg}");
        assert!(msg.contains(if ratio < 1.0 { "rarefaction" } else { "compression" }), "{msg}");
    }
    assert!(dir.join("failed_state.vtu").exists() && dir.join("diagnostics.csv").exists());
    // the last good state is a restart point, earlier than the failure
    assert!(msg.contains("the last good state"), "{msg}");
    let (ck, _) = sphgpu::output::checkpoint::read(&dir.join("checkpoint.bin")).unwrap();
    assert!(ck.t < f.t && ck.pos.iter().all(|x| x.is_finite()), "last good t = {} vs failure t = {}", ck.t, f.t);
    let _ = std::fs::remove_dir_all(dir);
}

per_backend!(neighbour_counts_measure_the_support, |opts: sphgpu::backend::BackendOptions| {
    // a box-filling lattice with mirror ghosts: every particle sees the full support (45 lattice
    // points lie inside 2h at h/dr = 2 in 2D, 4 more on its rim, in or out by float rounding), at
    // t = 0, and within a few of it while the flow runs
    let scene = sphgpu::scene::Scene::default_cavity().with_overrides(&["particles.resolution=24".into()]).unwrap();
    let mut be = solver::build(&scene, &opts).unwrap();
    let d0 = be.diagnostics().unwrap();
    assert!(d0.neighbours_min.count >= 45 && d0.neighbours_max.count <= 49, "{d0:?}");
    be.advance(0.5, u64::MAX).unwrap();
    let d = be.diagnostics().unwrap();
    eprintln!(
        "cavity 24^2 at t = 0.5 on {:?}: neighbours {}..{}",
        opts.choice, d.neighbours_min.count, d.neighbours_max.count
    );
    assert!(d.neighbours_min.count >= 30 && d.neighbours_max.count <= 60, "{d:?}");
    // a half-filled tank: surface particles see about half a support; a free surface is not a
    // void, so the run must not stop
    let tank = sphgpu::scene::Scene::from_toml(
        "version = 1\nname = \"tank\"\ndim = 2\ngravity = [0.0, -1.0]\n[domain]\nsize = [1.0, 1.0]\n\
         [particles]\nresolution = 24\nh_over_dr = 2.0\n[[phase]]\ndensity = 1.0\nviscosity = 0.05\n\
         [[fill]]\nphase = 0\nmin = [0.0, 0.0]\nmax = [1.0, 0.5]\n[eos]\nsound_speed = 20.0\n\
         [time]\nt_end = 0.3\n[output]\ninterval = 0.1\nvtk = false\n",
        "tank",
    )
    .unwrap();
    let mut be = solver::build(&tank, &opts).unwrap();
    let d0 = be.diagnostics().unwrap();
    assert!(d0.neighbours_min.count < 30, "surface particles: {d0:?}");
    let r = solver::run(&tank, &RunOptions { backend: opts, quiet: true, ..Default::default() });
    assert!(r.is_ok(), "{:?}", r.err());
});

#[test]
fn droplet_map_point_fails_by_density_deviation_at_8x_its_step() {
    // density ratio 1000 at 24^2 over a quarter Lamb period: the solver's own step and 4x hold,
    // 8x fails within ~60 steps (measured at step 58 on the CPU)
    let b = common::backend(BackendChoice::Cpu).unwrap();
    let ok = sphgpu::stability::droplet_point(&b, 1000.0, 24, 1.0, 0.25).unwrap();
    assert_eq!(ok.outcome, "stable", "{ok:?}");
    assert!(ok.max_density_dev < 0.1, "{ok:?}"); // measured 0.070 (the interface at 24^2)
    let bad = sphgpu::stability::droplet_point(&b, 1000.0, 24, 8.0, 0.25).unwrap();
    assert_eq!(bad.outcome, "density deviation", "{bad:?}");
    assert!(bad.failed_step.is_some_and(|s| s < 200), "{bad:?}");
}
