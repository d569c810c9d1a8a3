//! Tait equation of state: p = B [(rho/rho0)^gamma - 1] + p_b, B = c0^2 rho0 / gamma.

/// Stiffness B = c0^2 rho0 / gamma (Pa).
pub fn tait_b(c0: f64, rho0: f64, gamma: f64) -> f64 {
    c0 * c0 * rho0 / gamma
}

/// Pressure (Pa) from density `rho`.
#[inline(always)]
pub fn pressure(rho: f32, rho0: f32, b: f32, gamma: f32, p_background: f32) -> f32 {
    let ratio = rho / rho0;
    // gamma = 7 is the common case: integer power is exact and much cheaper than powf.
    let pw = if gamma == 7.0 {
        let r2 = ratio * ratio;
        r2 * r2 * r2 * ratio
    } else if gamma == 1.0 {
        ratio
    } else {
        ratio.powf(gamma)
    };
    b * (pw - 1.0) + p_background
}

/// The inverse of [`pressure`] without the background term: rho / rho0 at Tait pressure `p`
/// (Pa) for stiffness `b` (Pa), (1 + p / B)^(1/gamma).
pub fn density_ratio(p: f64, b: f64, gamma: f64) -> f64 {
    (1.0 + p / b).powf(1.0 / gamma)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn density_ratio_inverts_the_pressure() {
        let b = tait_b(23.094, 1.0, 7.0);
        let r = density_ratio(5.333, b, 7.0);
        let p = pressure(r as f32, 1.0, b as f32, 7.0, 0.0) as f64;
        assert!((p - 5.333).abs() < 1e-4, "{p}");
        assert_eq!(density_ratio(0.0, b, 7.0), 1.0);
    }
    #[test]
    fn tait_reference_values() {
        let b = tait_b(10.0, 1000.0, 7.0) as f32;
        assert!((b - 100000.0 / 7.0).abs() < 1e-2);
        assert_eq!(pressure(1000.0, 1000.0, b, 7.0, 0.0), 0.0);
        let p = pressure(1010.0, 1000.0, b, 7.0, 5.0);
        let exact = (b as f64) * (1.01f64.powi(7) - 1.0) + 5.0;
        assert!(((p as f64) - exact).abs() < 1e-3 * exact, "{p} vs {exact}");
        // linearised: dp/drho = c0^2 at rho0
        let dp = (pressure(1000.01, 1000.0, b, 7.0, 0.0) - pressure(999.99, 1000.0, b, 7.0, 0.0)) / 0.02;
        assert!((dp - 100.0).abs() < 1.0, "dp/drho = {dp}");
        let p1 = pressure(1.02, 1.0, 3.0, 1.0, 0.0);
        assert!((p1 - 0.06).abs() < 1e-6);
    }
}
