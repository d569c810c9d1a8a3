//! Wendland C2 kernel with support 2h (Wendland 1995; normalisation as in physics_notes (a)).
//!
//! W(q) = alpha_d (1 - q/2)^4 (2q + 1), q = r/h < 2;  alpha_2 = 7/(4 pi h^2), alpha_3 = 21/(16 pi h^3).
//! grad_i W_ij = -5 alpha_d h^-2 (1 - q/2)^3 r_ij.

use std::f64::consts::PI;

/// Normalisation alpha_d of the Wendland C2 kernel in `dim` dimensions.
pub fn norm(dim: usize, h: f64) -> f64 {
    match dim {
        2 => 7.0 / (4.0 * PI * h * h),
        3 => 21.0 / (16.0 * PI * h * h * h),
        _ => panic!("Wendland C2 normalisation is defined here for dim 2 or 3, got {dim}"),
    }
}

/// W(r) for squared distance `r2`; `inv_h` = 1/h, `norm` = alpha_d.
#[inline(always)]
pub fn w(r2: f32, inv_h: f32, norm: f32) -> f32 {
    let q = r2.sqrt() * inv_h;
    if q >= 2.0 {
        return 0.0;
    }
    let t = 1.0 - 0.5 * q;
    let t2 = t * t;
    norm * t2 * t2 * (2.0 * q + 1.0)
}

/// F(r) with grad_i W_ij = F(r) r_ij; `gfac` = -5 alpha_d / h^2. Zero outside the support.
#[inline(always)]
pub fn grad_factor(r2: f32, inv_h: f32, gfac: f32) -> f32 {
    let q = r2.sqrt() * inv_h;
    if q >= 2.0 {
        return 0.0;
    }
    let t = 1.0 - 0.5 * q;
    gfac * t * t * t
}

/// W(q) h^d in f64 (q = r/h): the same polynomial as [`w`], for set-up quadratures.
fn w_unit(dim: usize, q: f64) -> f64 {
    if q >= 2.0 {
        return 0.0;
    }
    norm(dim, 1.0) * (1.0 - 0.5 * q).powi(4) * (2.0 * q + 1.0)
}

/// Fraction of the kernel's mass beyond a plane at distance `delta` h from its centre (0.5 at
/// the centre, 0 from 2h on): the other phase's share of a particle's kernel when a flat
/// interface lies `delta` h away, in `dim` dimensions. Numerical quadrature (h = 1).
pub fn beyond_plane(dim: usize, delta: f64) -> f64 {
    let wq = |q: f64| w_unit(dim, q);
    // the kernel integrated over the plane at distance x from the centre
    let sheet = |x: f64| -> f64 {
        let rmax = (4.0 - x * x).max(0.0).sqrt();
        let n = 200;
        let hstep = rmax / n as f64;
        (0..n)
            .map(|k| {
                let y = (k as f64 + 0.5) * hstep;
                let q = (x * x + y * y).sqrt();
                // 2D: both signs of y; 3D: the ring of radius y
                if dim == 2 {
                    2.0 * wq(q)
                } else {
                    2.0 * PI * y * wq(q)
                }
            })
            .sum::<f64>()
            * hstep
    };
    let delta = delta.clamp(0.0, 2.0);
    let n = 400;
    let step = (2.0 - delta) / n as f64;
    (0..n).map(|k| sheet(delta + (k as f64 + 0.5) * step)).sum::<f64>() * step
}

/// Inverse of [`beyond_plane`] as a table: `depth[k]` is the distance (units of h) from a flat
/// interface at which the other phase holds the fraction k / (2 (len - 1)) of the kernel, k = 0
/// ..= len - 1 (fraction 0 to 1/2).
pub fn plane_depth_table(dim: usize, len: usize) -> Vec<f32> {
    let fine: Vec<(f64, f64)> = (0..=800).map(|k| 2.0 * k as f64 / 800.0).map(|d| (beyond_plane(dim, d), d)).collect();
    (0..len)
        .map(|k| {
            let f = 0.5 * k as f64 / (len - 1) as f64;
            // fine is decreasing in fraction; find the bracketing pair
            let idx = fine.iter().position(|&(fr, _)| fr <= f).unwrap_or(fine.len() - 1).max(1);
            let ((f0, d0), (f1, d1)) = (fine[idx - 1], fine[idx]);
            let t = if f0 > f1 { (f0 - f) / (f0 - f1) } else { 0.0 };
            (d0 + t * (d1 - d0)) as f32
        })
        .collect()
}

/// Entries of the distance-from-interface table of both backends (fractions 0 to 1/2 in steps of
/// 1/512); mirrors DEPTH_TABLE_LEN in kernels/common.cuh.
pub const DEPTH_TABLE_LEN: usize = 257;

