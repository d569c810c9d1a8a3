//! The `Backend` trait that both the rayon CPU backend and the CUDA backend implement, and the
//! selection between them (`--backend auto|cpu|cuda`).

pub mod cpu;
pub mod cuda;
pub mod slab;

use crate::params::Params;
use crate::setup::ParticleSet;
use anyhow::Result;
use serde::Serialize;
use std::time::Duration;

/// A remainder to an output time within this fraction of the step is the rounding of the summed
/// steps (12,000 steps of 2.5e-5 s fall 2.9e-14 s short of 0.3 s), not a step: the step before
/// it is stretched to land on the target. Mirrored by `clip_dt` in kernels/common.cuh.
pub const LAND_TOL: f64 = 1e-6;

/// Particle fields downloaded from a backend, in the backend's current (cell-sorted) order.
/// `id` is each particle's index in the initial [`ParticleSet`], so backends can be compared.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    pub dim: usize,
    pub time: f64,
    pub step: u64,
    pub id: Vec<u32>,
    pub pos: Vec<f32>,
    pub vel: Vec<f32>,
    pub rho: Vec<f32>,
    pub p: Vec<f32>,
    pub phase: Vec<u32>,
}

impl Snapshot {
    pub fn len(&self) -> usize {
        self.id.len()
    }
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// A copy with particles in `id` order.
    pub fn by_id(&self) -> Snapshot {
        let d = self.dim;
        let n = self.len();
        let mut out = Snapshot { dim: d, time: self.time, step: self.step, ..Default::default() };
        out.id = (0..n as u32).collect();
        out.pos = vec![0.0; n * d];
        out.vel = vec![0.0; n * d];
        out.rho = vec![0.0; n];
        out.p = vec![0.0; n];
        out.phase = vec![0; n];
        for (k, &id) in self.id.iter().enumerate() {
            let i = id as usize;
            out.pos[i * d..(i + 1) * d].copy_from_slice(&self.pos[k * d..(k + 1) * d]);
            out.vel[i * d..(i + 1) * d].copy_from_slice(&self.vel[k * d..(k + 1) * d]);
            out.rho[i] = self.rho[k];
            out.p[i] = self.p[k];
            out.phase[i] = self.phase[k];
        }
        out
    }
}

/// Whole-field diagnostics, reduced on the backend.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Diagnostics {
    /// Simulated time (s).
    pub t: f64,
    /// Time step of the last step (s).
    pub dt: f64,
    /// Steps taken so far.
    pub step: u64,
    /// Kinetic energy sum 1/2 m |v|^2 (J, or J/m in 2D).
    pub kinetic_energy: f64,
    /// Largest particle speed (m/s).
    pub max_speed: f64,
    /// Largest |rho/rho0 - 1|.
    pub max_density_dev: f64,
    /// Largest rho/rho0 - 1 (compression only; what a free-surface scene is checked against).
    pub max_compression: f64,
    /// Mean |rho/rho0 - 1|.
    pub mean_density_dev: f64,
    /// Fluid particles.
    pub particles: u64,
    /// Particles that crossed a wall during a drift (and were reflected back) since the start.
    pub wall_crossings: u64,
    /// Particles with a non-finite position or velocity.
    pub non_finite: u64,
    /// Fewest and most neighbours (particles and wall ghosts within the support, self included)
    /// of any particle: a void or a clump shows here.
    pub neighbours_min: NeighbourExtreme,
    pub neighbours_max: NeighbourExtreme,
    /// Wall-clock seconds of the run loop when this output was reached (0 at the start; a
    /// resumed run goes on from its checkpoint's last row). Set by the solver, not the backend;
    /// not physics: the one column that differs between two runs of the same scene.
    pub wall_s: f64,
}

/// A neighbour-count extreme: the count, and the particle (id, position) that has it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct NeighbourExtreme {
    pub count: u32,
    pub id: u32,
    pub pos: [f32; 3],
}

impl NeighbourExtreme {
    pub fn new(count: u32, id: u32, x: &[f32]) -> Self {
        let mut pos = [0.0; 3];
        pos[..x.len()].copy_from_slice(x);
        NeighbourExtreme { count, id, pos }
    }
}

/// Whole-field statistics shared by both backends (the GPU downloads the fields at output times).
#[derive(Clone, Copy, Debug, Default)]
pub struct FieldStats {
    pub kinetic_energy: f64,
    pub max_speed: f64,
    pub max_density_dev: f64,
    pub mean_density_dev: f64,
    pub non_finite: u64,
    pub max_compression: f64,
}

