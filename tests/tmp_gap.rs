mod common;
use sphgpu::scene::Scene;
#[test]
fn gap() {
    for sets in [
        vec!["density=\"continuity\"", "particles.shifting=6"],
        vec!["density=\"continuity\"", "particles.shifting=6", "density_resum=0"],
        vec!["density=\"continuity\""],
        vec!["density=\"continuity\"", "density_resum=0"],
    ] {
        let ov: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let scene = Scene::default_cavity().with_overrides(&ov).unwrap();
        let opts = common::backend(sphgpu::backend::BackendChoice::Cpu).unwrap();
        let mut be = sphgpu::solver::build(&scene, &opts).unwrap();
        assert_eq!(be.advance(f64::INFINITY, 2000).unwrap(), 2000);
        let s = be.snapshot().unwrap().by_id();
        let set = sphgpu::setup::ParticleSet { dim: 2, pos: s.pos.clone(), vel: s.vel.clone(), phase: s.phase.clone() };
        let sum_scene = Scene::default_cavity();
        let params = sphgpu::setup::params(&sum_scene, set.len()).unwrap();
        let mut sum_be = sphgpu::backend::create(&opts, &params, &set, sphgpu::solver::stepping(&sum_scene)).unwrap();
        let sum = sum_be.snapshot().unwrap().by_id();
        let gap = s.rho.iter().zip(&sum.rho).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        let mean = s.rho.iter().zip(&sum.rho).map(|(a, b)| (a - b).abs() as f64).sum::<f64>() / s.len() as f64;
        eprintln!("{sets:?}: t = {:.3}: max gap {gap:.3e}, mean {mean:.3e}", s.time);
    }
}
