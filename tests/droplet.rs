//! Oscillating droplet (density ratio 1000, viscosity ratio 100, CSF surface tension) at reduced
//! resolution for CI: 40 x 40 particles (R = 7.5 dr, a third of the paper's 120 x 120),
//! sigma = 1 N/m, 2.5 Lamb periods, on every backend present.
//!
//! Reference: the viscous mode-2 normal mode (`droplet::viscous_mode`), whose period is 7.9%
//! longer than Lamb's at this case's Ohnesorge number 0.235, of the drop as built
//! (`droplet::drop_radius`: the 172 lattice particles inside R hold 2.7% less area than pi R^2
//! at this size, so its periods are 2.0% shorter than the nominal drop's). Two estimators, both regression
//! bands of +- 3 points round their measured values at this under-resolved size (the drop's
//! radius is 3.75 smoothing lengths): room for float32 and reduction-order differences between
//! backends.
//! - The validation's verdict since session 29: the period of the linear drop of the same start
//!   (`linear_drop::fit_drop`, viscosity and time scale fitted) that reproduces the history.
//!   Measured -1.9% on the CPU with the case as it is since session 33 (the drop started at its
//!   Laplace pressure, the tangentially normalised curvature), against the built drop's mode;
//!   +7.5% with the curvature carried to the interface (sessions 31-32; +5.3% against the
//!   nominal drop's). Against the nominal drop and with the curvature at the particles it was
//!   -7.7% (Laplace start), -5.4% from rest density with the compensated drift and -6.0% with
//!   the plain float32 drift.
//! - The damped-sine fit about a constant offset, measured -3.8% on the CPU (+10.5% with the
//!   curvature carried to the interface, +8.3% against the nominal drop; there -4.9% with the
//!   curvature at the particles, +6.5% from rest density). It fails the Laplacian viscous term
//!   (-15.5% at this size, plain drift).
//!
//! The test also asserts what the issue asks after the run: no gas particle inside the drop, no
//! drop particle outside it (1.5 dr margin around the drop's equivalent ellipse), particle count
//! and phase membership unchanged.

mod common;

use sphgpu::backend::BackendChoice;
use sphgpu::solver::RunOptions;
use sphgpu::validate::droplet;