/// The density field a reduction gets: number densities sigma (the backends' own arrays) or
/// mass densities rho = m sigma (a [`Snapshot`]'s).
#[derive(Clone, Copy)]
pub enum Density<'a> {
    Number(&'a [f32]),
    Mass(&'a [f32]),
}

/// Reduce interleaved positions and velocities (`dim` components each) and densities; `phase`
/// is empty for single-phase scenes.
pub fn reduce_fields(dim: usize, pos: &[f32], vel: &[f32], density: Density, phase: &[u32], p: &Params) -> FieldStats {
    use rayon::prelude::*;
    let (n, dens) = match density {
        Density::Number(s) | Density::Mass(s) => (s.len(), s),
    };
    let number = matches!(density, Density::Number(_));
    let (ke, u2max, devmax, devsum, nonfin, comp) = (0..n)
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| {
            let v = &vel[i * dim..(i + 1) * dim];
            let x = &pos[i * dim..(i + 1) * dim];
            let s = dens[i];
            let ph = Params::phase_of(phase, i);
            let (mass, rho0) = (p.mass[ph] as f64, p.rho0[ph] as f64);
            let u2: f64 = v.iter().map(|&c| (c as f64) * (c as f64)).sum();
            let rho = if number { mass * s as f64 } else { s as f64 };
            let rel = rho / rho0 - 1.0;
            let dev = rel.abs();
            let bad = !(v.iter().chain(x.iter()).all(|c| c.is_finite()) && s.is_finite());
            (0.5 * mass * u2, u2, dev, dev, bad as u64, rel.max(0.0))
        })
        .reduce(
            || (0.0, 0.0, 0.0, 0.0, 0, 0.0),
            |a, b| (a.0 + b.0, a.1.max(b.1), a.2.max(b.2), a.3 + b.3, a.4 + b.4, a.5.max(b.5)),
        );
    FieldStats {
        kinetic_energy: ke,
        max_speed: u2max.sqrt(),
        max_density_dev: devmax,
        mean_density_dev: devsum / n.max(1) as f64,
        non_finite: nonfin,
        max_compression: comp,
    }
}

/// Accumulated wall time per stage of the step (the `Counters` of rapier/salva).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Counters {
    pub steps: u64,
    pub integrate: Duration,
    pub sort: Duration,
    pub cell_ranges: Duration,
    pub density: Duration,
    pub surface_tension: Duration,
    pub forces: Duration,
    pub reductions: Duration,
    pub total: Duration,
}

