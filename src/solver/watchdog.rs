//! Failure detection: the run loop checks the whole-field diagnostics every
//! [`super::CHECK_STEPS`] steps and at every output, and stops a failing run with a diagnosis
//! (mode, step, time, worst particle) instead of writing garbage frames.

use crate::backend::{Diagnostics, Snapshot};
use serde::Serialize;

/// How a run failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// A position or velocity became NaN or infinite.
    NonFinite,
    /// |rho/rho0 - 1| above [`MAX_DENSITY_DEVIATION`]: the weakly-compressible assumption broke
    /// (time step or sound speed too small for the flow).
    DensityDeviation,
    /// Largest speed above [`MAX_SPEED_FACTOR`] x the scene's velocity scale: energy growth.
    VelocityBlowUp,
    /// More than [`MAX_CROSSING_RATE`] wall contacts per particle and step: particles penetrate walls.
    WallPenetration,
    /// A particle of a box-filling scene has fewer than [`VOID_FRACTION`] of a full support's
    /// neighbours: a void (cavitation, tensile separation) opened next to it.
    Void,
    /// A particle has more than [`CLUMP_FACTOR`] x a full support's neighbours: particles clump.
    Clump,
}

impl Mode {
    pub fn name(&self) -> &'static str {
        match self {
            Mode::NonFinite => "non-finite value",
            Mode::DensityDeviation => "density deviation",
            Mode::VelocityBlowUp => "velocity blow-up",
            Mode::WallPenetration => "wall penetration",
            Mode::Void => "void",
            Mode::Clump => "clump",
        }
    }

    /// What to change, for the failure message, knowing which way a density failure went and
    /// which of the distribution's remedies the run already had, so the message proposes only
    /// what is left. A time-step failure (the acoustic mode) wants a smaller step or a stiffer
    /// fluid; voids, clumps and wall contacts come from the particle distribution (negative
    /// pressure pulls particles together and onto their mirror images), for which shifting is
    /// the remedy measured in docs/stability.md. A particle far below rho0 is fluid in tension,
    /// a void opening (session 22: the cavity's upstream lid corner at 512^2), which is the
    /// distribution's failure more than the step's.
    pub fn remedy_in(&self, rarefaction: bool, on: &Remedies) -> String {
        const STEP: &str = "lower time.dt or time.cfl";
        match self {
            Mode::DensityDeviation if rarefaction => format!(
                "A rarefaction: the fluid is in tension and a void may be opening (the particle distribution failing, as under the cavity's upstream lid corner at 512^2): {}; if the step is near its limit, {STEP}",
                on.distribution_remedies()
            ),
            Mode::NonFinite | Mode::DensityDeviation | Mode::VelocityBlowUp => {
                "Lower time.dt or time.cfl, or raise eos.sound_speed".to_string()
            }
            Mode::WallPenetration | Mode::Void | Mode::Clump => {
                format!("The particle distribution broke, not the time step: {}", on.distribution_remedies())
            }
        }
    }
}

/// The particle-distribution remedies a run already has on (scene values), for
/// [`Mode::remedy_in`]. The default is a run with none of them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Remedies {
    /// particles.shifting (A, -).
    pub shifting: f64,
    /// particles.transport_pressure (Pa).
    pub transport_pressure: f64,
    /// eos.background_pressure (Pa).
    pub background_pressure: f64,
    /// More than one phase: shifting and the transport pressure are single-phase only.
    pub multiphase: bool,
    /// density = "continuity": its failures at the paper's cavity corners were all voids in
    /// tension; at 512^2 a background pressure of 2 rho U^2 ran it through (4 rho U^2 only with
    /// --fast-math; session 24; the summation density ran through with shifting;
    /// docs/performance.md).
    pub continuity: bool,
}

impl Remedies {
    pub fn of(scene: &crate::scene::Scene) -> Self {
        Remedies {
            shifting: scene.particles.shifting,
            transport_pressure: scene.particles.transport_pressure,
            background_pressure: scene.eos.background_pressure,
            multiphase: scene.phases.len() > 1,
            continuity: scene.density == "continuity",
        }
    }