per_backend!(lamb_period_at_40x40, |opts| {
    let r = droplet::run(
        1.0,
        40,
        2.5,
        &RunOptions { out_dir: None, backend: opts, quiet: true, verbose: false, ..Default::default() },
        false,
    )
    .unwrap();
    eprintln!(
        "droplet 40x40 sigma=1: T_sph {:.5} s, T_visc {:.5} s, error {:+.4} (vs Lamb {:+.4}), decay {:.2}/s (viscous mode {:.2}/s), gas in {}, drop out {}",
        r.period_sph,
        r.period_viscous,
        r.rel_error_viscous,
        r.rel_error,
        r.decay_rate,
        r.decay_rate_viscous,
        r.gas_inside_drop,
        r.drop_particles_outside
    );
    assert!(
        (r.rel_error_viscous - -0.038).abs() <= 0.03,
        "period error against the viscous mode {:+.4}, measured -0.038",
        r.rel_error_viscous
    );
    // its decay rate: 0.99 of the built drop's viscous mode's from the Laplace start (0.94 with the
    // curvature carried to the interface; 0.57 from rest density, whose compression wave the fit
    // read as a slower decay)
    let decay = r.decay_rate / r.decay_rate_viscous;
    assert!((0.8..1.2).contains(&decay), "decay rate {decay:.3} of the viscous mode's, measured 0.986");
    // the relaxing-offset fit, reported beside: it contains the constant model, so it fits at
    // least as well (a check of its search, not of the physics)
    eprintln!(
        "  relaxing offset: error {:+.4}, spread {:.4}, rms {:.2e} (constant {:.2e}), beta {:.2}/s",
        r.rel_error_viscous_relaxing, r.window_spread_relaxing, r.fit_rms_relaxing, r.fit_rms, r.relax_rate
    );
    assert!(r.rel_error_viscous_relaxing.is_finite() && r.window_spread_relaxing.is_finite());
    assert!(r.fit_rms_relaxing <= r.fit_rms, "relaxing rms {} above the constant's {}", r.fit_rms_relaxing, r.fit_rms);
    // the validation's verdict since session 29: the period of the linear drop (same start,
    // fitted viscosity and time scale) that best reproduces the history. Measured -1.9% on the
    // CPU at this size (`sphgpu validate droplet --resolution 40 --periods 2.5 --sigma 1`),
    // spread 0.32% over the fit starts, s 0.989, m 0.92; the band is the same +-3 points (the CUDA backend's damped-sine
    // figure sat 1.2 points from the CPU's at this size), and the spread, the amplitude and the
    // distance from linear theory must stay those of a run that follows it
    eprintln!(
        "  linear drop: period error {:+.4}, spread {:.4}, s {:.4}, m {:.3}, A {:.3}, rms(D - D_lin)/peak {:.3}",
        r.rel_error_linear,
        r.window_spread_linear,
        r.time_scale,
        r.viscosity_factor,
        r.amplitude_linear,
        r.history_error
    );
    assert!(
        (r.rel_error_linear - -0.019).abs() <= 0.03,
        "period error of the fitted linear drop {:+.4}, measured -0.019",
        r.rel_error_linear
    );
    assert!(r.window_spread_linear < 0.03, "spread {:.4} over the fit starts", r.window_spread_linear);
    // A measured 0.857 (1.100 with the curvature carried to the interface; the verdict's own range is 0.5-2)
    assert!((0.7..1.2).contains(&r.amplitude_linear), "amplitude {:.3} of the fitted drop's", r.amplitude_linear);
    assert!(
        r.history_error < 0.12,
        "rms(D - D_lin) {:.3} of the peak, measured 0.074 (0.124 with \"interface\")",
        r.history_error
    );
    assert_eq!(r.gas_inside_drop, 0);
    assert_eq!(r.drop_particles_outside, 0);
    assert_eq!(r.particles, 1600);
    assert_eq!(r.drop_particles_start, r.drop_particles_end);
    assert!(r.drop_particles_start > 150, "drop has {} particles", r.drop_particles_start);
});

/// "Model no more than a scene needs": a single-phase scene allocates no phase, colour-gradient,
/// curvature or position-remainder arrays; the droplet adds exactly those (2 phase buffers +
/// curvature + 2 gradient components + 2 x 2 components of the compensated drift's remainders,
/// the state and the sort's copy = 9 words = 36 bytes per particle in 2D); the curvature carried
/// to the interface would add the other phase's kernel share (1 word) and its depth table.
#[test]
fn single_phase_scenes_allocate_no_surface_tension_arrays() {
    let opts = common::backend(BackendChoice::Cpu).unwrap();
    let cav = sphgpu::scene::Scene::default_cavity().with_overrides(&["particles.resolution=40".into()]).unwrap();
    let drop = droplet::scene(1.0, 40, 1.0).unwrap();
    let a = sphgpu::solver::build(&cav, &opts).unwrap().memory_bytes();
    let b = sphgpu::solver::build(&drop, &opts).unwrap().memory_bytes();
    assert_eq!(
        b - a,
        (36 * 1600) as u64,
        "extra bytes of the droplet over the cavity at N = 1600: {}",
        b as i64 - a as i64
    );
}

/// The net force (N/m) on the drop particles of the upper half of the droplet at rest (lattice
/// start, sigma = 1), `res` across, with `surface_tension.curvature = curvature` and the drop
/// started at the pressure `p_start` (Pa): the CPU backend's first force evaluation.
fn upper_half_force(res: u32, curvature: &str, p_start: f64) -> f64 {
    let scene = droplet::scene(1.0, res, 0.1)
        .unwrap()
        .with_overrides(&[
            "initial_velocity.kind=\"rest\"".to_string(),
            format!("surface_tension.curvature=\"{curvature}\""),
            format!("phase.1.initial_pressure={p_start}"),
        ])
        .unwrap();
    let p = sphgpu::setup::params(&scene, sphgpu::setup::particles(&scene).unwrap().len()).unwrap();
    let opts = sphgpu::backend::BackendOptions { choice: BackendChoice::Cpu, ..Default::default() };
    let mut be = sphgpu::solver::build(&scene, &opts).unwrap();
    let c = be.checkpoint().unwrap();
    (0..c.id.len())
        .filter(|&i| c.pos[2 * i + 1] > 0.5 && c.phase[i] == 1)
        .map(|i| p.mass[1] as f64 * c.acc[2 * i + 1] as f64)
        .sum()
}