impl Counters {
    pub fn stages(&self) -> [(&'static str, Duration); 7] {
        [
            ("sort (hash + sort + reorder)", self.sort),
            ("cell ranges", self.cell_ranges),
            ("density + EOS", self.density),
            ("colour gradient + curvature", self.surface_tension),
            ("forces", self.forces),
            ("integration", self.integrate),
            ("reductions (dt)", self.reductions),
        ]
    }
}

/// Identification of a backend for reports.
#[derive(Clone, Debug, Serialize)]
pub struct BackendInfo {
    /// "cpu" or "cuda".
    pub kind: String,
    /// CPU model and thread count, or GPU name.
    pub device: String,
    /// Threads per block (CUDA only).
    pub block_size: Option<u32>,
    /// Where the kernels came from (CUDA only): "nvcc PTX" or "NVRTC".
    pub kernels: Option<String>,
}

/// Time stepping control handed to the backend.
#[derive(Clone, Copy, Debug)]
pub struct Stepping {
    /// Fixed step (s); 0 = adaptive.
    pub dt_fixed: f64,
    /// Factors of the adaptive limits.
    pub limits: crate::physics::timestep::Limits,
    /// Largest sound speed of any phase (m/s).
    pub c0: f64,
    /// Surface-tension step limit (s); infinite without surface tension.
    pub dt_surface: f64,
}

impl Stepping {
    /// The next step: the fixed one, or the adaptive limits for the largest |v|^2 and |a|^2 of
    /// the particles (what kernels/common.cuh's finish_step computes on the GPU).
    pub fn dt_from(&self, p: &Params, u2max: f32, a2max: f32) -> f64 {
        if self.dt_fixed > 0.0 {
            return self.dt_fixed;
        }
        let c = crate::physics::timestep::candidates(
            &self.limits,
            p.h as f64,
            self.c0,
            (u2max as f64).sqrt(),
            p.nu_max() as f64,
            (a2max as f64).sqrt(),
        );
        c.min().min(self.dt_surface)
    }
}

/// One solver backend: owns the particle state and advances it.
pub trait Backend {
    fn info(&self) -> BackendInfo;
    /// Simulated time (s).
    fn time(&self) -> f64;
    /// Steps taken.
    fn steps(&self) -> u64;
    /// Advance until `t_target` (landing on it exactly: the last step is shortened) or until
    /// `max_steps` more steps were taken. Returns the number of steps taken.
    fn advance(&mut self, t_target: f64, max_steps: u64) -> Result<u64>;
    /// Download the particle fields.
    fn snapshot(&mut self) -> Result<Snapshot>;
    /// Reduce the diagnostics.
    fn diagnostics(&mut self) -> Result<Diagnostics>;
    /// Per-stage timers.
    fn counters(&self) -> Counters;
    /// Bytes of particle and grid storage held by the backend. On the GPU the driver's figure
    /// (free memory before and after the allocation), which is rounded to the driver's
    /// allocation granularity: 32 MiB for both 65,536 and 262,144 particles on an H100, so
    /// meaningful per particle only from about a million particles (see [`Self::allocated_bytes`]).
    fn memory_bytes(&self) -> u64;
    /// Bytes of the buffers the backend allocated, by construction (exact at any size; on the
    /// CPU the same as [`Self::memory_bytes`]).
    fn allocated_bytes(&self) -> u64 {
        self.memory_bytes()
    }
    /// Everything needed to continue the run exactly: the integrator state in the current order.
    fn checkpoint(&mut self) -> Result<Checkpoint>;
    /// Continue from a checkpoint of a backend built for the same scene. The particles are put
    /// in cell order ([`Checkpoint::in_cell_order`]: unchanged for a checkpoint a backend wrote,
    /// reordered for one built otherwise), and the cell grid and the summation density are built,
    /// so [`Backend::diagnostics`] and [`Backend::snapshot`] report the restored state at once.
    fn restore(&mut self, c: &Checkpoint) -> Result<()>;
    /// Like [`Backend::restore`], but the checkpoint may hold any number of particles (the MPI
    /// driver: particles migrate between ranks and halos change every step). Backends that cannot
    /// resize in place return an error; the caller then rebuilds the backend with
    /// [`create`] and [`Backend::restore`]s it.
    fn reload(&mut self, c: &Checkpoint) -> Result<()> {
        let _ = c;
        anyhow::bail!("the {} backend cannot change its particle count in place: rebuild it", self.info().kind)
    }
    /// Domain decomposition (`sphgpu mpi-run`, [`slab`]): take out the particles that `cut`
    /// sends to the neighbours, as records (with [`slab::SlabMode::Migrate`] they leave the
    /// backend and the halo copies are dropped; with [`slab::SlabMode::Halo`] they are copies).
    /// `bounds`: every slab bound (ranks + 1).
    fn slab_split(&mut self, cut: &slab::SlabCut, bounds: &[f64]) -> Result<slab::SlabOut>;
    /// Append the particles of `records` (halo copies when `halo`: dropped by the next migrate).
    fn slab_append(&mut self, records: &[u32], halo: bool) -> Result<()>;
    /// Largest |v|^2 and |a|^2 over the particles that are not halo copies, and the step state.
    fn slab_state(&mut self) -> Result<slab::SlabState>;
    /// Set the (unclipped) next step, in place of the backend's own choice (s).
    fn set_next_dt(&mut self, dt: f64) -> Result<()>;
}

/// The integrator state of a run: positions, velocities and accelerations in the backend's
/// current (cell-sorted) order, so a resumed CPU run repeats the uninterrupted one bit for bit.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Checkpoint {
    pub dim: usize,
    pub t: f64,
    pub step: u64,
    /// The (unclipped) step the run would take next (s).
    pub dt_next: f64,
    pub dt_last: f64,
    pub crossings: u64,
    pub id: Vec<u32>,
    pub pos: Vec<f32>,
    pub vel: Vec<f32>,
    pub acc: Vec<f32>,
    /// Empty in single-phase scenes.
    pub phase: Vec<u32>,
    /// Particle-shifting displacement of the next drift; empty without shifting.
    pub shift: Vec<f32>,
    /// `density = "continuity"`: the number density sigma and its rate from the last force pass
    /// (both part of the state then); empty with the summation density.
    pub sigma: Vec<f32>,
    pub dsig: Vec<f32>,
    /// Compensated drift: the float32 remainder of each position (d per particle); empty
    /// without it. A run that has it resumes a checkpoint without it (an older file) from zero
    /// remainders, and one that has not drops them (less than half a float32 spacing each).
    pub carry: Vec<f32>,
}

