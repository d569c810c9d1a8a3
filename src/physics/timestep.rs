//! Time-step limits (physics_notes (d)): acoustic CFL, viscous diffusion and body force.
//!
//! dt = min{ C_cfl h / (c0 + |u|max),  C_visc h^2 / nu_max,  C_force sqrt(h / |a|max),
//!           0.25 sqrt(rho_min h^3 / (2 pi sigma)) },
//! with C_cfl = 0.25, C_visc = 0.125, C_force = 0.25 by default; the last (surface tension,
//! Morris 2000 / Adami 2010) only with surface tension.

/// Safety factors of the three limits.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    pub cfl: f64,
    pub viscous: f64,
    pub force: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits { cfl: 0.25, viscous: 0.125, force: 0.25 }
    }
}

/// The three candidate time steps (s) and their minimum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidates {
    pub acoustic: f64,
    pub viscous: f64,
    pub force: f64,
}

impl Candidates {
    pub fn min(&self) -> f64 {
        self.acoustic.min(self.viscous).min(self.force)
    }
    /// The name of the binding limit.
    pub fn binding(&self) -> &'static str {
        let m = self.min();
        if m == self.acoustic {
            "acoustic (CFL)"
        } else if m == self.viscous {
            "viscous"
        } else {
            "force or surface-tension"
        }
    }
}

/// Surface-tension (capillary wave) limit 0.25 sqrt(rho_min h^3 / (2 pi sigma)); infinite for sigma = 0.
pub fn surface_tension_limit(h: f64, rho_min: f64, sigma: f64) -> f64 {
    if sigma > 0.0 {
        0.25 * (rho_min * h * h * h / (2.0 * std::f64::consts::PI * sigma)).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Candidate steps for smoothing length `h`, sound speed `c0`, largest speed `umax`, largest
/// kinematic viscosity `nu_max` and largest acceleration `amax`.
pub fn candidates(lim: &Limits, h: f64, c0: f64, umax: f64, nu_max: f64, amax: f64) -> Candidates {
    Candidates {
        acoustic: lim.cfl * h / (c0 + umax),
        viscous: if nu_max > 0.0 { lim.viscous * h * h / nu_max } else { f64::INFINITY },
        force: if amax > 0.0 { lim.force * (h / amax).sqrt() } else { f64::INFINITY },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn limits() {
        let c = candidates(&Limits::default(), 0.03125, 10.0, 1.0, 0.01, 0.0);
        assert!((c.acoustic - 0.25 * 0.03125 / 11.0).abs() < 1e-12);
        assert!((c.viscous - 0.125 * 0.03125f64.powi(2) / 0.01).abs() < 1e-12);
        assert!(c.force.is_infinite());
        assert_eq!(c.binding(), "acoustic (CFL)");
    }
}
