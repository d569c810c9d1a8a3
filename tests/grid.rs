//! The neighbour grid's cells per support radius (particles.cells_per_support = m) and its x
//! split (particles.x_split = s: x cells s times narrower) change the order of the sums, not the
//! physics: after one step of the same scene, m = 1 (the paper's 2h cells), 2 and 3, and m = 1
//! and 2 with s = 2 and 4, see the same neighbour counts (fewest and most, with the particles that have
//! them) and agree in velocity and density to float32 round-off. Walls with a moving lid (2D),
//! a doubly periodic box (Taylor-Green), and the 3D cube with a periodic axis, on every backend
//! present. Measured on the CPU (relative L2 after one step from a flowed state): velocity
//! 1e-8..2e-7 and density 8e-8 in 2D, 3e-6 and 4e-7 in 3D (sums of ~270 terms in another order);
//! bounds 2e-5 and 2e-6, and each particle's density within 1e-5, below what one neighbour
//! missed inside q < 1.8 would change.

mod common;

use sphgpu::backend::{BackendOptions, Checkpoint, Diagnostics, Snapshot};
use sphgpu::scene::Scene;
use std::path::Path;

/// One step with m cells per support and x split sx from the state `c` (the same for every grid).
fn one_step(scene: &Scene, m: u32, sx: u32, c: &Checkpoint, opts: &BackendOptions) -> (Snapshot, Diagnostics) {
    let s =
        scene.with_overrides(&[format!("particles.cells_per_support={m}"), format!("particles.x_split={sx}")]).unwrap();
    let mut be = sphgpu::solver::build(&s, opts).unwrap();
    be.restore(c).unwrap();
    assert_eq!(be.advance(f64::INFINITY, 1).unwrap(), 1);
    let d = be.diagnostics().unwrap();
    (be.snapshot().unwrap().by_id(), d)
}

/// Run `warm` steps with m = 1, then compare one more step for every other grid with m = 1, s = 1.
fn same_physics_for_every_m(scene: &Scene, warm: u64, opts: &BackendOptions, what: &str) {
    let mut be = sphgpu::solver::build(scene, opts).unwrap();
    assert_eq!(be.advance(f64::INFINITY, warm).unwrap(), warm);
    let c = be.checkpoint().unwrap();
    drop(be);
    let (a, da) = one_step(scene, 1, 1, &c, opts);
    for (m, sx) in [(2, 1), (3, 1), (1, 4), (2, 2), (2, 4)] {
        let (b, db) = one_step(scene, m, sx, &c, opts);
        assert_eq!(a.len(), b.len());
        let dv = common::rel_l2(&a.vel, &b.vel);
        let dr = common::rel_l2(&a.rho, &b.rho);
        // the largest change of one particle's density: a neighbour missed inside q < 1.8 costs
        // more than 1e-5 of it
        let worst = a.rho.iter().zip(&b.rho).map(|(x, y)| ((x - y) / x).abs()).fold(0.0f32, f32::max);
        eprintln!(
            "{what}: m = {m}, s = {sx} against m = 1: rel L2 velocity {dv:.2e}, density {dr:.2e}, worst density {worst:.2e}"
        );
        assert!(
            dv < 2e-5 && dr < 2e-6 && worst < 1e-5,
            "{what}, m = {m}, s = {sx}: velocity {dv:.3e}, density {dr:.3e}, worst {worst:.3e}"
        );
        assert_eq!(da.neighbours_min.count, db.neighbours_min.count, "{what}, m = {m}, s = {sx}: fewest neighbours");
        assert_eq!(da.neighbours_max.count, db.neighbours_max.count, "{what}, m = {m}, s = {sx}: most neighbours");
    }
}

per_backend!(cells_per_support_changes_no_physics, |opts: BackendOptions| {
    // each scene after some steps of flow, so the lattice is no longer uniform
    let cavity =
        Scene::default_cavity().with_overrides(&["time.dt=5e-4".into(), "particles.resolution=40".into()]).unwrap();
    same_physics_for_every_m(&cavity, 100, &opts, "2D cavity");
    let tg = Scene::load(Path::new("cases/taylor_green.toml"))
        .unwrap()
        .with_overrides(&["particles.resolution=32".into(), "time.dt=1e-4".into()])
        .unwrap();
    same_physics_for_every_m(&tg, 50, &opts, "Taylor-Green (periodic)");
    let cube = Scene::load(Path::new("cases/cavity3d_re100.toml"))
        .unwrap()
        .with_overrides(&["particles.resolution=14".into(), "time.dt=1e-4".into()])
        .unwrap();
    same_physics_for_every_m(&cube, 50, &opts, "3D cube (y periodic)");
});
