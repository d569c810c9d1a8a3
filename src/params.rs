//! The constants of one simulation, as one `#[repr(C)]` plain-old-data struct.
//!
//! This is the single source of truth shared by both backends: the CPU backend reads it
//! directly, the CUDA backend uploads the very same bytes once (the mirror declaration is
//! `struct Params` in `kernels/common.cuh`; `tests/params_layout.rs` checks both agree).
//! All quantities are SI: metres, seconds, kilograms, pascals.

use bytemuck::{Pod, Zeroable};

/// Maximum number of phases (fluids) a scene may declare.
pub const MAX_PHASES: usize = 4;

/// Wall bit for the low side of axis `k` (x_min = bit 0, x_max = bit 1, y_min = bit 2, ...).
pub const fn wall_bit(axis: usize, high: bool) -> u32 {
    1 << (2 * axis + high as usize)
}

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Params {
    /// Spatial dimension, 2 or 3.
    pub dim: u32,
    /// Number of fluid particles.
    pub n: u32,
    /// Grid cells along each axis (1 on unused axes).
    pub ncell: [u32; 3],
    /// Total number of grid cells.
    pub ncell_total: u32,
    /// Bit mask of the box walls that carry ghost (mirror) particles, see [`wall_bit`].
    pub walls: u32,
    /// Number of phases in use (1 for single-phase scenes).
    pub nphase: u32,
    /// Smoothing length h (m); the kernel support radius is 2h.
    pub h: f32,
    /// Kernel support radius 2h (m), the smallest grid cell size.
    pub support: f32,
    /// Bit k set: axis k is periodic (no walls on it; positions wrap, neighbours seen across).
    pub periodic: u32,
    /// Wendland C2 normalisation alpha_d: 7/(4 pi h^2) in 2D, 21/(16 pi h^3) in 3D.
    pub w_norm: f32,
    /// Gradient factor -5 alpha_d / h^2: grad_i W_ij = gfac (1 - q/2)^3 r_ij.
    pub gfac: f32,
    /// Viscous regulariser eta^2 = (0.01 h)^2 (m^2).
    pub eta2: f32,
    /// Background pressure added to the equation of state (Pa).
    pub p_background: f32,
    /// Tait exponent gamma (-).
    pub gamma: f32,
    /// Lower corner of the box (m).
    pub box_lo: [f32; 3],
    /// Upper corner of the box (m).
    pub box_hi: [f32; 3],
    /// 1 / cell size along each axis (1/m): 1/(2h), or ncell/L on a periodic axis so the cells
    /// tile the period exactly.
    pub inv_cell: [f32; 3],
    /// Body acceleration (m/s^2).
    pub gravity: [f32; 3],
    /// Velocity of each wall (m/s), indexed by wall bit number: [x_min, x_max, y_min, y_max, z_min, z_max].
    pub wall_vel: [[f32; 3]; 6],
    /// Particle mass of each phase (kg in 3D, kg/m in 2D).
    pub mass: [f32; MAX_PHASES],
    /// Reference density of each phase (kg/m^3).
    pub rho0: [f32; MAX_PHASES],
    /// Dynamic viscosity of each phase (Pa s).
    pub mu: [f32; MAX_PHASES],
    /// Tait stiffness B of each phase (Pa): one B = c0^2 rho_max / gamma for all phases, so the
    /// phases share one pressure scale (Hu & Adams); the lighter phases are the stiffer in sound speed.
    pub eos_b: [f32; MAX_PHASES],
    /// Surface-tension coefficient sigma (N/m); 0 = no surface tension stages.
    pub st_coef: f32,
    /// Colour-gradient magnitude above which a particle's interface normal is reliable (1/m).
    pub st_eps: f32,
    /// Particle-shifting coefficient A (0 = off).
    pub shift_a: f32,
    /// 1: negative pressures are clamped to zero after the equation of state (free surfaces,
    /// `eos.clamp_negative`); 0: off.
    pub clamp_negative: u32,
    /// Viscous term: 0 = Laplacian (Morris / Hu & Adams), 1 = Monaghan-Cleary-Gingold (d + 2).
    pub visc_form: u32,
    /// Neighbour-grid cells per support radius m: the cells are at least 2h/m wide and the
    /// search visits the (2m + 1)^(d-1) rows around a particle's cell, each clipped along x to
    /// the support circle (m = 1: the paper's 2h cells).
    pub cell_div: u32,
    /// Cell size along each axis (m): 1 / inv_cell.
    pub cell_size: [f32; 3],
    /// Grid cells per support radius along x, m s (`particles.x_split` = s): the x cells are s
    /// times narrower than the transverse ones, so the clipped rows carry fewer candidates.
    pub cell_div_x: u32,
    /// Padding of the x clipping of a row (m): 1e-4 of the transverse cell, far above float32
    /// rounding, so the clipping never drops a candidate the distance test would keep.
    pub clip_pad_x: f32,
    /// Surface tension: how the curvature is taken (`surface_tension.curvature`), bit flags
    /// [`Params::CURV_INTERFACE`] (carried to the interface), [`Params::CURV_MEAN`] (its kernel
    /// mean, a third pass) and [`Params::CURV_TANGENT`] (the divergence normalised by the
    /// tangential second moment); 0 = Adami's reproducing divergence at the particle.
    pub st_curvature: u32,
    /// Density: 0 = summation (sigma_i = sum_j W_ij every step), 1 = continuity (sigma_i
    /// evolved by d sigma_i/dt = sum_j v_ij . grad W_ij from the force pass).
    pub density_form: u32,
    /// Continuity density: the summation replaces the predictor and corrector on every step
    /// whose number (counted from 1) is a multiple of this; 0 = never.
    pub density_resum: u32,
    /// Transport-velocity background pressure p_t (Pa; `particles.transport_pressure`, 0 = off):
    /// with p_t > 0 the drift's shift is -(dt^2 / 2) (p_t / m_i) sum_j (V_i^2 + V_j^2) grad W_ij
    /// (Adami, Hu & Adams 2013) instead of the Skillen form of `shift_a`.
    pub shift_pt: f32,
    /// 1: compensated drift (`particles.position_carry`): each particle keeps the rounding
    /// remainder of its float32 position and adds it to its next step; 0: plain float32 drift.
    pub pos_carry: u32,
}