/// Distance (units of h) from a flat interface for the other phase's fraction `f` of the
/// kernel, read from a [`plane_depth_table`] with linear interpolation (f clamped to [0, 1/2]).
#[inline]
pub fn depth_of(table: &[f32], f: f32) -> f32 {
    let last = (table.len() - 1) as f32;
    let u = (f.clamp(0.0, 0.5) * 2.0 * last).min(last);
    let k0 = (u as usize).min(table.len() - 2);
    let t = u - k0 as f32;
    table[k0] + t * (table[k0 + 1] - table[k0])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integral of W over the plane / space by a fine midpoint rule must be 1.
    #[test]
    fn normalised_in_2d_and_3d() {
        let h = 0.1f64;
        for dim in [2usize, 3] {
            let a = norm(dim, h) as f32;
            let n = if dim == 2 { 400 } else { 120 };
            let d = 4.0 * h / n as f64;
            let mut s = 0.0f64;
            let nz = if dim == 2 { 1 } else { n };
            for i in 0..n {
                for j in 0..n {
                    for k in 0..nz {
                        let x = -2.0 * h + (i as f64 + 0.5) * d;
                        let y = -2.0 * h + (j as f64 + 0.5) * d;
                        let z = if dim == 2 { 0.0 } else { -2.0 * h + (k as f64 + 0.5) * d };
                        let r2 = (x * x + y * y + z * z) as f32;
                        s += w(r2, (1.0 / h) as f32, a) as f64 * d.powi(dim as i32);
                    }
                }
            }
            assert!((s - 1.0).abs() < 2e-3, "dim {dim}: integral {s}");
        }
    }

    /// Half the kernel lies beyond a plane through its centre, none beyond 2h; the fraction falls
    /// monotonically, and the depth table inverts it (3D: the closed form 2 pi int_x^2 W(s) s ds
    /// of the sheet integral, integrated once more by a fine midpoint rule, at x = 0.5 h).
    #[test]
    fn beyond_plane_and_its_inverse() {
        for dim in [2usize, 3] {
            assert!((beyond_plane(dim, 0.0) - 0.5).abs() < 1e-4, "dim {dim}: {}", beyond_plane(dim, 0.0));
            assert!(beyond_plane(dim, 2.0).abs() < 1e-12);
            let f: Vec<f64> = (0..=20).map(|k| beyond_plane(dim, 0.1 * k as f64)).collect();
            assert!(f.windows(2).all(|w| w[1] < w[0]), "dim {dim}: not decreasing: {f:?}");
            let t = plane_depth_table(dim, 257);
            assert!(t[256].abs() < 1e-3 && (t[0] - 2.0).abs() < 0.05, "dim {dim}: ends {} {}", t[0], t[256]);
            for d in [0.2f64, 0.7, 1.3] {
                let back = depth_of(&t, beyond_plane(dim, d) as f32) as f64;
                assert!((back - d).abs() < 0.01, "dim {dim}: depth of {d} h read back as {back}");
            }
        }
        let wq = |q: f64| w_unit(3, q);
        let n = 4000;
        let sheet = |x: f64| {
            let st = (2.0 - x) / n as f64;
            2.0 * PI * (0..n).map(|k| x + (k as f64 + 0.5) * st).map(|s| wq(s) * s).sum::<f64>() * st
        };
        let st = 1.5 / n as f64;
        let exact: f64 = (0..n).map(|k| sheet(0.5 + (k as f64 + 0.5) * st)).sum::<f64>() * st;
        assert!((beyond_plane(3, 0.5) - exact).abs() < 1e-4, "3D at 0.5 h: {} against {exact}", beyond_plane(3, 0.5));
    }

    /// The analytic gradient matches a central difference of W.
    #[test]
    fn gradient_matches_finite_difference() {
        let h = 0.05f32;
        let a = norm(2, h as f64) as f32;
        let g = -5.0 * a / (h * h);
        for &r in &[0.01f32, 0.03, 0.05, 0.08, 0.099] {
            let e = 1e-4f32;
            let dw = (w((r + e) * (r + e), 1.0 / h, a) - w((r - e) * (r - e), 1.0 / h, a)) / (2.0 * e);
            let an = grad_factor(r * r, 1.0 / h, g) * r;
            assert!((dw - an).abs() <= 2e-3 * a / h, "r={r}: fd {dw} analytic {an}");
        }
        assert_eq!(w(0.2 * 0.2, 1.0 / h, a), 0.0);
        assert_eq!(grad_factor(0.2 * 0.2, 1.0 / h, g), 0.0);
    }
}