    /// The remedies not yet on, or, when all that apply are on, what is left.
    fn distribution_remedies(&self) -> String {
        let mut have = Vec::new();
        if self.shifting > 0.0 {
            have.push(format!("particles.shifting = {}", self.shifting));
        }
        if self.transport_pressure > 0.0 {
            have.push(format!("particles.transport_pressure = {} Pa", self.transport_pressure));
        }
        if self.background_pressure > 0.0 {
            have.push(format!("eos.background_pressure = {} Pa", self.background_pressure));
        }
        if self.continuity {
            have.push("density = \"continuity\"".to_string());
        }
        let mut try_ = Vec::new();
        // measured first: every continuity-density failure at the cavity's corners (with a
        // background pressure of 1 Pa, or 4 Pa with IEEE kernels, shifting or a transport
        // pressure) was a void in tension; 2 Pa finished
        if self.continuity {
            try_.push("density = \"summation\" (at 512^2 the continuity density ran the Re 100 cavity through with eos.background_pressure = 2 Pa = 2 rho U^2, and with 4 Pa only with --fast-math, at the density limit; with 1 Pa, shifting or a transport pressure it failed at the lid corners; docs/performance.md)");
        }
        // shifting and the transport pressure move the particles the same way: one of them
        if !self.multiphase && self.shifting <= 0.0 && self.transport_pressure <= 0.0 {
            try_.push("particles.shifting = 6 or particles.transport_pressure of about rho0 c0^2 (single phase; one of the two)");
        }
        if self.background_pressure <= 0.0 {
            try_.push("eos.background_pressure of about rho U^2");
        }
        let had = match have.len() {
            0 => String::new(),
            1 => format!("this run already has {}; ", have[0]),
            n => format!("this run already has {} and {}; ", have[..n - 1].join(", "), have[n - 1]),
        };
        if try_.is_empty() {
            format!("{had}refine particles.resolution (the flow may need a finer spacing than this), or raise what is already on (docs/stability.md)")
        } else {
            format!("{had}try {} (docs/stability.md)", try_.join(", or "))
        }
    }
}

pub const MAX_DENSITY_DEVIATION: f64 = 0.2;
pub const MAX_SPEED_FACTOR: f64 = 20.0;
pub const MAX_CROSSING_RATE: f64 = 0.01;
/// Void: fewer neighbours than this fraction of the initial lattice's full support.
pub const VOID_FRACTION: f64 = 0.5;
/// Clump: more neighbours than this multiple of the initial lattice's full support.
pub const CLUMP_FACTOR: f64 = 1.6;

/// Neighbour-count bounds of a run, from its initial state (0 = not checked).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct NeighbourLimits {
    /// The full support of the initial lattice (its largest neighbour count).
    pub full: u32,
    pub void_below: u32,
    pub clump_above: u32,
}

impl NeighbourLimits {
    /// From the diagnostics at t = 0; `confined`: the particles fill the box (no free surface).
    pub fn from_initial(d0: &Diagnostics, confined: bool) -> Self {
        let full = d0.neighbours_max.count;
        if full == 0 {
            return NeighbourLimits::default();
        }
        NeighbourLimits {
            full,
            void_below: if confined { (VOID_FRACTION * full as f64).floor() as u32 } else { 0 },
            clump_above: (CLUMP_FACTOR * full as f64).ceil() as u32,
        }
    }
}

/// A failed run: returned as the run's error so callers (the stability map) can classify it.
#[derive(Clone, Debug, Serialize)]
pub struct RunFailure {
    pub mode: Mode,
    pub step: u64,
    pub t: f64,
    pub message: String,
}

impl std::fmt::Display for RunFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for RunFailure {}

