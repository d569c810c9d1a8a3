//! Diagnostic: the net surface-tension force on the upper half of a drop at rest must be 2 sigma
//! (per unit depth, pointing down): prints it for a few resolutions. Extra arguments are scene
//! overrides, e.g. `surface_tension.curvature=\"interface\"`.
use sphgpu::backend::{BackendChoice, BackendOptions};
fn main() {
    let extra: Vec<String> = std::env::args().skip(1).collect();
    let list = std::env::var("CSF_RES").unwrap_or_else(|_| "40,60,80,120".into());
    for res in list.split(',').map(|s| s.trim().parse::<u32>().expect("CSF_RES: comma-separated particle counts")) {
        let mut sets = vec!["initial_velocity.kind=\"rest\"".to_string()];
        sets.extend(extra.iter().cloned());
        let scene = sphgpu::validate::droplet::scene(1.0, res, 1.0).unwrap().with_overrides(&sets).unwrap();
        let set = sphgpu::setup::particles(&scene).unwrap();
        let p = sphgpu::setup::params(&scene, set.len()).unwrap();
        let opts = BackendOptions { choice: BackendChoice::Cpu, ..Default::default() };
        let mut be = sphgpu::solver::build(&scene, &opts).unwrap();
        let c = be.checkpoint().unwrap();
        let (mut fy, mut fy_gas) = (0.0f64, 0.0f64);
        for i in 0..c.id.len() {
            let y = c.pos[2 * i + 1] as f64;
            if y > 0.5 {
                let ph = c.phase[i] as usize;
                let f = p.mass[ph] as f64 * c.acc[2 * i + 1] as f64;
                if ph == 1 {
                    fy += f
                } else {
                    fy_gas += f
                }
            }
        }
        println!("res {res}: net force on the upper half: drop {fy:.4}, gas {fy_gas:.4} (expected -2 sigma = -2)");
    }
}
