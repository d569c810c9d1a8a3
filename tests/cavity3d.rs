//! The 3D lid-driven cavity at Re = 100, reduced to 12^3 = 1728 particles and T = 8 L/U (profiles
//! averaged over t = 7 ... 8), on every backend present.
//!
//! `cases/cavity3d_re100.toml` is the unit cube, lid z = 1 moving in +x, periodic in y: its
//! steady Re 100 flow is two-dimensional, so Ghia et al. (1982) is the reference (u on the vertical
//! line, w on the horizontal line of the mid-plane y = 0.5). At 12 particles across the 3D run and
//! the 2D cavity at the same 12 across must give the same errors: measured on the CPU backend
//! RMS u / w = 0.0344 / 0.0449 in 3D against 0.0341 / 0.0454 in 2D (at T = 10: 0.0334 / 0.0392
//! against 0.0330 / 0.0424, docs/validation.md). Bounds: each RMS <= 0.05 (the 2D figure plus
//! room for float32 and thread-count differences; 12 across is coarse, the full case at 32 across
//! is bounded at 0.02), the 3D and 2D errors within 0.01 of each other, and the spanwise velocity
//! small (measured RMS v_y = 0.038 of the in-plane RMS speed; the flow is 2D).

mod common;

use sphgpu::scene::Scene;
use sphgpu::solver::RunOptions;
use sphgpu::validate::cavity::{self, Reference};

per_backend!(re100_periodic_cube_matches_ghia_and_2d, |opts: sphgpu::backend::BackendOptions| {
    let run_opts = |o: &sphgpu::backend::BackendOptions| RunOptions {
        out_dir: None,
        backend: *o,
        quiet: true,
        verbose: false,
        ..Default::default()
    };
    let scene = Scene::from_toml(include_str!("../cases/cavity3d_re100.toml"), "cavity3d_re100")
        .unwrap()
        .with_overrides(&["particles.resolution=12".into(), "time.t_end=8".into()])
        .unwrap();
    let run = cavity::run_case_against(&scene, &run_opts(&opts), 100, Reference::Ghia1982, None).unwrap();
    let e = &run.errors;
    assert_eq!(run.average.samples, 11);
    assert_eq!((e.stations_u, e.stations_v), (15, 15));
    let flat =
        Scene::default_cavity().with_overrides(&["particles.resolution=12".into(), "time.t_end=8".into()]).unwrap();
    let e2 = cavity::run_case(&flat, &run_opts(&opts), 100).unwrap().errors;
    // spanwise velocity of the last state, over the lid speed
    let s = &run.result.last;
    assert_eq!(s.len(), 1728);
    let rms = |k: usize| (s.vel.chunks(3).map(|v| (v[k] * v[k]) as f64).sum::<f64>() / s.len() as f64).sqrt();
    let vy = rms(1) / (rms(0).powi(2) + rms(2).powi(2)).sqrt();
    eprintln!(
        "3D 12^3 on {}: RMS u {:.4} w {:.4} (2D 12^2: {:.4} {:.4}); RMS v_y / RMS |(u, w)| {vy:.4}",
        run.result.summary.backend.kind, e.rms_u, e.rms_v, e2.rms_u, e2.rms_v
    );
    assert!(e.rms_u <= 0.05 && e.rms_v <= 0.05, "RMS u {:.4} w {:.4}", e.rms_u, e.rms_v);
    assert!((e.rms_u - e2.rms_u).abs() <= 0.01, "3D u {:.4} vs 2D {:.4}", e.rms_u, e2.rms_u);
    assert!((e.rms_v - e2.rms_v).abs() <= 0.01, "3D w {:.4} vs 2D v {:.4}", e.rms_v, e2.rms_v);
    assert!(vy < 0.1, "spanwise speed {vy}");
    for x in s.pos.chunks(3) {
        assert!(x.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)), "particle at {x:?}");
    }
});
