//! SPH (Shepard-normalised) interpolation of particle velocities at arbitrary points, with the
//! wall ghost images included, so values at and near walls honour the no-slip condition:
//! u(x) = sum_j V_j u_j W(x - x_j) / sum_j V_j W(x - x_j), V_j = m_j / rho_j.

use crate::backend::Snapshot;
use crate::params::Params;
use crate::physics::kernel;

/// Interpolated velocity (dim components) at each point; NaN where no particle is within 2h.
pub fn velocity_at(p: &Params, s: &Snapshot, points: &[[f64; 3]]) -> Vec<Vec<f64>> {
    let d = s.dim;
    let h = p.h as f64;
    let sup2 = (2.0 * h) * (2.0 * h);
    let norm = p.w_norm;
    let inv_h = 1.0 / p.h;
    points
        .iter()
        .map(|x| {
            let mut num = vec![0.0f64; d];
            let mut den = 0.0f64;
            // mirror masks the point needs (walls within 2h of it)
            let xf: Vec<f32> = x[..d].iter().map(|&c| c as f32).collect();
            let near = p.near_walls(&xf);
            for j in 0..s.len() {
                let vol = p.mass[s.phase[j] as usize] as f64 / s.rho[j] as f64;
                let xj = &s.pos[j * d..(j + 1) * d];
                let vj = &s.vel[j * d..(j + 1) * d];
                let mut sub = near;
                loop {
                    // sub == near first, then every subset down to 0 (the real particle)
                    if Params::valid_mirror(sub) {
                        let mut r2 = 0.0f64;
                        let mut y = [0.0f64; 3];
                        for k in 0..d {
                            y[k] = p.mirror_coord(k, sub, xj[k]) as f64;
                            r2 += (x[k] - y[k]) * (x[k] - y[k]);
                        }
                        if r2 < sup2 {
                            let w = kernel::w(r2 as f32, inv_h, norm) as f64 * vol;
                            for k in 0..d {
                                // a ghost image moves at 2 * mean wall velocity - v_j
                                let u = if sub == 0 {
                                    vj[k] as f64
                                } else {
                                    (p.twice_wall_velocity(sub, k) - vj[k]) as f64
                                };
                                num[k] += w * u;
                            }
                            den += w;
                        }
                    }
                    if sub == 0 {
                        break;
                    }
                    sub = (sub - 1) & near;
                }
            }
            if den > 0.0 {
                num.iter().map(|v| v / den).collect()
            } else {
                vec![f64::NAN; d]
            }
        })
        .collect()
}