/// The static CSF force on the upper half at 240 and 320 across (from rest density, sigma = 1,
/// exact -2 sigma). The per-particle curvature's noise grows, in units of 1/R, with R / h, and
/// it is correlated with the particle's exposure to the other phase and so with its colour
/// gradient: with the curvature carried to the interface their product overestimates the force
/// by 8.1% / 11.3% at 240 / 320 across (+2.6% at 120). The kernel mean of the curvature
/// decorrelates them: `"interface_mean"` +0.3% / +1.0%, `"tangent_mean"` (the tangential
/// normalisation too) +2.1% / +1.6% (measured; scripts/droplet/csf_decompose.py splits the force
/// into the colour gradient's integral, 0.99 here, and the curvature's weighted mean). Bounds:
/// the means within 3%, the per-particle form above +6%, so that a change of either shows.
#[test]
fn static_csf_force_at_high_resolution_with_the_mean_curvature() {
    let net = |curvature: &str, res: u32| upper_half_force(res, curvature, 0.0) / -2.0 - 1.0;
    for res in [240, 320] {
        let (raw, mean, tmean) = (net("interface", res), net("interface_mean", res), net("tangent_mean", res));
        eprintln!(
            "{res} across: static CSF force off by {raw:+.4} (interface), {mean:+.4} (interface_mean), {tmean:+.4} (tangent_mean)"
        );
        assert!(mean.abs() < 0.03, "{res} across, interface_mean: force off by {mean:+.4}");
        assert!(tmean.abs() < 0.03, "{res} across, tangent_mean: force off by {tmean:+.4}");
        assert!(raw > 0.06, "{res} across, interface: force off by {raw:+.4} (measured +0.081 / +0.113)");
    }
}

/// The static CSF force on the upper half of a drop at rest (lattice start, 60 x 60, sigma = 1):
/// the exact value is -2 sigma (the Laplace jump sigma/R on the chord 2R). The curvature taken at
/// the particles overestimates it by 10.5%: the force sits on the heavy side of the interface,
/// where a drop's level sets are tighter than the interface (kappa = 1/(R - d)). Carried to the
/// interface (`surface_tension.curvature = "interface"`) it is within 1%; the test allows 3%,
/// and checks the particle form's known excess (8-13%) so that a change of either shows.
/// Measured from rest density (`initial_pressure = 0`), where the pressure adds no force. With
/// the case's start at the Laplace pressure the pressure balances all but 6.9% of the CSF force
/// with the curvature at the interface (16.6% at the particles); from rest density none of it.
#[test]
fn static_csf_force_with_the_curvature_at_the_interface() {
    let net = |curvature: &str, p_start: f64| upper_half_force(60, curvature, p_start);
    let (at_particle, at_interface) = (net("particle", 0.0) / -2.0 - 1.0, net("interface", 0.0) / -2.0 - 1.0);
    eprintln!(
        "static CSF force on the upper half, relative error: particle {at_particle:+.4}, interface {at_interface:+.4}"
    );
    assert!(at_interface.abs() < 0.03, "interface curvature: force off by {at_interface:+.4}");
    assert!((0.08..0.13).contains(&at_particle), "particle curvature: force off by {at_particle:+.4} (known +0.105)");
    // the case's Laplace start: the net force on the upper half, as a share of the exact -2 sigma
    let laplace = 1.0 / droplet::R_OVER_L; // sigma / R at sigma = 1 N/m, L = 1 m
    let (bal_particle, bal_interface) = (net("particle", laplace) / -2.0, net("interface", laplace) / -2.0);
    eprintln!("net force from the Laplace start, share of -2 sigma: particle {bal_particle:+.4}, interface {bal_interface:+.4}");
    assert!((0.03..0.10).contains(&bal_interface), "interface curvature: net {bal_interface:+.4}, measured +0.069");
    assert!((0.12..0.21).contains(&bal_particle), "particle curvature: net {bal_particle:+.4}, measured +0.166");
}