/// Check diagnostics `d` against the limits; `prev` is the previous check (for rates),
/// `speed_scale` the scene's velocity scale (m/s) and `nb` the neighbour-count bounds. With
/// `free_surface` ([`crate::scene::Scene::has_free_surface`]) the density limit applies to
/// compression only: the summation density of a particle at a free surface reads low by
/// construction (its support is cut by the surface), by up to ~60% at a corner of the liquid,
/// which says nothing about the compressibility error.
pub fn check(
    d: &Diagnostics,
    prev: &Diagnostics,
    speed_scale: f64,
    nb: &NeighbourLimits,
    free_surface: bool,
) -> Option<(Mode, String)> {
    if d.non_finite > 0 {
        return Some((Mode::NonFinite, format!("{} particles have a non-finite position or velocity", d.non_finite)));
    }
    if free_surface && !(d.max_compression <= MAX_DENSITY_DEVIATION) {
        return Some((
            Mode::DensityDeviation,
            format!(
                "density exceeds rho0 by {:.1}% (limit {:.0}%; a free-surface scene is checked for compression only)",
                100.0 * d.max_compression,
                100.0 * MAX_DENSITY_DEVIATION
            ),
        ));
    }
    if !free_surface && !(d.max_density_dev <= MAX_DENSITY_DEVIATION) {
        return Some((
            Mode::DensityDeviation,
            format!(
                "density deviates {:.1}% from rho0 (limit {:.0}%)",
                100.0 * d.max_density_dev,
                100.0 * MAX_DENSITY_DEVIATION
            ),
        ));
    }
    if speed_scale > 0.0 && !(d.max_speed <= MAX_SPEED_FACTOR * speed_scale) {
        return Some((
            Mode::VelocityBlowUp,
            format!(
                "largest speed {:.3e} m/s exceeds {MAX_SPEED_FACTOR} x the velocity scale {speed_scale} m/s",
                d.max_speed
            ),
        ));
    }
    let steps = d.step.saturating_sub(prev.step);
    if steps > 0 {
        let rate =
            (d.wall_crossings - prev.wall_crossings.min(d.wall_crossings)) as f64 / (steps as f64 * d.particles as f64);
        if rate > MAX_CROSSING_RATE {
            return Some((
                Mode::WallPenetration,
                format!("{rate:.3} wall contacts per particle and step (limit {MAX_CROSSING_RATE})"),
            ));
        }
    }
    // a count of 0 means "not measured" (the cell table was stale, e.g. right after a restore)
    let (lo, hi) = (d.neighbours_min.count, d.neighbours_max.count);
    if nb.clump_above > 0 && hi > nb.clump_above {
        return Some((
            Mode::Clump,
            format!(
                "a particle has {hi} neighbours, over {CLUMP_FACTOR} x the full support of {} (limit {})",
                nb.full, nb.clump_above
            ),
        ));
    }
    if nb.void_below > 0 && lo > 0 && lo < nb.void_below {
        return Some((
            Mode::Void,
            format!(
                "a particle has only {lo} neighbours in a box-filling scene, under {VOID_FRACTION} x the full support of {} (limit {})",
                nb.full, nb.void_below
            ),
        ));
    }
    None
}

/// rho / rho0 of particle `i` of a snapshot, rho0 of its own phase (`rho0[phase]`).
fn rho_ratio(s: &Snapshot, i: usize, rho0: &[f32]) -> f64 {
    let r0 = rho0.get(s.phase.get(i).copied().unwrap_or(0) as usize).copied().unwrap_or(1.0);
    s.rho[i] as f64 / r0 as f64
}

/// rho / rho0 of the particle with this id (as [`worst_particle`] returns it), if present.
pub fn rho_ratio_of(s: &Snapshot, id: u32, rho0: &[f32]) -> Option<f64> {
    s.id.iter().position(|&k| k == id).map(|i| rho_ratio(s, i, rho0))
}