impl Checkpoint {
    /// This checkpoint's particles in cell order (stable: the order within a cell is kept) and
    /// the cell offsets of that order (`ncell_total + 1` entries: cell c holds the particles
    /// `start[c]..start[c + 1]`, as the sort writes them). A backend writes its checkpoint in the
    /// order of its last sort, so the reordering is normally the identity and no copy is made.
    pub fn in_cell_order(&self, p: &Params) -> (std::borrow::Cow<'_, Checkpoint>, Vec<u32>) {
        let d = self.dim;
        let hash: Vec<usize> = self.pos.chunks_exact(d).map(|x| cpu::cell_hash_of(p, x) as usize).collect();
        let (start, order) = counting_sort(&hash, p.ncell_total as usize);
        let start: Vec<u32> = start.into_iter().map(|s| s as u32).collect();
        if order.iter().enumerate().all(|(k, &i)| k == i) {
            return (std::borrow::Cow::Borrowed(self), start);
        }
        let per = |v: &[f32], w: usize| -> Vec<f32> {
            if v.is_empty() {
                return Vec::new();
            }
            order.iter().flat_map(|&i| v[i * w..(i + 1) * w].iter().copied()).collect()
        };
        let c = Checkpoint {
            dim: d,
            t: self.t,
            step: self.step,
            dt_next: self.dt_next,
            dt_last: self.dt_last,
            crossings: self.crossings,
            id: order.iter().map(|&i| self.id[i]).collect(),
            pos: per(&self.pos, d),
            vel: per(&self.vel, d),
            acc: per(&self.acc, d),
            phase: if self.phase.is_empty() { Vec::new() } else { order.iter().map(|&i| self.phase[i]).collect() },
            shift: per(&self.shift, d),
            sigma: per(&self.sigma, 1),
            dsig: per(&self.dsig, 1),
            carry: per(&self.carry, d),
        };
        (std::borrow::Cow::Owned(c), start)
    }

    /// Check that this checkpoint fits a backend of `n` particles in `dim` dimensions.
    pub fn check(&self, n: usize, dim: usize, multiphase: bool, shifting: bool, continuity: bool) -> Result<()> {
        let nd = n * dim;
        if self.dim != dim || self.id.len() != n || self.pos.len() != nd || self.vel.len() != nd || self.acc.len() != nd
        {
            anyhow::bail!(
                "checkpoint holds {} particles in {}D but the scene makes {n} in {dim}D: resume with the scene the checkpoint was written for",
                self.id.len(),
                self.dim
            );
        }
        let (has_phase, has_shift) = (!self.phase.is_empty(), !self.shift.is_empty());
        if multiphase != has_phase || shifting != has_shift {
            anyhow::bail!(
                "checkpoint and scene disagree on phases or particle shifting: resume with the original scene"
            );
        }
        if (has_phase && self.phase.len() != n) || (has_shift && self.shift.len() != nd) {
            anyhow::bail!(
                "checkpoint's phase or shift array ({} / {} values) does not fit its {n} particles in {dim}D: the file is damaged; resume from another checkpoint",
                self.phase.len(),
                self.shift.len()
            );
        }
        if !self.carry.is_empty() && self.carry.len() != nd {
            anyhow::bail!(
                "checkpoint's position remainders ({} values) do not fit its {n} particles in {dim}D: the file is damaged; resume from another checkpoint",
                self.carry.len()
            );
        }
        let want = if continuity { n } else { 0 };
        if self.sigma.len() != want || self.dsig.len() != want {
            anyhow::bail!(
                "checkpoint and scene disagree on the density (summation or continuity): resume with the original scene"
            );
        }
        Ok(())
    }
}

/// A stable counting sort of items by their bin `keys[i] < nbins`: the CSR offsets (`nbins + 1`
/// entries; bin b holds `order[start[b]..start[b + 1]]`) and the items in bin order, in their
/// given order within a bin.
/// Knuth's two-sum: s = fl(a + b) and the exact rounding error e, a + b = s + e (any order of
/// magnitude; no fused or reassociated operation may touch it). kernels/common.cuh's
/// `two_sum` is the same sequence.
#[inline(always)]
pub(crate) fn two_sum(a: f32, b: f32) -> (f32, f32) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

pub(crate) fn counting_sort(keys: &[usize], nbins: usize) -> (Vec<usize>, Vec<usize>) {
    let mut start = vec![0usize; nbins + 1];
    for &b in keys {
        start[b + 1] += 1;
    }
    for b in 1..start.len() {
        start[b] += start[b - 1];
    }
    let mut fill = start.clone();
    let mut order = vec![0usize; keys.len()];
    for (i, &b) in keys.iter().enumerate() {
        order[fill[b]] = i;
        fill[b] += 1;
    }
    (start, order)
}

