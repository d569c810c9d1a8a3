//! Initial particle sets built from the scene (no external case generator).
//!
//! Particles sit on a square/cubic lattice of spacing dr at cell centres (i + 1/2) dr, so the
//! mirror images across each wall continue the lattice exactly. The particle mass is
//! calibrated so that the summation density of a full-support lattice particle equals rho0
//! (m = rho0 / sum_lattice W), which starts the run at zero pressure instead of at the few-per-mille
//! lattice-sum error of the kernel.

use crate::params::{wall_bit, Params, MAX_PHASES};
use crate::physics::{eos, kernel};
use crate::scene::Scene;
use anyhow::{bail, Result};

/// Particles in a dimension-agnostic layout: component k of particle i at `pos[i * dim + k]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleSet {
    pub dim: usize,
    pub pos: Vec<f32>,
    pub vel: Vec<f32>,
    pub phase: Vec<u32>,
}

impl ParticleSet {
    pub fn len(&self) -> usize {
        self.phase.len()
    }
    pub fn is_empty(&self) -> bool {
        self.phase.is_empty()
    }
}

/// Sum of W over an infinite lattice of spacing `dr` around a lattice point (itself included).
pub fn lattice_sum(dim: usize, dr: f64, h: f64) -> f64 {
    let a = kernel::norm(dim, h) as f32;
    let n = (2.0 * h / dr).ceil() as i64 + 1;
    let mut s = 0.0f64;
    let nz = if dim == 3 { n } else { 0 };
    for i in -n..=n {
        for j in -n..=n {
            for k in -nz..=nz {
                let r2 = ((i * i + j * j + k * k) as f64 * dr * dr) as f32;
                s += kernel::w(r2, (1.0 / h) as f32, a) as f64;
            }
        }
    }
    s
}

/// Fill the scene's regions with lattice particles.
pub fn particles(scene: &Scene) -> Result<ParticleSet> {
    let d = scene.dim as usize;
    let dr = scene.spacing();
    let n: Vec<usize> = scene.domain.size.iter().map(|s| (s / dr).round() as usize).collect();
    let mut set = ParticleSet { dim: d, ..Default::default() };
    let total: usize = n.iter().product();
    set.pos.reserve(total * d);
    let nz = if d == 3 { n[2] } else { 1 };
    for k in 0..nz {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let x = [(i as f64 + 0.5) * dr, (j as f64 + 0.5) * dr, (k as f64 + 0.5) * dr];
                let phase = if scene.fill.is_empty() {
                    Some(0)
                } else {
                    // later regions win, so a droplet listed after its surroundings overrides them
                    scene.fill.iter().rev().find(|f| f.contains(&x[..d])).map(|f| f.phase)
                };
                if let Some(ph) = phase {
                    set.pos.extend(x[..d].iter().map(|&c| c as f32));
                    let u = initial_velocity(scene, &x[..d]);
                    set.vel.extend(u[..d].iter().map(|&c| c as f32));
                    set.phase.push(ph);
                }
            }
        }
    }
    if set.is_empty() {
        bail!("the scene has no fluid particles: every [[fill]] region lies outside the box or is thinner than one spacing dr = {dr}");
    }
    if set.len() > u32::MAX as usize / 2 {
        bail!("{} particles exceed this build's limit of 2^31", set.len());
    }
    Ok(set)
}

/// The scene's initial velocity at `x`.
pub fn initial_velocity(scene: &Scene, x: &[f64]) -> [f64; 3] {
    let iv = &scene.initial_velocity;
    match iv.kind.as_str() {
        "drop_mode2" => {
            let (dx, dy) = (x[0] - iv.center[0], x[1] - iv.center[1]);
            let r = (dx * dx + dy * dy).sqrt();
            if r == 0.0 {
                return [0.0; 3];
            }
            let (u0, r0) = (iv.amplitude, iv.r0);
            let e = (-r / r0).exp();
            [u0 * dx / r0 * (1.0 - dy * dy / (r0 * r)) * e, -u0 * dy / r0 * (1.0 - dx * dx / (r0 * r)) * e, 0.0]
        }
        "taylor_green" => {
            let k = 2.0 * std::f64::consts::PI / scene.domain.size[0];
            let u = iv.amplitude;
            [-u * (k * x[0]).cos() * (k * x[1]).sin(), u * (k * x[0]).sin() * (k * x[1]).cos(), 0.0]
        }
        _ => [0.0; 3],
    }
}