/// The particle most responsible for a failure: (id, position). For a density failure that is
/// the particle whose rho / rho0 (rho0 of its phase, `rho0[phase]`) deviates most from 1, as
/// [`check`] judges it: either way, or by compression only in a free-surface scene.
pub fn worst_particle(
    s: &Snapshot,
    mode: Mode,
    diag: &Diagnostics,
    rho0: &[f32],
    free_surface: bool,
) -> (u32, Vec<f32>) {
    let d = s.dim;
    match mode {
        Mode::Void => return (diag.neighbours_min.id, diag.neighbours_min.pos[..d].to_vec()),
        Mode::Clump => return (diag.neighbours_max.id, diag.neighbours_max.pos[..d].to_vec()),
        _ => {}
    }
    let score = |i: usize| -> f64 {
        let v = &s.vel[i * d..(i + 1) * d];
        let x = &s.pos[i * d..(i + 1) * d];
        if v.iter().chain(x).any(|c| !c.is_finite()) {
            return f64::INFINITY;
        }
        match mode {
            Mode::DensityDeviation => {
                let dev = rho_ratio(s, i, rho0) - 1.0;
                if free_surface {
                    dev
                } else {
                    dev.abs()
                }
            }
            _ => v.iter().map(|c| (*c as f64) * (*c as f64)).sum(),
        }
    };
    let k = (0..s.len()).max_by(|&a, &b| score(a).total_cmp(&score(b))).unwrap_or(0);
    (s.id.get(k).copied().unwrap_or(0), s.pos[k * d..(k + 1) * d].to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::NeighbourExtreme;

    #[test]
    fn distribution_failures_point_at_shifting_and_step_failures_at_the_step() {
        let none = Remedies::default();
        for m in [Mode::Void, Mode::Clump, Mode::WallPenetration] {
            assert!(m.remedy_in(false, &none).contains("particles.shifting = 6"), "{:?}", m);
        }
        for m in [Mode::NonFinite, Mode::DensityDeviation, Mode::VelocityBlowUp] {
            let r = m.remedy_in(false, &none);
            assert!(r.contains("time.dt") && !r.contains("shifting"), "{:?}", m);
        }
        // a density failure in tension is a void opening: the distribution's remedies first
        let r = Mode::DensityDeviation.remedy_in(true, &none);
        assert!(r.starts_with("A rarefaction") && r.contains("particles.shifting = 6") && r.contains("time.dt"), "{r}");
        assert_eq!(Mode::Void.remedy_in(true, &none), Mode::Void.remedy_in(false, &none));
    }

    #[test]
    fn the_remedy_proposes_only_what_the_run_does_not_have() {
        // session 23: continuity + shifting A = 6 failed in tension and was told to try A = 6
        let shift6 = Remedies { shifting: 6.0, ..Remedies::default() };
        let r = Mode::DensityDeviation.remedy_in(true, &shift6);
        assert!(r.contains("already has particles.shifting = 6"), "{r}");
        assert!(!r.contains("try particles.shifting") && !r.contains("transport_pressure of"), "{r}");
        assert!(r.contains("eos.background_pressure of about rho U^2") && r.contains("time.dt"), "{r}");
        // everything that applies is on: refine instead
        let all = Remedies { transport_pressure: 100.0, background_pressure: 1.0, ..Remedies::default() };
        let r = Mode::Void.remedy_in(false, &all);
        assert!(r.contains("particles.transport_pressure = 100 Pa and eos.background_pressure = 1 Pa"), "{r}");
        assert!(r.contains("raise what is already on"), "{r}");
        assert!(r.contains("refine particles.resolution") && !r.contains("try "), "{r}");
        // two phases: no single-phase remedy is offered
        let two = Remedies { multiphase: true, ..Remedies::default() };
        let r = Mode::Clump.remedy_in(false, &two);
        assert!(!r.contains("shifting") && r.contains("eos.background_pressure of about"), "{r}");
        // the continuity density: the summation first, then what is not on yet
        let cont = Remedies { continuity: true, shifting: 6.0, ..Remedies::default() };
        let r = Mode::DensityDeviation.remedy_in(true, &cont);
        assert!(r.contains("already has particles.shifting = 6 and density = \"continuity\""), "{r}");
        assert!(r.contains("try density = \"summation\"") && r.contains("eos.background_pressure of about"), "{r}");
        // a compression is still the step's
        assert!(Mode::DensityDeviation.remedy_in(false, &shift6).starts_with("Lower time.dt"));
    }

    fn diag(lo: u32, hi: u32) -> Diagnostics {
        Diagnostics {
            step: 200,
            particles: 100,
            neighbours_min: NeighbourExtreme::new(lo, 7, &[0.25, 0.5]),
            neighbours_max: NeighbourExtreme::new(hi, 9, &[0.75, 0.5]),
            ..Default::default()
        }
    }

    #[test]
    fn neighbour_limits_follow_the_initial_lattice() {
        // 2D, h/dr = 2: 45 lattice points lie within the support 2h of a particle
        let confined = NeighbourLimits::from_initial(&diag(45, 45), true);
        assert_eq!(confined, NeighbourLimits { full: 45, void_below: 22, clump_above: 72 });
        let free = NeighbourLimits::from_initial(&diag(20, 45), false);
        assert_eq!((free.void_below, free.clump_above), (0, 72));
        assert_eq!(NeighbourLimits::from_initial(&diag(0, 0), true), NeighbourLimits::default());
    }

    #[test]
    fn free_surface_scenes_are_checked_for_compression_only() {
        let nb = NeighbourLimits::default();
        let prev = Diagnostics::default();
        // a surface particle reading 50% low is geometry, not compressibility
        let surface = Diagnostics { max_density_dev: 0.5, max_compression: 0.05, ..diag(20, 45) };
        assert!(check(&surface, &prev, 1.0, &nb, true).is_none());
        assert_eq!(check(&surface, &prev, 1.0, &nb, false).map(|c| c.0), Some(Mode::DensityDeviation));
        let squeezed = Diagnostics { max_density_dev: 0.25, max_compression: 0.25, ..diag(20, 45) };
        let (m, msg) = check(&squeezed, &prev, 1.0, &nb, true).unwrap();
        assert_eq!(m, Mode::DensityDeviation);
        assert!(msg.contains("exceeds rho0 by 25.0%"), "{msg}");
    }

    #[test]
    fn voids_and_clumps_are_named_and_located() {
        let nb = NeighbourLimits::from_initial(&diag(45, 45), true);
        let prev = Diagnostics::default();
        // the ranges a healthy cavity run shows (Re 100, 64^2: 35..56) pass
        assert!(check(&diag(35, 56), &prev, 1.0, &nb, false).is_none());
        let (m, msg) = check(&diag(40, 73), &prev, 1.0, &nb, false).unwrap();
        assert_eq!(m, Mode::Clump);
        assert!(msg.contains("73 neighbours") && msg.contains("limit 72"), "{msg}");
        let (m, msg) = check(&diag(21, 50), &prev, 1.0, &nb, false).unwrap();
        assert_eq!(m, Mode::Void);
        assert!(msg.contains("only 21 neighbours"), "{msg}");
        // a free surface is not a void; an unmeasured count (0) is not either
        let free = NeighbourLimits::from_initial(&diag(20, 45), false);
        assert!(check(&diag(10, 50), &prev, 1.0, &free, true).is_none());
        assert!(check(&diag(0, 0), &prev, 1.0, &nb, false).is_none());
        let snap = Snapshot { dim: 2, ..Default::default() };
        assert_eq!(worst_particle(&snap, Mode::Void, &diag(21, 50), &[1.0], false), (7, vec![0.25, 0.5]));
        assert_eq!(worst_particle(&snap, Mode::Clump, &diag(40, 73), &[1.0], false), (9, vec![0.75, 0.5]));
    }

    /// A density failure names the particle whose rho / rho0 of its own phase deviates most,
    /// tension as well as compression (session 22: a void forming at the cavity's upstream lid
    /// corner at rho/rho0 = 0.683 was reported at the densest particle, rho/rho0 = 1.08, in the
    /// other corner); a free-surface scene is judged, and located, by compression only.
    #[test]
    fn a_density_failure_names_the_most_deviating_particle_of_its_own_phase() {
        let snap = |rho: Vec<f32>, phase: Vec<u32>| Snapshot {
            dim: 2,
            id: vec![10, 11, 12, 13],
            pos: vec![0.9, 0.9, 0.1, 0.9, 0.5, 0.5, 0.5, 0.1],
            vel: vec![0.0; 8],
            p: vec![0.0; 4],
            rho,
            phase,
            ..Default::default()
        };
        let d = Diagnostics::default();
        let one = snap(vec![1.08, 0.683, 1.0, 1.01], vec![0; 4]);
        assert_eq!(worst_particle(&one, Mode::DensityDeviation, &d, &[1.0], false), (11, vec![0.1, 0.9]));
        assert_eq!(worst_particle(&one, Mode::DensityDeviation, &d, &[1.0], true), (10, vec![0.9, 0.9]));
        // two phases, rho0 1000 and 1: the light phase's 30% outweighs the heavy one's 1%
        let two = snap(vec![1010.0, 1.3, 1000.0, 0.999], vec![0, 1, 0, 1]);
        assert_eq!(worst_particle(&two, Mode::DensityDeviation, &d, &[1000.0, 1.0], false), (11, vec![0.1, 0.9]));
    }
}