/// Pressure and the force loop's (p / sigma^2, 1 / sigma^2) of a particle of phase `ph` at
/// number density `sigma` (both backends' host code; kernels/common.cuh `tait` on the device).
#[inline(always)]
pub(crate) fn pressure_terms(p: &Params, ph: usize, sigma: f32) -> (f32, [f32; 2]) {
    let mut pr = crate::physics::eos::pressure(p.mass[ph] * sigma, p.rho0[ph], p.eos_b[ph], p.gamma, p.p_background);
    if p.clamp_negative != 0 {
        pr = pr.max(0.0); // free surface: no tension
    }
    let is2 = 1.0 / (sigma * sigma);
    (pr, [pr * is2, is2])
}

/// The pressure of each (single-phase) particle at number density `sigma[i]`: the snapshots of
/// the continuity density, whose stored pressure is the predictor's.
pub(crate) fn pressures(p: &Params, sigma: &[f32]) -> Vec<f32> {
    sigma.iter().map(|&s| pressure_terms(p, 0, s).0).collect()
}

/// Which backend the user asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// CUDA when a device is present, else CPU.
    Auto,
    Cpu,
    Cuda,
}

impl BackendChoice {
    /// The backend this choice runs on this machine: `Auto` becomes CUDA when a device is
    /// usable, else the CPU.
    pub fn resolve(self) -> BackendChoice {
        match self {
            BackendChoice::Auto if cuda::device_available() => BackendChoice::Cuda,
            BackendChoice::Auto => BackendChoice::Cpu,
            other => other,
        }
    }
}

/// Options that reach the backend constructor.
#[derive(Clone, Copy, Debug)]
pub struct BackendOptions {
    pub choice: BackendChoice,
    /// Threads per block for the CUDA kernels.
    pub block_size: u32,
    /// Time every stage of every step (CUDA: events between stages, no graphs; slower).
    pub profile: bool,
    /// CUDA threads per particle in the neighbour loops (power of two <= 32); None = automatic
    /// (or the SPHGPU_TPP environment variable).
    pub threads_per_particle: Option<u32>,
    /// CUDA: compile the kernels with relaxed float arithmetic (`--fast-math`: flush-to-zero,
    /// approximate square root and division; docs/performance.md has its speed and accuracy).
    /// The CPU backend ignores it.
    pub fast_math: bool,
}

impl Default for BackendOptions {
    fn default() -> Self {
        BackendOptions {
            choice: BackendChoice::Auto,
            block_size: 256,
            profile: false,
            threads_per_particle: None,
            fast_math: false,
        }
    }
}

/// Build the selected backend over the initial particle set.
pub fn create(
    opts: &BackendOptions,
    params: &Params,
    set: &ParticleSet,
    stepping: Stepping,
) -> Result<Box<dyn Backend>> {
    match opts.choice.resolve() {
        BackendChoice::Cuda => cuda::create(params, set, stepping, opts),
        _ => cpu::create(params, set, stepping),
    }
}

#[cfg(test)]
mod tests {
    use super::Checkpoint;

    /// Arrays that do not hold one entry per particle are refused with a message, not a panic
    /// in the reordering of the restore.
    #[test]
    fn a_checkpoint_whose_arrays_do_not_fit_its_particles_is_refused() {
        let c = Checkpoint {
            dim: 2,
            id: vec![0, 1],
            pos: vec![0.0; 4],
            vel: vec![0.0; 4],
            acc: vec![0.0; 4],
            shift: vec![0.0; 4],
            ..Default::default()
        };
        assert!(c.check(2, 2, false, true, false).is_ok());
        let short_vel = Checkpoint { vel: vec![0.0; 3], ..c.clone() };
        assert!(short_vel.check(2, 2, false, true, false).unwrap_err().to_string().contains("2 particles in 2D"));
        let short_shift = Checkpoint { shift: vec![0.0; 3], ..c.clone() };
        let e = short_shift.check(2, 2, false, true, false).unwrap_err().to_string();
        assert!(e.contains("does not fit its 2 particles") && e.contains("damaged"), "{e}");
        let odd_carry = Checkpoint { carry: vec![0.0; 3], ..c.clone() };
        let e = odd_carry.check(2, 2, false, true, false).unwrap_err().to_string();
        assert!(e.contains("position remainders (3 values)") && e.contains("damaged"), "{e}");
        let odd_phase = Checkpoint { phase: vec![0], ..c };
        assert!(odd_phase.check(2, 2, true, true, false).unwrap_err().to_string().contains("1 / 4 values"));
    }
}