/// The neighbour grid's cells per support radius of a scene of `n` particles: the scene's
/// `particles.cells_per_support`, or when that is 0 (automatic) 2 from
/// [`crate::scene::AUTO_FINE_GRID_MIN_N`] particles on and 1 below.
pub fn cells_per_support(scene: &Scene, n: usize) -> u32 {
    match scene.particles.cells_per_support {
        0 if n >= crate::scene::AUTO_FINE_GRID_MIN_N => 2,
        0 => 1,
        m => m,
    }
}

/// Grid cells along x per transverse cell of a scene of `n` particles: the scene's
/// `particles.x_split`, or when that is 0 (automatic) 2 in 2D and 4 in 3D on the fine grid
/// (cells_per_support >= 2), else 1. Measured on an H100 (docs/performance.md): at 4M particles
/// in 2D s = 2 gives +8.5% / +3% particle-steps/s at h/dr 2 / 1.3 (s = 4: +7.5% / 0%, and more
/// cells to scan); in 3D s = 4 gives +13-24% at 1M and 16.8M.
pub fn x_split(scene: &Scene, n: usize) -> u32 {
    match scene.particles.x_split {
        0 if cells_per_support(scene, n) < 2 => 1,
        0 if scene.dim == 3 => 4,
        0 => 2,
        s => s,
    }
}

/// Build the constants struct for a validated scene.
pub fn params(scene: &Scene, n: usize) -> Result<Params> {
    let d = scene.dim as usize;
    let h = scene.h();
    let dr = scene.spacing();
    let support = 2.0 * h;
    let mut p = bytemuck::Zeroable::zeroed();
    let p: &mut Params = &mut p;
    p.dim = d as u32;
    p.n = n as u32;
    let mut ncell = [1u32; 3];
    // cells of at least support / m: the rows c - m ..= c + m of every axis cover the support
    let m = cells_per_support(scene, n);
    let sx = x_split(scene, n);
    let cell_t = support / m as f64;
    p.cell_div = m;
    p.cell_div_x = m * sx;
    for k in 0..d {
        // x cells are sx times narrower than the transverse ones
        let (cell, mk) = if k == 0 { (cell_t / sx as f64, m * sx) } else { (cell_t, m) };
        p.inv_cell[k] = 1.0 / cell as f32;
        p.cell_size[k] = cell as f32;
        let side = scene.domain.size[k];
        if side < 2.0 * support {
            bail!(
                "domain.size[{k}] = {side} is smaller than two kernel supports (4h = {:.4}): raise the resolution or lower h_over_dr",
                2.0 * support
            );
        }
        p.box_hi[k] = side as f32;
        if scene.is_periodic(k) {
            // cells tile the period exactly; at least 2m + 1 so the stencil never meets itself
            let n = (side / cell).floor() as u32;
            if n < 2 * mk + 1 {
                bail!(
                    "domain.size[{k}] = {side} spans fewer than three kernel supports (2h = {support:.4}) on a periodic axis: enlarge the box or raise the resolution"
                );
            }
            ncell[k] = n;
            p.inv_cell[k] = (n as f64 / side) as f32;
            p.cell_size[k] = (side / n as f64) as f32;
            p.periodic |= 1 << k;
        } else {
            ncell[k] = (side / cell).ceil() as u32;
        }
    }
    let total = ncell.iter().map(|&c| c as u64).product::<u64>();
    if total > u32::MAX as u64 / 2 {
        bail!("the grid would need {total} cells: the box is too large for the smoothing length");
    }
    p.ncell = ncell;
    p.ncell_total = total as u32;
    for k in d..3 {
        p.inv_cell[k] = 1.0 / cell_t as f32;
        p.cell_size[k] = cell_t as f32;
    }
    // (CLIP_PAD * (cell_x * sx): for sx = 1 exactly the padding of the grid without the split)
    p.clip_pad_x = crate::backend::cpu::CLIP_PAD * (p.cell_size[0] * sx as f32);
    for k in 0..d {
        if !scene.is_periodic(k) {
            p.walls |= wall_bit(k, false) | wall_bit(k, true);
        }
    }
    p.nphase = scene.phases.len() as u32;
    p.h = h as f32;
    p.support = support as f32;
    let a = kernel::norm(d, h);
    p.w_norm = a as f32;
    p.gfac = (-5.0 * a / (h * h)) as f32;
    p.eta2 = ((0.01 * h) * (0.01 * h)) as f32;
    p.p_background = scene.eos.background_pressure as f32;
    p.gamma = scene.eos.gamma as f32;
    for (k, g) in scene.gravity.iter().enumerate() {
        p.gravity[k] = *g as f32;
    }
    for (w, (_, v)) in scene.domain.wall_velocity.ordered().iter().enumerate() {
        for (k, x) in v.iter().enumerate() {
            p.wall_vel[w][k] = *x as f32;
        }
    }
    let sigma0 = lattice_sum(d, dr, h);
    let b = scene.stiffness() as f32;
    for (i, ph) in scene.phases.iter().enumerate().take(MAX_PHASES) {
        p.rho0[i] = ph.density as f32;
        // the Tait density of the phase's start pressure (rho0 at 0 Pa) on the full lattice
        let start = eos::density_ratio(ph.initial_pressure, b as f64, scene.eos.gamma);
        p.mass[i] = (ph.density * start / sigma0) as f32;
        p.mu[i] = ph.viscosity as f32;
        p.eos_b[i] = b;
    }
    p.st_coef = scene.surface_tension.coefficient as f32;
    p.shift_a = scene.particles.shifting as f32;
    p.shift_pt = scene.particles.transport_pressure as f32;
    p.clamp_negative = scene.eos.clamp_negative as u32;
    p.visc_form = (scene.viscous_term == "monaghan") as u32;
    // threshold of a reliable interface normal, |grad c| > 0.01 / h (pysph's examples; notes (c))
    p.st_eps = (0.01 / h) as f32;
    p.st_curvature = if scene.surface_tension.coefficient > 0.0 {
        // every name of scene::CURVATURES (the scene's validation refuses others)
        match scene.surface_tension.curvature.as_str() {
            "particle" => 0,
            "interface" => Params::CURV_INTERFACE,
            "interface_mean" => Params::CURV_INTERFACE | Params::CURV_MEAN,
            "tangent" => Params::CURV_TANGENT,
            "tangent_mean" => Params::CURV_TANGENT | Params::CURV_MEAN,
            other => bail!("surface_tension.curvature = \"{other}\": not one of {:?}", crate::scene::CURVATURES),
        }
    } else {
        0
    };
    p.density_form = (scene.density == "continuity") as u32;
    p.density_resum = if scene.density == "continuity" { scene.density_resum } else { 0 };
    p.pos_carry = scene.position_carry() as u32;
    Ok(*p)
}

