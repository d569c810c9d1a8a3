//! Scene files: TOML, versioned, every field documented with its unit and default
//! (the user-facing table is `docs/scenes.md`). Unknown keys are rejected.

use anyhow::{anyhow, bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A scene whose particles fill at least this fraction of the box has no free surface
/// ([`Scene::has_free_surface`]).
pub const FILLED_FRACTION: f64 = 0.97;

/// The scene format version this build reads.
pub const SCENE_VERSION: u32 = 1;

/// The built-in default scene: the lid-driven cavity at Re = 100 with the paper's N = 4096.
pub const DEFAULT_SCENE: &str = include_str!("../cases/cavity_re100.toml");

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene format version; must be 1.
    pub version: u32,
    /// Free-form name used in reports (default: the file stem).
    #[serde(default)]
    pub name: String,
    /// Spatial dimension, 2 or 3 (default 2).
    #[serde(default = "default_dim")]
    pub dim: u32,
    /// The box that holds the fluid.
    pub domain: Domain,
    /// Particle lattice and smoothing length.
    pub particles: Particles,
    /// Fluids; the first one is phase 0. `[[phase]]` in TOML.
    #[serde(rename = "phase")]
    pub phases: Vec<Phase>,
    /// Regions filled with particles; empty = fill the whole box with phase 0. `[[fill]]` in TOML.
    #[serde(default)]
    pub fill: Vec<Fill>,
    /// Equation of state.
    #[serde(default)]
    pub eos: Eos,
    /// Viscous term: "laplacian" (default; Morris 1997 / Hu & Adams 2006, mu lap(u) along v_ij)
    /// or "monaghan" (the central-force form of Monaghan, Cleary & Gingold 2006 with the
    /// factor d + 2 along r_ij). Both give mu lap(u) in the bulk of an incompressible flow; their
    /// dissipation differs where the neighbourhood is cut, as at a free surface: the Laplacian
    /// form dissipates mu |grad u|^2 (half of the physical 2 mu e:e in a pure strain), the
    /// Monaghan form 2 mu e:e. See docs/validation.md (oscillating droplet).
    #[serde(default = "default_viscous_term")]
    pub viscous_term: String,
    /// Density: "summation" (default; the paper's and Hu & Adams' sigma_i = sum_j W_ij, one
    /// neighbour pass per step) or "continuity" (sigma evolved by its rate
    /// d sigma_i/dt = sum_j v_ij . grad W_ij, summed in the force pass, so a step has one
    /// neighbour pass instead of two; single-phase scenes only).
    #[serde(default = "default_density")]
    pub density: String,
    /// With the continuity density: every this many steps sigma is summed again from the
    /// positions (the summation pass runs that step), so its time-integration error cannot
    /// accumulate where particles stagnate, as in a cavity's corners; 0 = never.
    #[serde(default = "default_density_resum")]
    pub density_resum: u32,
    /// Body acceleration (m/s^2), one entry per axis (default: zero, and the gravity term is skipped).
    #[serde(default)]
    pub gravity: Vec<f64>,
    /// Surface tension between phases (continuum surface force); off by default.
    #[serde(default)]
    pub surface_tension: SurfaceTension,
    /// Initial velocity field (default: at rest).
    #[serde(default)]
    pub initial_velocity: InitialVelocity,
    /// Time stepping.
    pub time: Time,
    /// Output files.
    #[serde(default)]
    pub output: Output,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SurfaceTension {
    /// Surface-tension coefficient sigma (N/m, or N in 2D per unit depth); 0 (default) = off, and
    /// the colour-gradient and curvature stages are neither allocated nor run.
    #[serde(default)]
    pub coefficient: f64,
    /// Where the curvature is taken: "particle" (default; Adami 2010: the divergence of the
    /// normal at each particle) or "interface": that curvature carried to the interface along the
    /// normal, kappa / (1 + d kappa / (D - 1)), with d the particle's distance from the interface
    /// read from its kernel's share of the other phase; "tangent": the divergence normalised by
    /// the second moment across the normal, (D - 1) sum (n_i - phi n_j) . r F V / sum (r^2 -
    /// (r . n_i)^2) F V, which removes the excess of Adami's isotropic normalisation where a
    /// particle's reliable neighbours lie along the interface; "interface_mean" and
    /// "tangent_mean": those curvatures averaged over the kernel (the particles within 2h that
    /// have one, weights V_j W_ij), which removes the bias of the per-particle estimate's noise,
    /// correlated with the colour gradient, at high resolution (docs/validation.md, "The
    /// curvature's noise").
    #[serde(default = "default_curvature")]
    pub curvature: String,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InitialVelocity {
    /// "rest" (default); "drop_mode2": the divergence-free mode-2 perturbation of an
    /// oscillating drop (Szewc 2014 eq. 18), u = u0 (x/r0)(1 - y^2/(r0 r)) e^(-r/r0),
    /// v = -u0 (y/r0)(1 - x^2/(r0 r)) e^(-r/r0), with x, y relative to `center`;
    /// "taylor_green": u = -U cos(2 pi x/L) sin(2 pi y/L), v = U sin(2 pi x/L) cos(2 pi y/L)
    /// with U = `amplitude` on a periodic box of side L.
    #[serde(default = "default_rest")]
    pub kind: String,
    /// Centre of the perturbation (m).
    #[serde(default)]
    pub center: Vec<f64>,
    /// Amplitude u0 (m/s).
    #[serde(default)]
    pub amplitude: f64,
    /// Decay length r0 (m).
    #[serde(default)]
    pub r0: f64,
}

fn default_rest() -> String {
    "rest".into()
}

impl Default for InitialVelocity {
    fn default() -> Self {
        InitialVelocity { kind: default_rest(), center: Vec::new(), amplitude: 0.0, r0: 0.0 }
    }
}

impl Default for SurfaceTension {
    fn default() -> Self {
        SurfaceTension { coefficient: 0.0, curvature: default_curvature() }
    }
}

/// The values of `surface_tension.curvature`.
pub const CURVATURES: [&str; 5] = ["particle", "interface", "interface_mean", "tangent", "tangent_mean"];

fn default_curvature() -> String {
    "particle".into()
}

/// The values of `density`.
pub const DENSITY_FORMS: [&str; 2] = ["summation", "continuity"];

fn default_density_resum() -> u32 {
    32
}

fn default_density() -> String {
    "summation".into()
}

fn default_viscous_term() -> String {
    "laplacian".into()
}

fn default_dim() -> u32 {
    2
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Box side lengths (m), one per axis; the box spans [0, size[k]] on axis k.
    pub size: Vec<f64>,
    /// Velocity of each wall (m/s); walls not listed are at rest. All walls are no-slip.
    #[serde(default)]
    pub wall_velocity: WallVelocity,
    /// Periodic axes (default none): `periodic = [true, false]` makes x periodic, with no walls
    /// on it. A periodic side must span at least three kernel supports (6h).
    #[serde(default)]
    pub periodic: Vec<bool>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WallVelocity {
    #[serde(default)]
    pub x_min: Vec<f64>,
    #[serde(default)]
    pub x_max: Vec<f64>,
    #[serde(default)]
    pub y_min: Vec<f64>,
    #[serde(default)]
    pub y_max: Vec<f64>,
    #[serde(default)]
    pub z_min: Vec<f64>,
    #[serde(default)]
    pub z_max: Vec<f64>,
}

impl WallVelocity {
    /// Wall velocities in wall-bit order [x_min, x_max, y_min, y_max, z_min, z_max].
    pub fn ordered(&self) -> [(&'static str, &Vec<f64>); 6] {
        [
            ("x_min", &self.x_min),
            ("x_max", &self.x_max),
            ("y_min", &self.y_min),
            ("y_max", &self.y_max),
            ("z_min", &self.z_min),
            ("z_max", &self.z_max),
        ]
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Particles {
    /// Particles across the box along x; the lattice spacing is dr = size[0] / resolution (m).
    pub resolution: u32,
    /// Smoothing length over spacing, h/dr (default 2, the paper's; must be >= 1).
    #[serde(default = "default_h_over_dr")]
    pub h_over_dr: f64,
    /// Particle shifting coefficient A (-), default 0 = off. With A > 0 each drift also moves a
    /// particle by -A h |v| dt grad C (Skillen et al. 2013; C = sum_j V_j W_ij), capped at 0.1 h,
    /// which keeps the particle distribution uniform where the flow stretches it (A = 2 typical).
    /// Single-phase scenes only.
    #[serde(default)]
    pub shifting: f64,
    /// Transport-velocity background pressure p_t (Pa), default 0 = off: the background pressure
    /// of Adami, Hu & Adams (2013) applied to the particles' transport only, not to their
    /// momentum. Each drift also moves a particle by -(dt^2 / 2) (p_t / m_i) sum_j (V_i^2 + V_j^2)
    /// grad W_ij, capped at 0.1 h: the push a background pressure would give a disordered particle
    /// set, without the momentum error `eos.background_pressure` brings. rho0 c0^2 / 10 to rho0 c0^2
    /// typical. Single-phase scenes only; not together with `shifting` (choose one).
    #[serde(default)]
    pub transport_pressure: f64,
    /// Neighbour-search cells per kernel support radius 2h: 0 (default) = automatic, 1, 2 or 3.
    /// 1 is the paper's grid of 2h cells (3 x 3 cells in 2D, 3 x 3 x 3 in 3D); m > 1 sorts by
    /// cells of 2h/m and visits the (2m + 1)^(d-1) rows of cells around a particle, each clipped
    /// along x to the support circle, so fewer candidates fail the distance test. Automatic:
    /// 2 from [`AUTO_FINE_GRID_MIN_N`] particles on, else 1 (docs/performance.md has the
    /// measurements). The physics does not change, only the order of the sums.
    #[serde(default)]
    pub cells_per_support: u32,
    /// Grid cells along x per transverse cell, s: 0 (default) = automatic, 1 to 4. The rows of
    /// the neighbour search run along x and are clipped to the support circle at whole cells;
    /// x cells s times narrower (2h/(m s)) clip closer, so fewer candidates fail the distance
    /// test, at the price of s times more cells to count and scan in the sort. Automatic: see
    /// [`crate::setup::x_split`]. The physics does not change, only the order of the sums.
    #[serde(default)]
    pub x_split: u32,
    /// Compensated drift: "auto" (default), "on" or "off". On, each particle also keeps the part
    /// of its position that float32 cannot hold (the steps are summed with Knuth's two-sum), so
    /// a particle whose step v dt is below the float32 spacing of its coordinate (3e-8 m at
    /// 0.3 m, 6e-8 m at 0.7 m) still moves instead of being rounded back to where it was.
    /// "auto": on in multi-phase scenes, whose light phase's sound speed makes the steps about
    /// sqrt(density ratio) shorter, off in single-phase ones. Costs 2 d floats per particle (the
    /// remainder and its copy for the sort).
    #[serde(default = "default_auto")]
    pub position_carry: String,
}

fn default_auto() -> String {
    "auto".into()
}

/// Values of `particles.position_carry`.
pub const POSITION_CARRY: [&str; 3] = ["auto", "on", "off"];

/// Particle count from which the automatic neighbour grid uses cells of h (m = 2).
pub const AUTO_FINE_GRID_MIN_N: usize = 65_536;

fn default_h_over_dr() -> f64 {
    2.0
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    /// Name used in output (default "fluid").
    #[serde(default = "default_phase_name")]
    pub name: String,
    /// Reference density rho0 (kg/m^3).
    pub density: f64,
    /// Dynamic viscosity mu (Pa s).
    pub viscosity: f64,
    /// Pressure of this phase on the start lattice (Pa, above `eos.background_pressure`;
    /// default 0): its particle mass is raised so that the lattice's summation density is the
    /// Tait density of that pressure, e.g. a drop's Laplace pressure sigma (D-1) / R, so that
    /// the run starts near equilibrium instead of compressing the drop from rest density.
    #[serde(default)]
    pub initial_pressure: f64,
}

fn default_phase_name() -> String {
    "fluid".into()
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Fill {
    /// Phase index (0-based) of the particles in this region (default 0).
    #[serde(default)]
    pub phase: u32,
    /// Lower corner of an axis-aligned box region (m); with `max`. Leave out for a circle.
    #[serde(default)]
    pub min: Vec<f64>,
    /// Upper corner of an axis-aligned box region (m).
    #[serde(default)]
    pub max: Vec<f64>,
    /// Centre of a circular (2D) or spherical (3D) region (m); with `radius`.
    #[serde(default)]
    pub center: Vec<f64>,
    /// Radius of a circular or spherical region (m).
    #[serde(default)]
    pub radius: f64,
}

impl Fill {
    /// Is the point `x` (dim entries) inside the region?
    pub fn contains(&self, x: &[f64]) -> bool {
        if self.radius > 0.0 {
            x.iter().zip(&self.center).map(|(a, c)| (a - c) * (a - c)).sum::<f64>() < self.radius * self.radius
        } else {
            x.iter().enumerate().all(|(a, &v)| v >= self.min[a] && v < self.max[a])
        }
    }
    /// Bounding box of the region.
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        if self.radius > 0.0 {
            (
                self.center.iter().map(|c| c - self.radius).collect(),
                self.center.iter().map(|c| c + self.radius).collect(),
            )
        } else {
            (self.min.clone(), self.max.clone())
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Eos {
    /// Artificial sound speed c0 (m/s); about 10 x the largest flow speed keeps density errors near 1%.
    #[serde(default = "default_c0")]
    pub sound_speed: f64,
    /// Tait exponent gamma (default 7).
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Background pressure p_b added to the Tait pressure (Pa, default 0).
    #[serde(default)]
    pub background_pressure: f64,
    /// Clamp negative pressures to zero, p = max(p, 0) (default false). For free surfaces: the
    /// summation density of a particle near a free surface misses the neighbours beyond it, reads
    /// low and gives a spurious tension; a liquid at a free surface carries none. Opt-in: scenes
    /// without it do not pay for the test.
    #[serde(default)]
    pub clamp_negative: bool,
}

fn default_c0() -> f64 {
    10.0
}
fn default_gamma() -> f64 {
    7.0
}

impl Default for Eos {
    fn default() -> Self {
        Eos { sound_speed: default_c0(), gamma: default_gamma(), background_pressure: 0.0, clamp_negative: false }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Time {
    /// End time (s).
    pub t_end: f64,
    /// Fixed time step (s); 0 (default) = adaptive from the CFL, viscous and force limits.
    #[serde(default)]
    pub dt: f64,
    /// Acoustic CFL factor of the adaptive step (default 0.25).
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// Stop early when the relative kinetic-energy change per unit time, |dE/dt| / E, falls
    /// below this (1/s), measured at output times over the last 10 and the last 5 outputs
    /// (`solver::steady_state`); 0 (default) = run to t_end.
    #[serde(default)]
    pub steady_tol: f64,
    /// Accept a fixed `dt` above twice the stability limit (default false: such a dt is
    /// rejected before the run). For stability studies only.
    #[serde(default)]
    pub unchecked_dt: bool,
}

fn default_cfl() -> f64 {
    0.25
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Simulated time between outputs (s); 0 (default) = t_end / 20.
    #[serde(default)]
    pub interval: f64,
    /// Write VTU particle frames (default true).
    #[serde(default = "default_true")]
    pub vtk: bool,
    /// Simulated time between VTU frames (s); 0 (default) = every output time. Rounded to a
    /// whole number of output intervals.
    #[serde(default)]
    pub vtk_interval: f64,
}

fn default_true() -> bool {
    true
}

impl Default for Output {
    fn default() -> Self {
        Output { interval: 0.0, vtk: true, vtk_interval: 0.0 }
    }
}

/// Line and column (1-based) of a byte offset in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// The fix to suggest after a TOML/serde message, if it needs one.
fn toml_error_hint(msg: &str) -> &'static str {
    if msg.starts_with("missing field") {
        ": add it (docs/scenes.md lists every key)"
    } else if msg.starts_with("unknown field") {
        " (remove it or fix its spelling; docs/scenes.md lists every key)"
    } else {
        ""
    }
}

fn one_line_toml_error(origin: &str, text: &str, e: &toml::de::Error) -> anyhow::Error {
    let mut msg = e.message().trim().replace('\n', " ");
    msg.push_str(toml_error_hint(&msg));
    match e.span() {
        // a missing top-level key comes with the empty span 0..0: no useful position
        Some(sp) if sp.start == 0 && msg.starts_with("missing field") => anyhow!("{origin}: {msg}"),
        Some(sp) => {
            let (l, c) = line_col(text, sp.start);
            anyhow!("{origin}: line {l}, column {c}: {msg}")
        }
        None => anyhow!("{origin}: {msg}"),
    }
}

impl Scene {
    /// Parse scene text; `origin` names it in error messages.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scene> {
        let scene: Scene = toml::from_str(text).map_err(|e| one_line_toml_error(origin, text, &e))?;
        Ok(scene)
    }

    /// Read a scene file. The name defaults to the file stem.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                anyhow!("scene file {} not found (list the cases with `ls cases/`)", path.display())
            } else {
                anyhow!("cannot read scene file {}: {e}", path.display())
            }
        })?;
        let mut s = Scene::from_toml(&text, &path.display().to_string())?;
        if s.name.is_empty() {
            s.name = path.file_stem().map(|x| x.to_string_lossy().into_owned()).unwrap_or_default();
        }
        Ok(s)
    }

    /// The built-in default scene (cavity, Re = 100, 64 x 64 particles).
    pub fn default_cavity() -> Scene {
        let mut s = Scene::from_toml(DEFAULT_SCENE, "built-in default").expect("built-in scene parses");
        if s.name.is_empty() {
            s.name = "cavity_re100".into();
        }
        s
    }

    /// Apply `key=value` overrides with dotted key paths (`eos.sound_speed=20`, `phase.0.viscosity=0.001`).
    /// The key must exist in the scene (defaults included); the value is parsed as TOML.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Scene> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut root = toml::Value::try_from(self).context("serialising scene")?;
        for kv in sets {
            let (key, val) = kv
                .split_once('=')
                .ok_or_else(|| anyhow!("--set {kv}: expected key=value, e.g. --set eos.sound_speed=20"))?;
            let key = key.trim();
            let val = val.trim();
            let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {val}")) {
                Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(val.to_string())),
                // Rust spellings that TOML lacks (NaN, inf, infinity) still mean a float
                Err(_) => match val.parse::<f64>() {
                    Ok(x) => toml::Value::Float(x),
                    Err(_) => toml::Value::String(val.to_string()),
                },
            };
            let mut cur = &mut root;
            let parts: Vec<&str> = key.split('.').collect();
            for (i, part) in parts.iter().enumerate() {
                let last = i + 1 == parts.len();
                let next = match cur {
                    toml::Value::Table(t) => {
                        let alias = if *part == "phases" { "phase" } else { part };
                        t.get_mut(alias)
                    }
                    toml::Value::Array(a) => part.parse::<usize>().ok().and_then(|ix| a.get_mut(ix)),
                    _ => None,
                };
                let Some(next) = next else {
                    bail!("--set {kv}: unknown key `{key}` (no `{part}` in the scene; see docs/scenes.md)");
                };
                if last {
                    *next = parsed.clone();
                    break;
                }
                cur = next;
            }
            // check this one value now, so the message names the --set that broke the scene
            let text = toml::to_string(&root).context("re-serialising scene")?;
            if let Err(e) = toml::from_str::<Scene>(&text) {
                let msg = e.message().trim().replace('\n', " ");
                bail!("--set {kv}: {msg} (docs/scenes.md gives each key's type)");
            }
        }
        let text = toml::to_string(&root).context("re-serialising scene")?;
        Scene::from_toml(&text, "scene after --set")
    }

    /// Check values for physical and numerical sense. Every message names the key and the fix.
    pub fn validate(&self) -> Result<()> {
        if self.version != SCENE_VERSION {
            bail!(
                "scene version {} is not supported: this build reads version {SCENE_VERSION} (set version = {SCENE_VERSION})",
                self.version
            );
        }
        if self.dim != 2 && self.dim != 3 {
            bail!("dim = {}: must be 2 or 3 (set dim = 2 for a plane scene, 3 for a box)", self.dim);
        }
        let d = self.dim as usize;
        if self.domain.size.len() != d {
            bail!("domain.size has {} entries but dim = {d}: give one side length per axis", self.domain.size.len());
        }
        for (k, &s) in self.domain.size.iter().enumerate() {
            if !(s > 0.0 && s.is_finite()) {
                bail!("domain.size[{k}] = {s}: box sides must be positive lengths (m)");
            }
        }
        if d == 2 && (!self.domain.wall_velocity.z_min.is_empty() || !self.domain.wall_velocity.z_max.is_empty()) {
            bail!("domain.wall_velocity.z_min/z_max given in a 2D scene: remove them or set dim = 3");
        }
        for (name, v) in self.domain.wall_velocity.ordered() {
            if !v.is_empty() && v.len() != d {
                bail!(
                    "domain.wall_velocity.{name} has {} entries but dim = {d}: give one velocity component (m/s) per axis",
                    v.len()
                );
            }
            if v.iter().any(|x| !x.is_finite()) {
                bail!("domain.wall_velocity.{name} is not finite: give finite velocities (m/s)");
            }
        }
        if !self.domain.periodic.is_empty() && self.domain.periodic.len() != d {
            bail!(
                "domain.periodic has {} entries but dim = {d}: give one true/false per axis",
                self.domain.periodic.len()
            );
        }
        for (name, v) in self.domain.wall_velocity.ordered() {
            let axis = (name.as_bytes()[0] - b'x') as usize;
            if !v.is_empty() && self.is_periodic(axis) && v.iter().any(|x| *x != 0.0) {
                bail!("domain.wall_velocity.{name} is set but axis {axis} is periodic (it has no walls): remove one of the two");
            }
        }
        if self.particles.resolution == 0 {
            bail!("particles.resolution = 0: give the number of particles across the box (e.g. 64)");
        }
        let dr = self.spacing();
        for (k, &s) in self.domain.size.iter().enumerate() {
            let n = s / dr;
            if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                bail!(
                    "domain.size[{k}] = {s} is not a whole number of particle spacings dr = {dr} (size[0]/resolution): \
                     change the box or the resolution"
                );
            }
        }
        let lattice: f64 = self.domain.size.iter().map(|s| (s / dr).round()).product();
        if !(lattice <= (u32::MAX / 2) as f64) {
            bail!(
                "domain.size and particles.resolution = {} give {lattice:.3e} particles, above this build's limit of 2^31: \
                 lower the resolution or shrink the box",
                self.particles.resolution
            );
        }
        let hr = self.particles.h_over_dr;
        if !(hr >= 1.0 && hr.is_finite()) {
            bail!("particles.h_over_dr = {hr}: must be >= 1 (the kernel needs neighbours; the paper uses 2)");
        }
        if !(self.particles.shifting >= 0.0 && self.particles.shifting <= 10.0) {
            bail!("particles.shifting = {}: must lie in [0, 10] (0 = off, 2 typical)", self.particles.shifting);
        }
        if !POSITION_CARRY.contains(&self.particles.position_carry.as_str()) {
            bail!(
                "particles.position_carry = \"{}\": must be one of {POSITION_CARRY:?} (\"auto\": on with more than one phase)",
                self.particles.position_carry
            );
        }
        let pt = self.particles.transport_pressure;
        if !(pt >= 0.0 && pt.is_finite()) {
            bail!("particles.transport_pressure = {pt}: must be a finite pressure >= 0 Pa (0 = off; rho0 c0^2 / 10 to rho0 c0^2 typical)");
        }
        if pt > 0.0 && self.particles.shifting > 0.0 {
            bail!(
                "particles.shifting = {} and particles.transport_pressure = {pt}: both shift the particles each drift; set one of them to 0",
                self.particles.shifting
            );
        }
        if hr > 4.0 {
            bail!("particles.h_over_dr = {hr}: above 4 the neighbour count explodes; use 1.3 to 3");
        }
        let m = self.particles.cells_per_support;
        if m > 3 {
            bail!("particles.cells_per_support = {m}: must be 0 (automatic), 1 (the paper's 2h cells), 2 or 3");
        }
        let sx = self.particles.x_split;
        if sx > 4 {
            bail!("particles.x_split = {sx}: must be 0 (automatic) or 1 to 4 (grid cells along x per transverse cell)");
        }
        let support = 2.0 * self.h();
        for (k, &side) in self.domain.size.iter().enumerate() {
            // the same check (and message) as setup::params, made here so it fails before any output
            if side < 2.0 * support {
                bail!(
                    "domain.size[{k}] = {side} is smaller than two kernel supports (4h = {:.4}): raise the resolution or lower h_over_dr",
                    2.0 * support
                );
            }
        }
        if self.phases.is_empty() {
            bail!("no [[phase]] given: declare at least one fluid with density and viscosity");
        }
        if self.phases.len() > crate::params::MAX_PHASES {
            bail!("{} phases given: at most {} are supported", self.phases.len(), crate::params::MAX_PHASES);
        }
        // (a bad sound speed or gamma is named by the eos checks below)
        let b = self.stiffness();
        for (i, p) in self.phases.iter().enumerate() {
            if !(p.density > 0.0 && p.density.is_finite()) {
                bail!("phase[{i}].density = {}: must be a positive density (kg/m^3)", p.density);
            }
            if !(p.viscosity > 0.0 && p.viscosity.is_finite()) {
                bail!("phase[{i}].viscosity = {}: must be a positive dynamic viscosity (Pa s)", p.viscosity);
            }
            if b > 0.0 && b.is_finite() && !(p.initial_pressure.is_finite() && p.initial_pressure.abs() <= 0.1 * b) {
                bail!(
                    "phase[{i}].initial_pressure = {} Pa: must be finite and within 10% of the Tait stiffness B = rho_max c0^2 / gamma = {b:.4} Pa (a weakly compressible start, density within ~1.4% of rho0); lower it or raise eos.sound_speed",
                    p.initial_pressure
                );
            }
        }
        for (i, f) in self.fill.iter().enumerate() {
            if f.phase as usize >= self.phases.len() {
                bail!(
                    "fill[{i}].phase = {}: only {} phase(s) declared: use a phase index from 0 to {} or add a [[phase]]",
                    f.phase,
                    self.phases.len(),
                    self.phases.len() - 1
                );
            }
            let circle = f.radius != 0.0 || !f.center.is_empty();
            if circle {
                if !f.min.is_empty() || !f.max.is_empty() {
                    bail!(
                        "fill[{i}]: give either min and max (a box) or center and radius (a circle/sphere), not both"
                    );
                }
                if f.center.len() != d {
                    bail!("fill[{i}].center needs {d} entries (m)");
                }
                if !(f.radius > 0.0 && f.radius.is_finite()) {
                    bail!("fill[{i}].radius = {}: must be a positive length (m)", f.radius);
                }
            } else {
                if f.min.len() != d || f.max.len() != d {
                    bail!("fill[{i}]: min and max need {d} entries each (or give center and radius)");
                }
                if f.min.iter().zip(&f.max).any(|(a, b)| !(b > a)) {
                    bail!("fill[{i}]: max must exceed min on every axis");
                }
            }
            let (lo, hi) = f.bounds();
            if lo.iter().zip(&hi).zip(&self.domain.size).any(|((lo, hi), side)| !(*hi > 0.0 && *lo < *side)) {
                let bx: Vec<String> = self.domain.size.iter().map(|s| format!("[0, {s}]")).collect();
                bail!(
                    "fill[{i}] (min {:?}, max {:?}) lies entirely outside the box {}: move it inside or remove it",
                    lo,
                    hi,
                    bx.join(" x ")
                );
            }
        }
        let st = self.surface_tension.coefficient;
        if !(st >= 0.0 && st.is_finite()) {
            bail!("surface_tension.coefficient = {st}: must be >= 0 (N/m); 0 turns surface tension off");
        }
        if !CURVATURES.contains(&self.surface_tension.curvature.as_str()) {
            bail!(
                "surface_tension.curvature = \"{}\": choose one of {}",
                self.surface_tension.curvature,
                CURVATURES.iter().map(|c| format!("\"{c}\"")).collect::<Vec<_>>().join(", ")
            );
        }
        if !["laplacian", "monaghan"].contains(&self.viscous_term.as_str()) {
            bail!("viscous_term = \"{}\": choose \"laplacian\" or \"monaghan\"", self.viscous_term);
        }
        if !DENSITY_FORMS.contains(&self.density.as_str()) {
            bail!("density = \"{}\": choose \"summation\" or \"continuity\"", self.density);
        }
        if self.density == "continuity" && self.phases.len() > 1 {
            bail!(
                "density = \"continuity\" with {} phases: the continuity density is for single-phase scenes; use \"summation\" (Hu & Adams) for multiphase flow",
                self.phases.len()
            );
        }
        if self.particles.shifting > 0.0 && self.phases.len() > 1 {
            bail!("particles.shifting with {} phases: shifting would move particles across the interface; use it in single-phase scenes", self.phases.len());
        }
        if self.particles.transport_pressure > 0.0 && self.phases.len() > 1 {
            bail!(
                "particles.transport_pressure with {} phases: its shift would move particles across the interface; use it in single-phase scenes",
                self.phases.len()
            );
        }
        if st > 0.0 && self.phases.len() < 2 {
            bail!("surface_tension.coefficient = {st} in a one-phase scene: surface tension acts between phases; add a second [[phase]] or set it to 0");
        }
        let iv = &self.initial_velocity;
        match iv.kind.as_str() {
            "rest" => {}
            "drop_mode2" => {
                if d != 2 {
                    bail!("initial_velocity.kind = \"drop_mode2\" is a 2D field: use dim = 2");
                }
                if iv.center.len() != d {
                    bail!("initial_velocity.center needs {d} entries (m)");
                }
                if !(iv.r0 > 0.0 && iv.r0.is_finite() && iv.amplitude.is_finite()) {
                    bail!("initial_velocity: r0 must be a positive length (m) and amplitude finite (m/s)");
                }
            }
            "taylor_green" => {
                if d != 2 || !(self.is_periodic(0) && self.is_periodic(1)) {
                    bail!("initial_velocity.kind = \"taylor_green\" needs dim = 2 and domain.periodic = [true, true]");
                }
                if !iv.amplitude.is_finite() {
                    bail!("initial_velocity.amplitude must be finite (m/s)");
                }
            }
            other => bail!("initial_velocity.kind = \"{other}\": use \"rest\", \"drop_mode2\" or \"taylor_green\""),
        }
        let e = &self.eos;
        if !(e.sound_speed > 0.0 && e.sound_speed.is_finite()) {
            bail!("eos.sound_speed = {}: must be positive (m/s); about 10x the largest flow speed", e.sound_speed);
        }
        if !(e.gamma >= 1.0 && e.gamma <= 10.0) {
            bail!("eos.gamma = {}: must lie in [1, 10] (7 for water)", e.gamma);
        }
        if !(e.background_pressure >= 0.0 && e.background_pressure.is_finite()) {
            bail!("eos.background_pressure = {}: must be >= 0 (Pa)", e.background_pressure);
        }
        if !self.gravity.is_empty() && self.gravity.len() != d {
            bail!(
                "gravity has {} entries but dim = {d}: give one component (m/s^2) per axis or leave it out",
                self.gravity.len()
            );
        }
        let t = &self.time;
        if !(t.t_end > 0.0 && t.t_end.is_finite()) {
            bail!("time.t_end = {}: must be a positive time (s)", t.t_end);
        }
        if !(t.dt >= 0.0 && t.dt.is_finite()) {
            bail!("time.dt = {}: must be >= 0 (s); 0 selects the adaptive step", t.dt);
        }
        if !(t.cfl > 0.0 && t.cfl <= 1.0) {
            bail!("time.cfl = {}: must lie in (0, 1]", t.cfl);
        }
        if !(t.steady_tol >= 0.0) {
            bail!("time.steady_tol = {}: must be >= 0 (1/s)", t.steady_tol);
        }
        if !(self.output.vtk_interval >= 0.0 && self.output.vtk_interval.is_finite()) {
            bail!(
                "output.vtk_interval = {}: must be >= 0 (s); 0 writes a frame at every output time",
                self.output.vtk_interval
            );
        }
        if !(self.output.interval >= 0.0 && self.output.interval.is_finite()) {
            bail!("output.interval = {}: must be >= 0 (s)", self.output.interval);
        }
        Ok(())
    }

    /// Particle spacing dr (m).
    pub fn spacing(&self) -> f64 {
        self.domain.size[0] / self.particles.resolution as f64
    }

    /// Smoothing length h (m).
    pub fn h(&self) -> f64 {
        self.spacing() * self.particles.h_over_dr
    }

    /// Output interval (s), resolving the default.
    pub fn output_interval(&self) -> f64 {
        if self.output.interval > 0.0 {
            self.output.interval
        } else {
            self.time.t_end / 20.0
        }
    }

    /// Output intervals between VTU frames (>= 1).
    pub fn vtk_every(&self) -> usize {
        if self.output.vtk_interval <= 0.0 {
            1
        } else {
            ((self.output.vtk_interval / self.output_interval()).round() as usize).max(1)
        }
    }

    /// Is axis k periodic?
    pub fn is_periodic(&self, k: usize) -> bool {
        self.domain.periodic.get(k).copied().unwrap_or(false)
    }

    /// Largest reference density of any phase (kg/m^3), which sets the shared Tait stiffness.
    pub fn max_density(&self) -> f64 {
        self.phases.iter().map(|p| p.density).fold(0.0, f64::max)
    }

    /// The Tait stiffness B = c0^2 rho_max / gamma (Pa) that all phases share.
    pub fn stiffness(&self) -> f64 {
        crate::physics::eos::tait_b(self.eos.sound_speed, self.max_density(), self.eos.gamma)
    }

    /// Largest sound speed of any phase (m/s): sqrt(gamma B / rho0) with the shared stiffness
    /// B = c0^2 rho_max / gamma, i.e. c0 sqrt(rho_max / rho_min).
    pub fn max_sound_speed(&self) -> f64 {
        let rmax = self.max_density();
        let rmin = self.phases.iter().map(|p| p.density).fold(f64::INFINITY, f64::min);
        self.eos.sound_speed * (rmax / rmin).sqrt()
    }

    /// Largest speed expected from the scene's forcing (m/s): walls and the initial field.
    pub fn velocity_scale(&self) -> f64 {
        self.max_wall_speed().max(self.initial_velocity.amplitude.abs())
    }

    /// Compensated drift on? `particles.position_carry`; "auto": with more than one phase.
    pub fn position_carry(&self) -> bool {
        match self.particles.position_carry.as_str() {
            "on" => true,
            "off" => false,
            _ => self.phases.len() > 1,
        }
    }

    /// Does the scene have a free surface? Its `particles` (all phases) fill less than
    /// [`FILLED_FRACTION`] of the box, n dr^D < FILLED_FRACTION x volume: the rest is empty.
    pub fn has_free_surface(&self, particles: u64) -> bool {
        let volume: f64 = self.domain.size.iter().product();
        (particles as f64) * self.spacing().powi(self.dim as i32) < FILLED_FRACTION * volume
    }

    /// Free-fall speed across the box, sqrt(2 |g| L_max) (m/s; 0 without gravity): the velocity
    /// scale of a gravity-driven flow such as a dam break.
    pub fn free_fall_speed(&self) -> f64 {
        let g = self.gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
        let l = self.domain.size.iter().copied().fold(0.0, f64::max);
        (2.0 * g * l).sqrt()
    }

    /// Largest wall speed (m/s): the velocity scale of a lid-driven flow.
    pub fn max_wall_speed(&self) -> f64 {
        self.domain
            .wall_velocity
            .ordered()
            .iter()
            .map(|(_, v)| v.iter().map(|x| x * x).sum::<f64>().sqrt())
            .fold(0.0, f64::max)
    }

    /// Reynolds number U L rho / mu for a lid-driven scene (U = largest wall speed, L = size[0]).
    pub fn reynolds(&self) -> f64 {
        let p = &self.phases[0];
        self.max_wall_speed() * self.domain.size[0] * p.density / p.viscosity
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn default_scene_is_valid() {
        let s = Scene::default_cavity();
        s.validate().unwrap();
        assert_eq!(s.particles.resolution, 64);
        assert!((s.reynolds() - 100.0).abs() < 1e-9);
    }
    #[test]
    fn overrides_apply_and_reject_unknown_keys() {
        let s = Scene::default_cavity();
        let t = s.with_overrides(&["eos.sound_speed=20".into(), "phase.0.viscosity = 0.001".into()]).unwrap();
        assert_eq!(t.eos.sound_speed, 20.0);
        assert_eq!(t.phases[0].viscosity, 0.001);
        let e = s.with_overrides(&["eos.speed=3".into()]).unwrap_err().to_string();
        assert!(e.contains("unknown key `eos.speed`"), "{e}");
    }
    #[test]
    fn syntax_error_has_line_and_column() {
        let e = Scene::from_toml("version = 1\ndim = = 2\n", "x.toml").unwrap_err().to_string();
        assert!(e.starts_with("x.toml: line 2, column"), "{e}");
        assert!(!e.contains('\n'));
    }
}
