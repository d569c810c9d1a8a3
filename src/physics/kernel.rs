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