/// Grid sequencing (`sphgpu validate CASE --init-from DIR`): the velocity at each of `targets`
/// interpolated from another particle set of the same box, `pos` / `vel` (component k of
/// particle i at `[i * dim + k]`, m and m/s) of smoothing length `h` (m): the Shepard-normalised
/// kernel sum u(x) = sum_j u_j W(|x - x_j|, h) / sum_j W(|x - x_j|, h) over the source particles
/// within the support 2h. The sum reproduces a constant field exactly and, where the sources sit
/// on a full lattice, a linear one too; near a wall it is one-sided, so there it smooths the
/// boundary layer over 2h of the source. An error names a target with no source in its support.
pub fn interpolate_velocity(dim: usize, pos: &[f32], vel: &[f32], h: f64, targets: &[f32]) -> Result<Vec<f32>> {
    use rayon::prelude::*;
    if !(dim == 2 || dim == 3) || pos.len() != vel.len() || pos.len() % dim != 0 || targets.len() % dim != 0 {
        bail!("interpolate_velocity: positions and velocities must hold dim = 2 or 3 components per particle");
    }
    if pos.is_empty() {
        bail!("interpolate_velocity: the source holds no particles");
    }
    if !(h > 0.0 && h.is_finite()) {
        bail!("interpolate_velocity: the source's smoothing length must be positive (m), not {h}");
    }
    // cells of one support (2h) over the sources' bounding box: the 3^dim cells around a target's
    // cell hold every source within 2h of it
    let cell = 2.0 * h;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pos.chunks_exact(dim) {
        for k in 0..dim {
            lo[k] = lo[k].min(p[k] as f64);
            hi[k] = hi[k].max(p[k] as f64);
        }
    }
    let mut nc = [1usize; 3];
    for k in 0..dim {
        nc[k] = (((hi[k] - lo[k]) / cell).floor() as usize + 1).min(1 << 20);
    }
    let cell_of = |x: &[f32], k: usize| -> i64 { ((x[k] as f64 - lo[k]) / cell).floor() as i64 };
    let flat = |c: [i64; 3]| -> usize { (c[0] as usize) + nc[0] * ((c[1] as usize) + nc[1] * c[2] as usize) };
    let clamp = |c: i64, k: usize| c.clamp(0, nc[k] as i64 - 1);
    let key: Vec<usize> = pos
        .chunks_exact(dim)
        .map(|p| {
            let mut c = [0i64; 3];
            for k in 0..dim {
                c[k] = clamp(cell_of(p, k), k);
            }
            flat(c)
        })
        .collect();
    let (start, order) = crate::backend::counting_sort(&key, nc[0] * nc[1] * nc[2]);
    let a = kernel::norm(dim, h) as f32;
    let inv_h = (1.0 / h) as f32;
    let support2 = (cell * cell) as f32;
    let out: Vec<Result<Vec<f32>>> = targets
        .par_chunks_exact(dim)
        .map(|x| {
            let mut c0 = [0i64; 3];
            for k in 0..dim {
                c0[k] = cell_of(x, k);
            }
            let (mut sw, mut su) = (0.0f64, [0.0f64; 3]);
            let reach = |k: usize| if k < dim { -1..=1 } else { 0..=0 };
            for dz in reach(2) {
                for dy in reach(1) {
                    for dx in reach(0) {
                        let c = [c0[0] + dx, c0[1] + dy, c0[2] + dz];
                        if (0..dim).any(|k| c[k] < 0 || c[k] >= nc[k] as i64) {
                            continue;
                        }
                        let f = flat(c);
                        for &j in &order[start[f]..start[f + 1]] {
                            let p = &pos[j * dim..j * dim + dim];
                            let r2: f32 = (0..dim).map(|k| (x[k] - p[k]) * (x[k] - p[k])).sum();
                            if r2 < support2 {
                                let w = kernel::w(r2, inv_h, a) as f64;
                                sw += w;
                                for k in 0..dim {
                                    su[k] += w * vel[j * dim + k] as f64;
                                }
                            }
                        }
                    }
                }
            }
            if !(sw > 0.0) {
                bail!(
                    "no source particle within 2h = {cell:.4e} m of the particle at ({}): the source run does not cover this scene's box",
                    x.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(", ")
                );
            }
            Ok((0..dim).map(|k| (su[k] / sw) as f32).collect())
        })
        .collect();
    let mut v = Vec::with_capacity(targets.len());
    for r in out {
        v.extend(r?);
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn lattice_sum_is_close_to_inverse_cell_volume() {
        let dr = 0.01;
        for (dim, tol) in [(2usize, 5e-3), (3, 5e-3)] {
            let s = lattice_sum(dim, dr, 2.0 * dr) * dr.powi(dim as i32);
            assert!((s - 1.0).abs() < tol, "dim {dim}: {s}");
        }
    }
    #[test]
    fn cavity_particles_and_params() {
        let s = crate::scene::Scene::default_cavity();
        let set = particles(&s).unwrap();
        assert_eq!(set.len(), 4096);
        let p = params(&s, set.len()).unwrap();
        assert_eq!(p.ncell, [16, 16, 1]);
        assert_eq!(p.wall_vel[3], [1.0, 0.0, 0.0]);
        assert_eq!(p.walls, 0b1111);
    }
    /// A lattice of spacing dr over the unit box, at cell centres, and each point's field value.
    fn lattice(dim: usize, n: usize, f: impl Fn(&[f32]) -> [f32; 3]) -> (Vec<f32>, Vec<f32>) {
        let dr = 1.0 / n as f32;
        let (mut pos, mut vel) = (Vec::new(), Vec::new());
        let nz = if dim == 3 { n } else { 1 };
        for k in 0..nz {
            for j in 0..n {
                for i in 0..n {
                    let x = [(i as f32 + 0.5) * dr, (j as f32 + 0.5) * dr, (k as f32 + 0.5) * dr];
                    pos.extend_from_slice(&x[..dim]);
                    vel.extend_from_slice(&f(&x[..dim])[..dim]);
                }
            }
        }
        (pos, vel)
    }
    #[test]
    fn interpolation_keeps_a_constant_field_and_a_linear_one_away_from_the_walls() {
        for dim in [2usize, 3] {
            let nc = if dim == 2 { 32 } else { 12 };
            let h = 2.0 / nc as f64;
            let (pos, vel) = lattice(dim, nc, |_| [0.3, -1.25, 0.5]);
            let (fine, _) = lattice(dim, 2 * nc + 1, |_| [0.0; 3]);
            let v = interpolate_velocity(dim, &pos, &vel, h, &fine).unwrap();
            for (i, u) in v.chunks_exact(dim).enumerate() {
                for (k, want) in [0.3f32, -1.25, 0.5][..dim].iter().enumerate() {
                    assert!((u[k] - want).abs() < 1e-5, "dim {dim}, target {i}: {u:?}");
                }
            }
            // a linear field (solid-body rotation about the box centre): exact where the
            // support lies inside the box, by the lattice's symmetry about each target
            let rot = |x: &[f32]| [-(x[1] - 0.5), x[0] - 0.5, 0.0];
            let (pos, vel) = lattice(dim, nc, rot);
            let v = interpolate_velocity(dim, &pos, &vel, h, &fine).unwrap();
            let mut inside = 0;
            for (x, u) in fine.chunks_exact(dim).zip(v.chunks_exact(dim)) {
                if x.iter().all(|&c| c as f64 > 2.0 * h && (c as f64) < 1.0 - 2.0 * h) {
                    let w = rot(x);
                    assert!(
                        (u[0] - w[0]).abs() < 2e-3 * h as f32 && (u[1] - w[1]).abs() < 2e-3 * h as f32,
                        "{x:?}: {u:?}"
                    );
                    inside += 1;
                }
            }
            assert!(inside > 100, "dim {dim}: {inside} interior targets");
        }
    }
    #[test]
    fn interpolation_onto_a_finer_lattice_converges_for_a_smooth_field() {
        // the cavity-like field u = (sin(pi x) cos(pi y), -cos(pi x) sin(pi y)), zero normal
        // velocity on the walls: the interior error must fall as the source is refined
        let f = |x: &[f32]| {
            let (px, py) = (std::f32::consts::PI * x[0], std::f32::consts::PI * x[1]);
            [px.sin() * py.cos(), -px.cos() * py.sin(), 0.0]
        };
        let (fine, _) = lattice(2, 128, |_| [0.0; 3]);
        let err = |nc: usize| {
            let (pos, vel) = lattice(2, nc, f);
            let h = 2.0 / nc as f64;
            let v = interpolate_velocity(2, &pos, &vel, h, &fine).unwrap();
            let mut e: f64 = 0.0;
            for (x, u) in fine.chunks_exact(2).zip(v.chunks_exact(2)) {
                if x.iter().all(|&c| c > 0.25 && c < 0.75) {
                    let w = f(x);
                    e = e.max(((u[0] - w[0]).abs().max((u[1] - w[1]).abs())) as f64);
                }
            }
            e
        };
        let (e16, e32) = (err(16), err(32));
        // the kernel sum smooths at second order: the error falls about 4-fold per halving of h
        assert!(e16 < 0.05 && e32 < 0.25 * e16 * 1.3, "max interior error {e16:.3e} (16 across), {e32:.3e} (32)");
    }
    #[test]
    fn interpolation_names_a_target_the_source_does_not_cover() {
        let (pos, vel) = lattice(2, 8, |_| [1.0, 0.0, 0.0]);
        let e = interpolate_velocity(2, &pos, &vel, 0.25, &[5.0, 5.0]).unwrap_err().to_string();
        assert!(e.contains("no source particle") && e.contains("5.0000, 5.0000"), "{e}");
        assert!(interpolate_velocity(2, &pos, &vel[..4], 0.25, &[0.5, 0.5]).is_err());
        assert!(interpolate_velocity(2, &pos, &vel, 0.0, &[0.5, 0.5]).is_err());
    }
}
