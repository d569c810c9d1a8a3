//! Cheap analytic flows on every backend present, at CI size:
//! - Poiseuille between plates, 32 particles across: steady-profile L2 error <= 1% of u_max
//!   (the target; measured 0.40% on the CPU backend, docs/validation.md), and the
//!   transient at t = 0.05 s against the series solution <= 1% (measured 0.15% on the CPU).
//! - Taylor-Green vortex, 32 x 32, Re = 100, with particle shifting: energy decay rate (fit over
//!   t >= 0.4 s) within 5% (measured 3.9% on the CPU; 0.79% at 64 x 64, where
//!   `sphgpu validate taylor-green` asserts the 2% target).

mod common;

use sphgpu::solver::RunOptions;
use sphgpu::validate::analytic;

per_backend!(poiseuille_profile, |opts| {
    let r = analytic::poiseuille(
        32,
        &[],
        &RunOptions { out_dir: None, backend: opts, quiet: true, verbose: false, ..Default::default() },
    )
    .unwrap();
    let transient = r.details[0].1;
    eprintln!("poiseuille 32 on {}: steady L2 {:.3e}, transient L2 {:.3e}", r.backend, r.error, transient);
    assert!(r.error <= 0.01, "steady L2 error {:.3e}", r.error);
    assert!(transient <= 0.01, "transient L2 error {transient:.3e}");
});

per_backend!(taylor_green_decay, |opts| {
    let r = analytic::taylor_green(
        32,
        &[],
        &RunOptions { out_dir: None, backend: opts, quiet: true, verbose: false, ..Default::default() },
    )
    .unwrap();
    eprintln!("taylor-green 32 on {}: decay-rate error {:.3e}, details {:?}", r.backend, r.error, r.details);
    assert!(r.error <= 0.05, "decay-rate error {:.3e}", r.error);
});

// Hydrostatic tank, 32 across: pressure gradient within 1% of -rho g (measured 0.34% on the CPU;
// the wall ghosts carry the hydrostatic pressure correction), and the tank at rest: largest
// speed below 1e-3 sqrt(g H) after 3 s (measured 1.4e-4).
per_backend!(hydrostatic_tank, |opts| {
    let r =
        analytic::hydrostatic(32, &[], &RunOptions { out_dir: None, backend: opts, quiet: true, ..Default::default() })
            .unwrap();
    eprintln!("hydrostatic 32 on {}: gradient error {:.3e}, details {:?}", r.backend, r.error, r.details);
    assert!(r.error <= 0.01, "pressure-gradient error {:.3e}", r.error);
    assert!(r.details[2].1 < 1e-3, "residual speed {:.3e} sqrt(gH)", r.details[2].1);
});

// `density = "continuity"` (re-summed every 32 steps, the default): the wall-bounded analytic
// cases keep their bounds (measured on the CPU: Poiseuille steady L2 3.96e-3 as with the
// summation; hydrostatic gradient error 6.0e-3 against the summation's 3.41e-3, the ghosts'
// hydrostatic correction unchanged).
per_backend!(poiseuille_and_hydrostatic_with_the_continuity_density, |opts| {
    let sets = ["density=\"continuity\"".to_string()];
    let o = RunOptions { out_dir: None, backend: opts, quiet: true, ..Default::default() };
    let p = analytic::poiseuille(32, &sets, &o).unwrap();
    let h = analytic::hydrostatic(32, &sets, &o).unwrap();
    eprintln!(
        "continuity on {}: poiseuille steady L2 {:.3e}, hydrostatic gradient {:.3e}",
        p.backend, p.error, h.error
    );
    assert!(
        p.error <= 0.01 && p.details[0].1 <= 0.01,
        "poiseuille steady {:.3e}, transient {:.3e}",
        p.error,
        p.details[0].1
    );
    assert!(h.error <= 0.01, "pressure-gradient error {:.3e}", h.error);
    assert!(h.details[2].1 < 1e-3, "residual speed {:.3e} sqrt(gH)", h.details[2].1);
});
