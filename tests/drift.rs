//! The compensated drift (`particles.position_carry`): a step v dt below float32's spacing of a
//! coordinate is kept, not rounded away. The droplet's steps are set by the gas's sound speed
//! (sqrt(1000) times the drop's), so at 320 across a particle at 0.01 m/s moves 2e-8 m a step,
//! less than half the spacing of float32 at 0.5 m (6e-8 m): without the carry it stays put.
//!
//! The check: a periodic box of fluid on its lattice, given one uniform velocity U, translates
//! rigidly (a uniform periodic lattice feels no force, and a uniform velocity no viscous one), so
//! after N steps of dt every particle has moved by N U dt. With U dt = 1e-8 m the plain float32
//! drift leaves every particle at x >= 0.25 m where it started; the compensated one moves all of
//! them by N U dt to within a float32 spacing.

mod common;

use sphgpu::backend::BackendOptions;
use sphgpu::scene::Scene;
use sphgpu::{backend, setup, solver};

const STEPS: u64 = 2000;
const DT: f64 = 1e-6; // s
const U: [f32; 2] = [0.01, 0.004]; // m/s: 1e-8 and 4e-9 m a step

/// Displacement error |x_N - x_0 - N U dt| of every particle (m) and its starting x, by id.
fn translation_errors(opts: &BackendOptions, carry: bool) -> Vec<(f32, f64)> {
    let scene = Scene::from_toml(sphgpu::validate::analytic::TAYLOR_GREEN, "taylor_green")
        .unwrap()
        .with_overrides(&[
            "particles.resolution=32".into(),
            "particles.shifting=0".into(),
            "initial_velocity.kind=\"rest\"".into(),
            format!("time.dt={DT}"),
            format!("particles.position_carry=\"{}\"", if carry { "on" } else { "off" }),
        ])
        .unwrap();
    let mut set = setup::particles(&scene).unwrap();
    for v in set.vel.chunks_exact_mut(2) {
        v.copy_from_slice(&U);
    }
    let params = setup::params(&scene, set.len()).unwrap();
    assert_eq!(params.pos_carry, carry as u32);
    let mut be = backend::create(opts, &params, &set, solver::stepping(&scene)).unwrap();
    assert_eq!(be.advance(f64::INFINITY, STEPS).unwrap(), STEPS);
    let end = be.snapshot().unwrap().by_id();
    let l = 1.0f64; // the periodic box's side (m)
    (0..set.len())
        .map(|i| {
            let err = (0..2)
                .map(|k| {
                    let moved = end.pos[2 * i + k] as f64 - set.pos[2 * i + k] as f64;
                    let moved = moved - l * (moved / l).round(); // unwrapped across the period
                    (moved - STEPS as f64 * DT * U[k] as f64).abs()
                })
                .fold(0.0, f64::max);
            (set.pos[2 * i], err)
        })
        .collect()
}

per_backend!(steps_below_the_float32_spacing_are_kept, |o: BackendOptions| {
    let want = STEPS as f64 * DT * U[0] as f64; // 2e-5 m along x
    let with = translation_errors(&o, true);
    let worst = with.iter().map(|e| e.1).fold(0.0, f64::max);
    // a float32 spacing at 1 m is 1.2e-7 m; the rigid translation's own error is far below it
    assert!(worst < 1.2e-7, "{:?}, compensated drift: worst displacement error {worst:.2e} m of {want:.1e}", o.choice);
    let without = translation_errors(&o, false);
    // the plain drift: the particles at x >= 0.25 m (spacing >= 3e-8 m, so U dt rounds away) stayed
    let stuck = without.iter().filter(|e| e.0 >= 0.25).map(|e| e.1).fold(f64::INFINITY, f64::min);
    assert!(
        stuck > 0.99 * want,
        "{:?}, plain drift: least error {stuck:.2e} m, expected the whole {want:.1e}",
        o.choice
    );
});