impl Params {
    /// [`Params::st_curvature`]: the curvature carried to the interface along the normal.
    pub const CURV_INTERFACE: u32 = 1;
    /// [`Params::st_curvature`]: the curvature replaced by its kernel mean.
    pub const CURV_MEAN: u32 = 2;
    /// [`Params::st_curvature`]: the divergence normalised by the tangential second moment.
    pub const CURV_TANGENT: u32 = 4;

    /// Surface tension with a per-particle scratch buffer beside the curvature: the other
    /// phase's kernel shares ([`Params::CURV_INTERFACE`]), which the kernel mean
    /// ([`Params::CURV_MEAN`]) then reuses for the raw curvatures.
    pub fn curvature_scratch(&self) -> bool {
        self.st_coef > 0.0 && self.st_curvature & (Self::CURV_INTERFACE | Self::CURV_MEAN) != 0
    }

    /// Surface tension with the curvature carried to the interface, which needs the table that
    /// turns a kernel share into the distance to the interface.
    pub fn curvature_depth_table(&self) -> bool {
        self.st_coef > 0.0 && self.st_curvature & Self::CURV_INTERFACE != 0
    }

    pub fn dim(&self) -> usize {
        self.dim as usize
    }
    /// Does each drift carry a shift (Skillen shifting or the transport-velocity pressure)?
    pub fn shifting(&self) -> bool {
        self.shift_a > 0.0 || self.shift_pt > 0.0
    }
    /// Largest kinematic viscosity mu / rho0 of the phases (m^2/s): the viscous time-step limit.
    pub fn nu_max(&self) -> f32 {
        (0..self.nphase as usize).map(|i| self.mu[i] / self.rho0[i]).fold(0.0f32, f32::max)
    }
    /// Phase of particle i given the (possibly empty, single-phase) phase array.
    #[inline(always)]
    pub fn phase_of(phase: &[u32], i: usize) -> usize {
        if phase.is_empty() {
            0
        } else {
            phase[i] as usize
        }
    }
    /// Walls within one support radius of `x` (one entry per axis), as a wall-bit mask.
    #[inline(always)]
    pub fn near_walls(&self, x: &[f32]) -> u32 {
        let mut m = 0u32;
        for (k, &c) in x.iter().enumerate() {
            if c - self.box_lo[k] < self.support {
                m |= wall_bit(k, false);
            }
            if self.box_hi[k] - c < self.support {
                m |= wall_bit(k, true);
            }
        }
        m & self.walls
    }

    /// Does the image mask `s` mirror axis `k` (through its low or its high wall)?
    #[inline(always)]
    pub fn mirrors_axis(s: u32, k: usize) -> bool {
        s & (0b11 << (2 * k)) != 0
    }

    /// Is mask `s` a valid set of walls to mirror through (never both walls of one axis)?
    #[inline(always)]
    pub fn valid_mirror(s: u32) -> bool {
        s & (s >> 1) & 0b01_0101 == 0
    }

    /// Coordinate `k` of the ghost image of a particle at `x` through the walls in mask `s`.
    #[inline(always)]
    pub fn mirror_coord(&self, k: usize, s: u32, x: f32) -> f32 {
        if s & wall_bit(k, false) != 0 {
            2.0 * self.box_lo[k] - x
        } else if s & wall_bit(k, true) != 0 {
            2.0 * self.box_hi[k] - x
        } else {
            x
        }
    }

    /// Component `k` of 2 x the mean velocity of the walls in mask `s`: a ghost image of a
    /// particle with velocity v moves at this - v (no-slip); 0 for s = 0.
    pub fn twice_wall_velocity(&self, s: u32, k: usize) -> f32 {
        let cnt = s.count_ones();
        if cnt == 0 {
            return 0.0;
        }
        let sum: f32 = (0..6).filter(|b| s & (1 << b) != 0).map(|b| self.wall_vel[b][k]).sum();
        sum * (2.0 / cnt as f32)
    }

    pub fn has_wall(&self, axis: usize, high: bool) -> bool {
        self.walls & wall_bit(axis, high) != 0
    }
}
