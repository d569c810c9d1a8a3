//! The rayon CPU backend. It runs the same algorithm as the CUDA backend, stage by stage
//! (cell hash, sort by cell, cell start/end, density, forces, kick-drift-kick), so the two can be
//! compared step by step. Generic over the dimension `D`.
//!
//! Walls are ghost (mirror) particles generated on the fly: when particle i lies within 2h of a
//! wall, each neighbour j is also seen through that wall (and through the corner/edge where i is
//! near two or three walls), at the mirrored position with the same density and pressure and the
//! no-slip velocity 2 u_wall - v_j. Since |x_i - x_j| <= |x_i - x_j'| for a mirror image j' of a
//! particle on the same side, every image within 2h of i belongs to a neighbour j found in the
//! 3^D cells around i, so this is exactly the set of ghosts regenerated every step from the fluid
//! particles within 2h of a wall, without storing them.

use super::{Backend, BackendInfo, Counters, Diagnostics, NeighbourExtreme, Snapshot, Stepping};
use crate::params::Params;
use crate::physics::kernel;
use crate::setup::ParticleSet;
use anyhow::{bail, Result};
use rayon::prelude::*;
use std::time::Instant;

pub fn create(params: &Params, set: &ParticleSet, stepping: Stepping) -> Result<Box<dyn Backend>> {
    match params.dim {
        2 => Ok(Box::new(Cpu::<2>::new(params, set, stepping)?)),
        3 => Ok(Box::new(Cpu::<3>::new(params, set, stepping)?)),
        d => bail!("dimension {d} is not supported (2 or 3)"),
    }
}

/// The CPU model from /proc/cpuinfo (the architecture where there is none).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// Host-side CPU name for reports.
pub fn cpu_name() -> String {
    format!("{}, {} rayon threads", cpu_model(), rayon::current_num_threads())
}

/// Everything the neighbour loop reads: positions and the cell ranges.
struct View<'a, const D: usize> {
    p: &'a Params,
    x: &'a [[f32; D]],
    /// CSR offsets: the particles of cell c are `start[c]..start[c + 1]`.
    start: &'a [u32],
}

/// `x.floor() as i32` without the libm call: the x86-64 baseline has no SSE4.1 `roundss`, so
/// `f32::floor` is a call to `floorf`, 6% of a CPU step in the neighbour loop's row clipping
/// (perf, 65,536 particles). The same value for every f32: truncation toward zero corrected
/// down for negative non-integers; NaN and the saturating ends behave as the cast after floorf.
#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    if (t as f32) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

#[inline(always)]
fn cell_coord<const D: usize>(p: &Params, x: &[f32; D]) -> [i32; D] {
    let mut c = [0i32; D];
    for k in 0..D {
        let v = floor_i32((x[k] - p.box_lo[k]) * p.inv_cell[k]);
        c[k] = v.clamp(0, p.ncell[k] as i32 - 1);
    }
    c
}

#[inline(always)]
fn cell_hash<const D: usize>(p: &Params, c: &[i32; D]) -> u32 {
    let mut h = 0u32;
    for k in (0..D).rev() {
        h = h * p.ncell[k] + c[k] as u32;
    }
    h
}

/// The cell hash of a position of either dimension (`x.len()` components; the kernels'
/// `cell_hash(cell_coord(x))`), for host code that does not know D at compile time.
pub(super) fn cell_hash_of(p: &Params, x: &[f32]) -> u32 {
    match x {
        [a, b] => cell_hash(p, &cell_coord(p, &[*a, *b])),
        [a, b, c] => cell_hash(p, &cell_coord(p, &[*a, *b, *c])),
        _ => unreachable!("positions have 2 or 3 components"),
    }
}

#[inline(always)]
fn mirror<const D: usize>(p: &Params, x: &[f32; D], s: u32) -> [f32; D] {
    let mut y = *x;
    for k in 0..D {
        y[k] = p.mirror_coord(k, s, x[k]);
    }
    y
}

impl<const D: usize> View<'_, D> {
    /// Call `f(j, r_ij, r^2, mirror_mask)` for every real neighbour and every ghost image of a
    /// neighbour within the support of particle i (i itself and its own images included).
    ///
    /// Cells along x are contiguous in the sorted order, so a row of cells is one index range
    /// `start[first]..start[last + 1]`. With m cells per support the rows c - m ..= c + m of the
    /// transverse axes are visited (3 in 2D, 9 in 3D for the paper's m = 1); a row whose cells lie
    /// farther than the support is skipped and the others are clipped along x to the half-width
    /// the support circle leaves there. The clipping is padded, so it removes only candidates
    /// that would fail the distance test anyway: the same neighbours, in the same order, as the
    /// unclipped 3^(d-1) rows of the paper when m = 1. kernels/common.cuh mirrors this loop.
    #[inline(always)]
    fn visit(&self, i: usize, mut f: impl FnMut(usize, [f32; D], f32, u32)) {
        let p = self.p;
        let xi = self.x[i];
        let near = p.near_walls(&xi);
        let c = cell_coord(p, &xi);
        let s2 = p.support * p.support;
        let m = p.cell_div as i32;
        let w = 2 * m + 1;
        let nrow = w.pow(D as u32 - 1);
        let nx = p.ncell[0] as i32;
        let periodic_x = p.periodic & 1 != 0;
        for o in 0..nrow {
            let mut nc = c;
            let mut shift = [0.0f32; D];
            let mut rem = o;
            let mut inside = true;
            let mut gap2 = 0.0f32;
            for k in 1..D {
                nc[k] += rem % w - m;
                rem /= w;
                let n = p.ncell[k] as i32;
                gap2 += row_gap(p, k, nc[k], xi[k]).powi(2);
                if nc[k] < 0 || nc[k] >= n {
                    if p.periodic & (1 << k) != 0 {
                        shift[k] = if nc[k] < 0 { -(p.box_hi[k] - p.box_lo[k]) } else { p.box_hi[k] - p.box_lo[k] };
                        nc[k] = nc[k].rem_euclid(n);
                    } else {
                        inside = false;
                    }
                }
            }
            if !inside || gap2 >= s2 {
                continue;
            }
            let (xlo, xhi) = row_span(p, xi[0], s2 - gap2, c[0]);
            // up to three x segments: the part inside the box, and across a periodic seam the
            // wrapped cells below 0 and above nx - 1
            let nseg = if periodic_x { 3 } else { 1 };
            for sg in 0..nseg {
                let lx = p.box_hi[0] - p.box_lo[0];
                let (lo, hi, sx) = match sg {
                    0 => (xlo.max(0), xhi.min(nx - 1), 0.0f32),
                    1 => (xlo + nx, nx - 1, -lx),
                    _ => (0, xhi - nx, lx),
                };
                if lo > hi {
                    continue;
                }
                nc[0] = lo;
                shift[0] = sx;
                let h0 = cell_hash(p, &nc) as usize;
                let h1 = h0 + (hi - lo) as usize;
                for j in self.start[h0] as usize..self.start[h1 + 1] as usize {
                    let mut xj = self.x[j];
                    let mut r = [0.0f32; D];
                    let mut r2 = 0.0f32;
                    for k in 0..D {
                        xj[k] += shift[k];
                        r[k] = xi[k] - xj[k];
                        r2 += r[k] * r[k];
                    }
                    if r2 < s2 {
                        f(j, r, r2, 0);
                        if near != 0 {
                            // iterate the non-empty subsets of the near walls
                            let mut s = near;
                            while s != 0 {
                                if Params::valid_mirror(s) {
                                    let y = mirror(p, &xj, s);
                                    let mut ri = [0.0f32; D];
                                    let mut ri2 = 0.0f32;
                                    for k in 0..D {
                                        ri[k] = xi[k] - y[k];
                                        ri2 += ri[k] * ri[k];
                                    }
                                    if ri2 < s2 {
                                        f(j, ri, ri2, s);
                                    }
                                }
                                s = (s - 1) & near;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Padding of the row clipping, as a fraction of the transverse cell size: far above float32
/// rounding, so the clipping never drops a candidate the distance test would keep (the x
/// padding, `Params::clip_pad_x`, is set from it in `setup::params`).
pub(crate) const CLIP_PAD: f32 = 1e-4;

/// Lower bound of the distance along axis k from coordinate `xk` to the particles of row `row`
/// (an unwrapped cell index: a periodic image's row lies beyond the box). Edge rows of a walled
/// axis reach to infinity outward, since particles on or past a wall are clamped into them.
#[inline(always)]
fn row_gap(p: &Params, k: usize, row: i32, xk: f32) -> f32 {
    let cs = p.cell_size[k];
    let n = p.ncell[k] as i32;
    let walled = p.periodic & (1 << k) == 0;
    let lo = p.box_lo[k] + row as f32 * cs;
    let below = if walled && row <= 0 { 0.0 } else { lo - xk };
    let above = if walled && row >= n - 1 { 0.0 } else { xk - (lo + cs) };
    (below.max(above) - CLIP_PAD * cs).max(0.0)
}

/// Cells c0 - m s ..= c0 + m s of a row (unwrapped x indices, `Params::cell_div_x` = m s) that meet the support half-width
/// sqrt(hw2) around x0. On a walled axis x0 is first clamped into the box: a particle past a
/// wall sits in the edge cell (cell_coord clamps it), and its own cell and its neighbours' must
/// stay in the span.
#[inline(always)]
fn row_span(p: &Params, x0: f32, hw2: f32, c0: i32) -> (i32, i32) {
    let x0 = if p.periodic & 1 == 0 { x0.max(p.box_lo[0]).min(p.box_hi[0]) } else { x0 };
    let hw = hw2.sqrt() + p.clip_pad_x;
    let lo = floor_i32((x0 - hw - p.box_lo[0]) * p.inv_cell[0]);
    let hi = floor_i32((x0 + hw - p.box_lo[0]) * p.inv_cell[0]);
    let mx = p.cell_div_x as i32;
    (lo.max(c0 - mx), hi.min(c0 + mx))
}

/// dst[k] = src[index of keys[k]]: a per-particle array into the sort's new order (the index is
/// the low 32 bits of each sorted key).
fn gather<T: Copy + Send + Sync>(keys: &[u64], src: &[T], dst: &mut [T]) {
    dst.par_iter_mut().enumerate().with_min_len(4096).for_each(|(k, t)| *t = src[keys[k] as u32 as usize]);
}

/// Harmonic mean 2 a b / (a + b) of two viscosities (Hu & Adams; physics_notes (b)).
#[inline(always)]
pub fn harmonic_mean(a: f32, b: f32) -> f32 {
    2.0 * a * b / (a + b)
}

/// Raw pointer that may be shared between rayon tasks writing disjoint elements.
#[derive(Clone, Copy)]
struct SharedMut<T>(*mut T);
unsafe impl<T> Send for SharedMut<T> {}
unsafe impl<T> Sync for SharedMut<T> {}
impl<T> SharedMut<T> {
    /// # Safety
    /// Callers write disjoint elements only.
    #[inline(always)]
    unsafe fn write(&self, i: usize, v: T) {
        unsafe { *self.0.add(i) = v }
    }
}

pub struct Cpu<const D: usize> {
    p: Params,
    st: Stepping,
    x: Vec<[f32; D]>,
    v: Vec<[f32; D]>,
    a: Vec<[f32; D]>,
    sigma: Vec<f32>,
    pres: Vec<f32>,
    /// (p / sigma^2, 1 / sigma^2) per particle, for the force loop.
    pterm: Vec<[f32; 2]>,
    id: Vec<u32>,
    /// Phase of each particle; empty in single-phase scenes (nothing allocated, phase 0).
    phase: Vec<u32>,
    phase_tmp: Vec<u32>,
    /// Shift displacement of the next drift (particle shifting only; else empty).
    shift: Vec<[f32; D]>,
    /// Compensated drift (`pos_carry`): the part of each position float32 could not hold,
    /// x_true = x + xc, |xc| <= half a float32 spacing of x; and its copy for the sort (else
    /// both empty).
    xc: Vec<[f32; D]>,
    xc_tmp: Vec<[f32; D]>,
    /// Continuity density with shifting: the displacement the last drift applied, in the sort's
    /// order, and the density change it made, sum_j F_ij (s_i - s_j') . r_ij, which the closing
    /// kick adds to sigma as an increment, not as a rate (else both empty).
    shift_applied: Vec<[f32; D]>,
    dsig_shift: Vec<f32>,
    /// Colour gradient grad c and curvature div n (surface tension only; else empty).
    gradc: Vec<[f32; D]>,
    kappa: Vec<f32>,
    /// With [`Params::CURV_INTERFACE`] or [`Params::CURV_MEAN`] (else empty): the other phase's
    /// share of each particle's kernel (CURV_INTERFACE), then with CURV_MEAN the raw curvatures
    /// once the shares are used; the table that turns a share into the distance to the
    /// interface only with CURV_INTERFACE (else empty).
    cfrac: Vec<f32>,
    depth_table: Vec<f32>,
    /// `density = "continuity"`: d sigma/dt of the last force pass and the one being summed
    /// (else empty; sigma is then state, permuted by the sort, not recomputed).
    dsig: Vec<f32>,
    dsig_new: Vec<f32>,
    keys: Vec<u64>,
    hash: Vec<u32>,
    x_tmp: Vec<[f32; D]>,
    v_tmp: Vec<[f32; D]>,
    id_tmp: Vec<u32>,
    /// CSR cell offsets, ncell + 1 entries.
    cell_start: Vec<u32>,
    /// 2 * mean wall velocity per mirror mask.
    img_vel: Vec<[f32; D]>,
    t: f64,
    step: u64,
    dt_next: f64,
    dt_last: f64,
    crossings: u64,
    /// The cell table matches the positions (false after a slab split or append until the next
    /// step; a restore builds it).
    grid_valid: bool,
    counters: Counters,
}

impl<const D: usize> Cpu<D> {
    /// (fewest, most) neighbours of any particle (zero counts while the cell table is stale).
    fn neighbour_extremes(&self) -> (NeighbourExtreme, NeighbourExtreme) {
        if !self.grid_valid || self.x.is_empty() {
            return Default::default();
        }
        let view = View { p: &self.p, x: &self.x, start: &self.cell_start };
        let (lo, hi) = (0..self.x.len())
            .into_par_iter()
            .with_min_len(1024)
            .map(|i| {
                let mut c = 0u32;
                if self.x[i].iter().all(|v| v.is_finite()) {
                    view.visit(i, |_, _, _, _| c += 1);
                }
                ((c, i), (c, i))
            })
            .reduce(|| ((u32::MAX, 0), (0, 0)), |a, b| (a.0.min(b.0), a.1.max(b.1)));
        let ext = |(c, i): (u32, usize)| NeighbourExtreme::new(c, self.id[i], &self.x[i]);
        (ext(lo), ext(hi))
    }

    pub fn new(params: &Params, set: &ParticleSet, st: Stepping) -> Result<Self> {
        if set.dim != D {
            bail!("particle set is {}D but the backend is {D}D", set.dim);
        }
        let n = set.len();
        let mut x = vec![[0.0f32; D]; n];
        let mut v = vec![[0.0f32; D]; n];
        for i in 0..n {
            x[i].copy_from_slice(&set.pos[i * D..(i + 1) * D]);
            v[i].copy_from_slice(&set.vel[i * D..(i + 1) * D]);
        }
        let nc = params.ncell_total as usize;
        let img_vel = (0..64).map(|s| std::array::from_fn(|k| params.twice_wall_velocity(s, k))).collect();
        let multi = params.nphase > 1;
        let st_on = params.st_coef > 0.0;
        let phase = if multi { set.phase.clone() } else { Vec::new() };
        let mut me = Cpu {
            p: *params,
            st,
            x,
            v,
            a: vec![[0.0; D]; n],
            sigma: vec![0.0; n],
            pres: vec![0.0; n],
            pterm: vec![[0.0; 2]; n],
            id: (0..n as u32).collect(),
            phase_tmp: vec![0; phase.len()],
            phase,
            gradc: if st_on { vec![[0.0; D]; n] } else { Vec::new() },
            shift: if params.shifting() { vec![[0.0; D]; n] } else { Vec::new() },
            xc: if params.pos_carry != 0 { vec![[0.0; D]; n] } else { Vec::new() },
            xc_tmp: if params.pos_carry != 0 { vec![[0.0; D]; n] } else { Vec::new() },
            shift_applied: if params.shifting() && params.density_form != 0 { vec![[0.0; D]; n] } else { Vec::new() },
            dsig_shift: if params.shifting() && params.density_form != 0 { vec![0.0; n] } else { Vec::new() },
            kappa: if st_on { vec![0.0; n] } else { Vec::new() },
            cfrac: if params.curvature_scratch() { vec![0.0; n] } else { Vec::new() },
            depth_table: if params.curvature_depth_table() {
                kernel::plane_depth_table(D, kernel::DEPTH_TABLE_LEN)
            } else {
                Vec::new()
            },
            dsig: if params.density_form != 0 { vec![0.0; n] } else { Vec::new() },
            dsig_new: if params.density_form != 0 { vec![0.0; n] } else { Vec::new() },
            keys: vec![0; n],
            hash: vec![0; n],
            x_tmp: vec![[0.0; D]; n],
            v_tmp: vec![[0.0; D]; n],
            id_tmp: vec![0; n],
            cell_start: vec![0; nc + 1],
            grid_valid: false,
            img_vel,
            t: 0.0,
            step: 0,
            dt_next: 0.0,
            dt_last: 0.0,
            crossings: 0,
            counters: Counters::default(),
        };
        me.evaluate(0.0, true);
        me.dsig.copy_from_slice(&me.dsig_new);
        me.grid_valid = true;
        me.dt_next = me.next_dt();
        Ok(me)
    }

    /// Every per-particle array resized to n particles (kept ones unchanged).
    fn resize(&mut self, n: usize) {
        if n == self.x.len() {
            return;
        }
        for v in [&mut self.x, &mut self.v, &mut self.a, &mut self.x_tmp, &mut self.v_tmp] {
            v.resize(n, [0.0; D]);
        }
        for v in [&mut self.sigma, &mut self.pres] {
            v.resize(n, 0.0);
        }
        self.pterm.resize(n, [0.0; 2]);
        for v in [&mut self.id, &mut self.id_tmp, &mut self.hash] {
            v.resize(n, 0);
        }
        self.keys.resize(n, 0);
        if self.p.nphase > 1 {
            self.phase.resize(n, 0);
            self.phase_tmp.resize(n, 0);
        }
        if self.p.pos_carry != 0 {
            self.xc.resize(n, [0.0; D]);
            self.xc_tmp.resize(n, [0.0; D]);
        }
        if self.p.shifting() {
            self.shift.resize(n, [0.0; D]);
            if self.p.density_form != 0 {
                self.shift_applied.resize(n, [0.0; D]);
                self.dsig_shift.resize(n, 0.0);
            }
        }
        if self.p.density_form != 0 {
            self.dsig.resize(n, 0.0);
            self.dsig_new.resize(n, 0.0);
        }
        if self.p.st_coef > 0.0 {
            self.gradc.resize(n, [0.0; D]);
            self.kappa.resize(n, 0.0);
            // by the scene's flags, not by emptiness: a backend holding no particle (an MPI
            // rank's slab) has an empty cfrac that must grow again
            if self.p.curvature_scratch() {
                self.cfrac.resize(n, 0.0);
            }
        }
        self.p.n = n as u32;
    }

    /// Sort, cell ranges, density and forces at the current positions and velocities, `dt` the
    /// step being taken (the continuity density's predictor); `initial`: the first evaluation,
    /// whose density is the summation with either density form (as `Cuda::enqueue_step`).
    fn evaluate(&mut self, dt: f32, initial: bool) {
        self.sort();
        self.cell_ranges();
        if self.p.density_form != 0 && !initial && !self.resum_due() {
            self.predicted_pressure(dt);
        } else {
            self.density();
        }
        if self.p.st_coef > 0.0 {
            self.colour_gradient();
            self.curvature();
            if self.p.st_curvature & Params::CURV_MEAN != 0 {
                self.curvature_mean();
            }
        }
        self.forces();
    }

    /// Continuity density: is the step being taken (number self.step + 1) a re-summation?
    fn resum_due(&self) -> bool {
        let k = self.p.density_resum as u64;
        self.p.density_form != 0 && k > 0 && (self.step + 1) % k == 0
    }

    fn sort(&mut self) {
        let t0 = Instant::now();
        let p = &self.p;
        let x = &self.x;
        self.keys.par_iter_mut().enumerate().with_min_len(4096).for_each(|(i, k)| {
            let h = cell_hash(p, &cell_coord(p, &x[i]));
            *k = ((h as u64) << 32) | i as u64;
        });
        self.keys.par_sort_unstable();
        let keys = &self.keys;
        let (v, id) = (&self.v, &self.id);
        (&mut self.x_tmp, &mut self.v_tmp, &mut self.id_tmp, &mut self.hash)
            .into_par_iter()
            .enumerate()
            .with_min_len(4096)
            .for_each(|(k, (xt, vt, it, ht))| {
                let j = keys[k] as u32 as usize;
                *xt = x[j];
                *vt = v[j];
                *it = id[j];
                *ht = (keys[k] >> 32) as u32;
            });
        std::mem::swap(&mut self.x, &mut self.x_tmp);
        std::mem::swap(&mut self.v, &mut self.v_tmp);
        std::mem::swap(&mut self.id, &mut self.id_tmp);
        if !self.phase.is_empty() {
            gather(&self.keys, &self.phase, &mut self.phase_tmp);
            std::mem::swap(&mut self.phase, &mut self.phase_tmp);
        }
        if !self.dsig.is_empty() {
            // continuity density: sigma and its rate are state, carried in the new order (pres
            // and dsig_new, rewritten before they are read, are the scratch)
            let keys = &self.keys;
            let (sg, ds) = (&self.sigma, &self.dsig);
            (&mut self.pres, &mut self.dsig_new).into_par_iter().enumerate().with_min_len(4096).for_each(
                |(k, (a, b))| {
                    let j = keys[k] as u32 as usize;
                    *a = sg[j];
                    *b = ds[j];
                },
            );
            std::mem::swap(&mut self.sigma, &mut self.pres);
            std::mem::swap(&mut self.dsig, &mut self.dsig_new);
        }
        if !self.xc.is_empty() {
            gather(&self.keys, &self.xc, &mut self.xc_tmp);
            std::mem::swap(&mut self.xc, &mut self.xc_tmp);
        }
        if !self.shift_applied.is_empty() {
            // the shift the drift just applied, in the new order (read by the force pass for its
            // density change; `shift` itself is rewritten there before the next drift reads it)
            gather(&self.keys, &self.shift, &mut self.shift_applied);
        }
        self.counters.sort += t0.elapsed();
    }

    /// CSR cell offsets from the sorted hashes: particle k writes `start[c] = k` for every cell c
    /// in (hash[k-1], hash[k]], so empty cells get offsets too and no clearing pass is needed.
    fn cell_ranges(&mut self) {
        let t0 = Instant::now();
        let n = self.hash.len();
        let ncell = self.p.ncell_total;
        let hash = &self.hash;
        let start = SharedMut(self.cell_start.as_mut_ptr());
        (0..n + 1).into_par_iter().with_min_len(8192).for_each(move |k| {
            let prev = if k == 0 { 0 } else { hash[k - 1] + 1 };
            let cur = if k == n { ncell } else { hash[k] };
            // SAFETY: the intervals (hash[k-1], hash[k]] of different k are disjoint, so every
            // element of `start` is written by exactly one task.
            for c in prev..=cur {
                unsafe { start.write(c as usize, k as u32) };
            }
        });
        self.counters.cell_ranges += t0.elapsed();
    }

    fn density(&mut self) {
        let t0 = Instant::now();
        let view = View { p: &self.p, x: &self.x, start: &self.cell_start };
        let p = &self.p;
        let inv_h = 1.0 / p.h;
        let phase = &self.phase;
        (&mut self.sigma, &mut self.pres, &mut self.pterm).into_par_iter().enumerate().with_min_len(256).for_each(
            |(i, (s, pr, pt))| {
                let mut sum = 0.0f32;
                view.visit(i, |_, _, r2, _| sum += kernel::w(r2, inv_h, p.w_norm));
                *s = sum;
                (*pr, *pt) = super::pressure_terms(p, Params::phase_of(phase, i), sum);
            },
        );
        self.counters.density += t0.elapsed();
    }

    /// Continuity density: the pressure of the predicted sigma* = sigma + dt dsig (dsig from
    /// the last force pass), which the force pass of this step reads; the closing kick corrects
    /// sigma with this pass's rate (see [`Self::kick`]). No neighbour loop.
    fn predicted_pressure(&mut self, dt: f32) {
        let t0 = Instant::now();
        let p = &self.p;
        let (sigma, dsig) = (&self.sigma, &self.dsig);
        (&mut self.pres, &mut self.pterm).into_par_iter().enumerate().with_min_len(4096).for_each(|(i, (pr, pt))| {
            (*pr, *pt) = super::pressure_terms(p, 0, sigma[i] + dt * dsig[i]);
        });
        self.counters.density += t0.elapsed();
    }

    fn forces(&mut self) {
        let t0 = Instant::now();
        let view = View { p: &self.p, x: &self.x, start: &self.cell_start };
        let p = &self.p;
        let (pterm, v, img_vel, phase) = (&self.pterm, &self.v, &self.img_vel, &self.phase);
        let (sigma, kappa) = (&self.sigma, &self.kappa);
        let surface = !kappa.is_empty();
        let inv_h = 1.0 / p.h;
        let multi = !phase.is_empty();
        let shifting = !self.shift.is_empty();
        let gravity_on = p.gravity.iter().any(|g| *g != 0.0);
        let x = &self.x;
        // the shift of the next drift: Skillen's -A h |v| dt grad C, or with a transport pressure
        // -(dt^2 / 2) (p_t / m_i) sum_j (V_i^2 + V_j^2) grad W_ij (Adami, Hu & Adams 2013)
        let transport = p.shift_pt > 0.0;
        let shift_scale = if transport {
            0.5 * p.shift_pt * (self.dt_last * self.dt_last) as f32
        } else {
            p.shift_a * p.h * self.dt_last as f32
        };
        let shift_ptr = SharedMut(self.shift.as_mut_ptr());
        let monaghan = p.visc_form == 1;
        let continuity = !self.dsig_new.is_empty();
        let dsig_ptr = SharedMut(self.dsig_new.as_mut_ptr());
        // continuity density with shifting: the density change of the shift the last drift
        // applied, sum_j F_ij (s_i - s_j') . r_ij (s_j' mirrored for an image, as a velocity),
        // an increment the closing kick adds to sigma; not a rate, so that the next step's
        // predictor never sees it divided by a step it was not made in (a full shift drifted
        // in a short step would otherwise become a huge rate). The first evaluation has none.
        let applied = &self.shift_applied;
        let shift_inc = !applied.is_empty() && self.dt_last > 0.0;
        let dshift_ptr = SharedMut(self.dsig_shift.as_mut_ptr());
        self.a.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, ai)| {
            let mut grad_c = [0.0f32; D];
            // density-weighted colour gradient (Adami 2010 eq. 14-15), only where kappa_i != 0
            let csf = surface && kappa[i] != 0.0;
            let mut grad_cw = [0.0f32; D];
            let rho_i = p.mass[Params::phase_of(phase, i)] * sigma[i];
            let ti = pterm[i];
            let vi = v[i];
            let pi = Params::phase_of(phase, i);
            let xi = x[i];
            let mut acc = [0.0f32; D];
            let mut rate = 0.0f32; // continuity: d sigma_i/dt = sum_j f_ij v_ij . r_ij
            let mut dshift = 0.0f32; // with shifting: the density change of the applied shift
            view.visit(i, |j, r, r2, s| {
                let f = kernel::grad_factor(r2, inv_h, p.gfac);
                let tj = pterm[j];
                let ph_j = if multi { phase[j] as usize } else { pi };
                let cross = ph_j != pi;
                let mu = if multi { harmonic_mean(p.mu[pi], p.mu[ph_j]) } else { p.mu[0] };
                let mut pj = tj[0];
                if s != 0 && gravity_on {
                    // ghost pressure with the hydrostatic correction p_j + rho_j g.(x_ghost - x_j)
                    let xj = x[j];
                    let mut gd = 0.0f32;
                    for k in 0..D {
                        // only the mirrored (wall-normal) axes: the others may carry a periodic shift
                        if Params::mirrors_axis(s, k) {
                            gd += p.gravity[k] * (xi[k] - r[k] - xj[k]);
                        }
                    }
                    let rho_j = p.mass[ph_j] / tj[1].sqrt();
                    pj += rho_j * gd * tj[1];
                }
                // the other phase's density (cross-phase pressure and colour gradient only)
                let rho_j = if cross { p.mass[ph_j] * sigma[j] } else { 0.0 };
                let pres_term = if cross {
                    // across phases the density-weighted inter-particle pressure of Adami, Hu &
                    // Adams (2010): p~ = (rho_j p_i + rho_i p_j) / (rho_i + rho_j), ~ the light
                    // particle's pressure, so the heavy phase's pressure does not push the light
                    // phase away from the interface (physics_notes (c) 4)
                    let pbar = (rho_j * (ti[0] / ti[1]) + rho_i * (pj / tj[1])) / (rho_i + rho_j);
                    -(ti[1] + tj[1]) * pbar * f
                } else {
                    -(ti[0] + pj) * f
                };
                // v_i - v_j, with a ghost's no-slip velocity 2 u_wall - v_j
                let vj = v[j];
                let vij: [f32; D] =
                    std::array::from_fn(|k| vi[k] - if s == 0 { vj[k] } else { img_vel[s as usize][k] - vj[k] });
                let visc_f = mu * (ti[1] + tj[1]) * f;
                if continuity {
                    // the rate of the summation density with its mirror images: an image moves
                    // as the mirror of j (normal component reversed, tangential kept), not with
                    // the no-slip velocity of the viscous term
                    let mut vr = 0.0f32;
                    for k in 0..D {
                        let vjk = if Params::mirrors_axis(s, k) { -vj[k] } else { vj[k] };
                        vr += (vi[k] - vjk) * r[k];
                    }
                    rate += f * vr;
                    if shift_inc {
                        let (si, sj) = (applied[i], applied[j]);
                        let mut sr = 0.0f32;
                        for k in 0..D {
                            let sjk = if Params::mirrors_axis(s, k) { -sj[k] } else { sj[k] };
                            sr += (si[k] - sjk) * r[k];
                        }
                        dshift += f * sr;
                    }
                }
                if monaghan {
                    // central-force form (Monaghan, Cleary & Gingold 2006): (d + 2) (v_ij . r_ij) r_ij
                    let mut vr = 0.0f32;
                    for k in 0..D {
                        vr += vij[k] * r[k];
                    }
                    let vis = visc_f * (D as f32 + 2.0) * vr / (r2 + p.eta2);
                    for k in 0..D {
                        acc[k] += pres_term * r[k] + vis * r[k];
                    }
                } else {
                    let visc = visc_f * r2 / (r2 + p.eta2);
                    for k in 0..D {
                        acc[k] += pres_term * r[k] + visc * vij[k];
                    }
                }
                if csf && cross {
                    // grad c_i = sigma_i sum_j (1/sigma_i^2 + 1/sigma_j^2) c~_ij grad W_ij,
                    // c~_ij = rho_i / (rho_i + rho_j) for j in another phase (else 0)
                    let w = (ti[1] + tj[1]) * rho_i / (rho_i + rho_j) * f;
                    for k in 0..D {
                        grad_cw[k] += w * r[k];
                    }
                }
                if shifting {
                    // grad C_i = sum_j V_j grad W_ij, V_j = 1/sigma_j = sqrt(1/sigma_j^2); with a
                    // transport pressure sum_j (V_i^2 + V_j^2) grad W_ij
                    let w = if transport { f * (ti[1] + tj[1]) } else { f * tj[1].sqrt() };
                    for k in 0..D {
                        grad_c[k] += w * r[k];
                    }
                }
            });
            if shifting {
                // the per-particle factor of the scale: |v_i| (Skillen) or 1 / m_i (transport)
                let fac = if transport { 1.0 / p.mass[pi] } else { vi.iter().map(|c| c * c).sum::<f32>().sqrt() };
                let mut dr = [0.0f32; D];
                let mut m2 = 0.0f32;
                for k in 0..D {
                    dr[k] = -shift_scale * fac * grad_c[k];
                    m2 += dr[k] * dr[k];
                }
                let cap = 0.1 * p.h;
                if m2 > cap * cap {
                    let f = cap / m2.sqrt();
                    for c in dr.iter_mut() {
                        *c *= f;
                    }
                }
                // SAFETY: element i is written by the task that owns a[i] only.
                unsafe { shift_ptr.write(i, dr) };
            }
            if continuity {
                // SAFETY: element i is written by the task that owns a[i] only.
                unsafe { dsig_ptr.write(i, rate) };
                if !applied.is_empty() {
                    // SAFETY: as above (dsig_shift has n elements with continuity + shifting).
                    unsafe { dshift_ptr.write(i, dshift) };
                }
            }
            let inv_m = 1.0 / p.mass[pi];
            for k in 0..D {
                ai[k] = acc[k] * inv_m + p.gravity[k];
            }
            if csf {
                // CSF (Adami, Hu & Adams 2010): a = -sigma kappa grad c / rho
                // with grad c = sigma_i x the sum and rho = m sigma_i: -sigma kappa sum / m
                let fac = -p.st_coef * kappa[i] * inv_m;
                for k in 0..D {
                    ai[k] += fac * grad_cw[k];
                }
            }
        });
        self.counters.forces += t0.elapsed();
    }

    /// Interface normal direction (Adami, Hu & Adams 2010 eq. 14 with equal weights): the
    /// geometric colour gradient g_i = sigma_i sum_j (1/sigma_i^2 + 1/sigma_j^2) c_ij grad W_ij
    /// with c_ij = 1/2 for j in another phase, else 0, i.e. the density-weighted gradient of
    /// eq. 15 at density ratio 1. Its magnitude does not depend on the density ratio, so the
    /// reliability threshold |g| > eps = 0.01/h means the same on both sides of the interface
    /// (the weighted gradient of the light phase is rho_light/rho_heavy smaller and never passed
    /// it at ratio 1000, which left the heavy phase's curvature to a one-sided neighbourhood).
    /// The density-weighted gradient that carries the force is summed in [`Self::forces`].
    fn colour_gradient(&mut self) {
        let t0 = Instant::now();
        let view = View { p: &self.p, x: &self.x, start: &self.cell_start };
        let p = &self.p;
        let (pterm, sigma, phase) = (&self.pterm, &self.sigma, &self.phase);
        let inv_h = 1.0 / p.h;
        // one visit per particle: the colour gradient and, with the curvature carried to the
        // interface, the other phase's share of sum_j V_j W_ij (V_j = 1 / sigma_j)
        let share = self.p.st_curvature & Params::CURV_INTERFACE != 0;
        let colour = |i: usize| -> ([f32; D], f32) {
            let pi = phase[i];
            let mut acc = [0.0f32; D];
            let (mut oth, mut tot) = (0.0f32, 0.0f32);
            view.visit(i, |j, r, r2, _| {
                let other = phase[j] != pi;
                if share {
                    let w = kernel::w(r2, inv_h, p.w_norm) * pterm[j][1].sqrt();
                    tot += w;
                    if other {
                        oth += w;
                    }
                }
                if !other {
                    return;
                }
                let w = (pterm[i][1] + pterm[j][1]) * 0.5 * kernel::grad_factor(r2, inv_h, p.gfac);
                for k in 0..D {
                    acc[k] += w * r[k];
                }
            });
            for a in acc.iter_mut() {
                *a *= sigma[i];
            }
            (acc, if tot > 0.0 { oth / tot } else { 0.0 })
        };
        if share {
            (&mut self.gradc, &mut self.cfrac).into_par_iter().enumerate().with_min_len(256).for_each(|(i, (g, f))| {
                (*g, *f) = colour(i);
            });
        } else {
            self.gradc.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, g)| *g = colour(i).0);
        }
        self.counters.surface_tension += t0.elapsed();
    }

    /// Curvature by the reproducing divergence of the normal (Adami 2010 eq. 20):
    /// kappa_i = d sum_j (n_i - phi_ij n_j) . grad W_ij V_j / sum_j r_ij . grad W_ij V_j over
    /// pairs whose normals are both reliable (|grad c| > eps); phi = -1 across the interface.
    /// With [`Params::CURV_TANGENT`] the denominator is the tangential part of the second
    /// moment, kappa_i = (d - 1) sum_j (n_i - phi_ij n_j) . r_ij F_ij V_j / sum_j (r_ij^2 -
    /// (r_ij . n_i)^2) F_ij V_j: a unit normal field varies only along the interface (n . dn =
    /// 0), so only the tangential moment multiplies the curvature in the numerator, and the
    /// reliable neighbours of a particle near the edge of the interface band lie mostly along
    /// it, where Adami's isotropic normalisation (the full moment over d) overestimates kappa
    /// (by 6-10% on the droplet at 40-320 across, scripts/droplet/csf_decompose.py). Both
    /// agree for an isotropic neighbourhood.
    fn curvature(&mut self) {
        let t0 = Instant::now();
        let view = View { p: &self.p, x: &self.x, start: &self.cell_start };
        let p = &self.p;
        let (pterm, gradc, phase) = (&self.pterm, &self.gradc, &self.phase);
        let table = &self.depth_table;
        let inv_h = 1.0 / p.h;
        let eps2 = p.st_eps * p.st_eps;
        let interface = p.st_curvature & Params::CURV_INTERFACE != 0;
        let tangent = p.st_curvature & Params::CURV_TANGENT != 0;
        let dfac = if tangent { D as f32 - 1.0 } else { D as f32 };
        let unit = |g: &[f32; D]| -> Option<[f32; D]> {
            let m2: f32 = g.iter().map(|c| c * c).sum();
            if m2 > eps2 {
                let inv = 1.0 / m2.sqrt();
                let mut n = *g;
                for c in n.iter_mut() {
                    *c *= inv;
                }
                Some(n)
            } else {
                None
            }
        };
        // particle i's curvature; `share`: its kernel share of the other phase (CURV_INTERFACE)
        let kappa_of = |i: usize, share: f32| -> f32 {
            let Some(ni) = unit(&gradc[i]) else {
                return 0.0;
            };
            let (mut num, mut den) = (0.0f32, 0.0f32);
            view.visit(i, |j, r, r2, s| {
                let Some(mut nj) = unit(&gradc[j]) else { return };
                // a ghost image carries the mirrored normal
                for k in 0..D {
                    if Params::mirrors_axis(s, k) {
                        nj[k] = -nj[k];
                    }
                }
                let phi = if phase[j] == phase[i] { 1.0 } else { -1.0 };
                // V_j grad W_ij = F r_ij / sigma_j, and 1/sigma_j = sqrt(pterm[j][1])
                let fv = kernel::grad_factor(r2, inv_h, p.gfac) * pterm[j][1].sqrt();
                let mut dot = 0.0f32;
                for k in 0..D {
                    dot += (ni[k] - phi * nj[k]) * r[k];
                }
                num += dot * fv;
                den += if tangent {
                    // the moment across the normal: r^2 - (r . n_i)^2
                    let rn: f32 = (0..D).map(|k| r[k] * ni[k]).sum();
                    (r2 - rn * rn) * fv
                } else {
                    r2 * fv
                };
            });
            let k = if den != 0.0 { dfac * num / den } else { 0.0 };
            if k != 0.0 && interface {
                // the curvature of the interface, not of the level set through the particle: a
                // particle d inside its phase sees kappa = (D-1)/(R -+ d) on a circle / sphere
                // of radius R, so kappa_interface = kappa / (1 + d kappa / (D - 1))
                let d = p.h * kernel::depth_of(table, share);
                let q = 1.0 + d * k / (D as f32 - 1.0);
                if q > 0.25 {
                    return k / q;
                }
            }
            k
        };
        if p.st_curvature & Params::CURV_MEAN != 0 {
            // the raw curvature replaces the particle's own share, read first (as the CUDA
            // kernel does); curvature_mean then writes kappa
            self.cfrac.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, c)| *c = kappa_of(i, *c));
        } else {
            let cfrac = &self.cfrac;
            self.kappa
                .par_iter_mut()
                .enumerate()
                .with_min_len(256)
                .for_each(|(i, kap)| *kap = kappa_of(i, if interface { cfrac[i] } else { 0.0 }));
        }
        self.counters.surface_tension += t0.elapsed();
    }

    /// [`Params::CURV_MEAN`] (`surface_tension.curvature = "interface_mean"`, `"tangent_mean"`):
    /// each particle's curvature replaced by its kernel mean over the particles that have one, kappa_i <- sum_j s_ij
    /// kappa_j V_j W_ij / sum_j V_j W_ij (j with kappa_j != 0, i itself included; s_ij = -1
    /// across the interface, where the other side's curvature has the other sign). The
    /// per-particle estimate carries a noise at the particle scale that grows with the
    /// exposure of the particle to the other phase, as its colour gradient does, so their
    /// product overestimates the force; the mean decorrelates them (docs/validation.md, "The
    /// curvature's noise"). It reads the raw curvatures the curvature pass left in `cfrac` in
    /// place of the shares it had used (the CUDA backend does the same in its buffers).
    fn curvature_mean(&mut self) {
        let t0 = Instant::now();
        let view = View { p: &self.p, x: &self.x, start: &self.cell_start };
        let p = &self.p;
        let (pterm, phase, raw) = (&self.pterm, &self.phase, &self.cfrac);
        let inv_h = 1.0 / p.h;
        self.kappa.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, kap)| {
            if raw[i] == 0.0 {
                *kap = 0.0;
                return;
            }
            let (mut num, mut den) = (0.0f32, 0.0f32);
            view.visit(i, |j, _r, r2, _s| {
                if raw[j] == 0.0 {
                    return;
                }
                let wv = kernel::w(r2, inv_h, p.w_norm) * pterm[j][1].sqrt();
                let sgn = if phase[j] == phase[i] { 1.0 } else { -1.0 };
                num += sgn * raw[j] * wv;
                den += wv;
            });
            *kap = if den > 0.0 { num / den } else { raw[i] };
        });
        self.counters.surface_tension += t0.elapsed();
    }

    /// v += dt/2 a; x += dt v, reflecting particles that crossed a wall. Returns crossings.
    /// With the compensated drift the step is added to x + xc exactly (two-sum) and the
    /// rounding remainder kept in xc, so steps below float32's spacing of x are not lost.
    fn kick_drift(&mut self, dt: f32) -> u64 {
        let t0 = Instant::now();
        let p = &self.p;
        let a = &self.a;
        let shift = &self.shift;
        // one particle: its position, velocity, acceleration, index and (compensated) carry
        let one = |x: &mut [f32; D], v: &mut [f32; D], a: &[f32; D], i: usize, mut xc: Option<&mut [f32; D]>| {
            let mut c = 0u64;
            if dt <= 0.0 {
                xc = None; // a zero-length step leaves the remainders as they are
            }
            for k in 0..D {
                v[k] += 0.5 * dt * a[k];
                let mut e = 0.0f32;
                if let Some(xc) = xc.as_deref() {
                    let mut d = dt * v[k];
                    if !shift.is_empty() {
                        d += shift[i][k];
                    }
                    (x[k], e) = super::two_sum(x[k], d + xc[k]);
                } else {
                    x[k] += dt * v[k];
                    if !shift.is_empty() {
                        x[k] += shift[i][k];
                    }
                }
                if p.periodic & (1 << k) != 0 {
                    let l = p.box_hi[k] - p.box_lo[k];
                    let w = if x[k] < p.box_lo[k] {
                        l
                    } else if x[k] >= p.box_hi[k] {
                        -l
                    } else {
                        0.0
                    };
                    if w != 0.0 {
                        let (y, f) = super::two_sum(x[k], w);
                        (x[k], e) = (y, e + f);
                    }
                } else if x[k] < p.box_lo[k] || x[k] > p.box_hi[k] {
                    let wall = if x[k] < p.box_lo[k] { p.box_lo[k] } else { p.box_hi[k] };
                    // the mirror image 2 wall - (x + e) of the true position
                    let (y, f) = super::two_sum(2.0 * wall, -x[k]);
                    (x[k], e) = (y, f - e);
                    v[k] = -v[k];
                    c += 1;
                }
                if let Some(xc) = xc.as_deref_mut() {
                    xc[k] = e;
                }
            }
            c
        };
        let crossed: u64 = if self.xc.is_empty() {
            (&mut self.x, &mut self.v)
                .into_par_iter()
                .zip(a.par_iter())
                .enumerate()
                .with_min_len(4096)
                .map(|(i, ((x, v), a))| one(x, v, a, i, None))
                .sum()
        } else {
            (&mut self.x, &mut self.v, &mut self.xc)
                .into_par_iter()
                .zip(a.par_iter())
                .enumerate()
                .with_min_len(4096)
                .map(|(i, ((x, v, xc), a))| one(x, v, a, i, Some(xc)))
                .sum()
        };
        self.counters.integrate += t0.elapsed();
        crossed
    }

    /// v += dt/2 a; with the continuity density also the corrector sigma += dt dsig of this
    /// step's force pass (sigma^{n+1} = sigma^n + dt dsig(x^{n+1}, v^{n+1/2})).
    fn kick(&mut self, dt: f32) {
        let t0 = Instant::now();
        self.v.par_iter_mut().zip(self.a.par_iter()).with_min_len(4096).for_each(|(v, a)| {
            for k in 0..D {
                v[k] += 0.5 * dt * a[k];
            }
        });
        if !self.dsig.is_empty() {
            // a re-summation step's sigma already is the summation at the new positions
            if !self.resum_due() {
                // with shifting also the density change of the shift this step's drift applied
                let ds = &self.dsig_shift;
                self.sigma.par_iter_mut().zip(self.dsig_new.par_iter()).enumerate().with_min_len(4096).for_each(
                    |(i, (s, d))| {
                        *s += dt * d;
                        if !ds.is_empty() {
                            *s += ds[i];
                        }
                    },
                );
            }
            std::mem::swap(&mut self.dsig, &mut self.dsig_new);
        }
        self.counters.integrate += t0.elapsed();
    }

    /// Adaptive step from the current velocities and accelerations (or the fixed step).
    fn next_dt(&mut self) -> f64 {
        if self.st.dt_fixed > 0.0 {
            return self.st.dt_fixed;
        }
        let t0 = Instant::now();
        let (u2, a2) = self
            .v
            .par_iter()
            .zip(self.a.par_iter())
            .with_min_len(4096)
            .map(|(v, a)| {
                let mut u2 = 0.0f32;
                let mut a2 = 0.0f32;
                for k in 0..D {
                    u2 += v[k] * v[k];
                    a2 += a[k] * a[k];
                }
                (u2, a2)
            })
            .reduce(|| (0.0, 0.0), |x, y| (x.0.max(y.0), x.1.max(y.1)));
        self.counters.reductions += t0.elapsed();
        self.st.dt_from(&self.p, u2, a2)
    }

    /// One kick-drift-kick step of length dt.
    fn step(&mut self, dt: f64) {
        let t0 = Instant::now();
        let dtf = dt as f32;
        self.crossings += self.kick_drift(dtf);
        self.dt_last = dt; // the shifting displacement of the next drift scales with this step
        self.evaluate(dtf, false);
        self.kick(dtf);
        self.t += dt;
        self.step += 1;
        self.dt_next = self.next_dt();
        self.counters.steps += 1;
        self.counters.total += t0.elapsed();
        self.grid_valid = true;
    }
}

impl<const D: usize> Backend for Cpu<D> {
    fn info(&self) -> BackendInfo {
        BackendInfo { kind: "cpu".into(), device: cpu_name(), block_size: None, kernels: None }
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn steps(&self) -> u64 {
        self.step
    }
    fn advance(&mut self, t_target: f64, max_steps: u64) -> Result<u64> {
        let mut taken = 0;
        // a remainder within LAND_TOL of the step is rounding, not a step
        while taken < max_steps && t_target - self.t > super::LAND_TOL * self.dt_next {
            let mut dt = self.dt_next;
            if !(dt > 0.0 && dt.is_finite()) {
                return Err(crate::solver::watchdog::RunFailure {
                    mode: crate::solver::watchdog::Mode::NonFinite,
                    step: self.step,
                    t: self.t,
                    message: format!(
                        "the adaptive time step became {dt:e} at t = {:.6} s (step {}): the flow has blown up",
                        self.t, self.step
                    ),
                }
                .into());
            }
            if self.t + dt >= t_target - super::LAND_TOL * dt {
                dt = t_target - self.t;
            } else if self.t + 1.5 * dt > t_target && self.st.dt_fixed == 0.0 {
                // split the remainder into two even steps rather than one full and one sliver
                dt = 0.5 * (t_target - self.t);
            }
            self.step(dt);
            taken += 1;
        }
        Ok(taken)
    }
    fn snapshot(&mut self) -> Result<Snapshot> {
        let n = self.x.len();
        let mut s = Snapshot { dim: D, time: self.t, step: self.step, id: self.id.clone(), ..Default::default() };
        s.pos = bytemuck::cast_slice(&self.x).to_vec();
        s.vel = bytemuck::cast_slice(&self.v).to_vec();
        s.rho = (0..n).map(|i| self.sigma[i] * self.p.mass[Params::phase_of(&self.phase, i)]).collect();
        // the continuity density's pres is the predictor's (p of sigma*): report p of sigma
        s.p = if self.dsig.is_empty() { self.pres.clone() } else { super::pressures(&self.p, &self.sigma) };
        s.phase = if self.phase.is_empty() { vec![0; n] } else { self.phase.clone() };
        Ok(s)
    }
    fn diagnostics(&mut self) -> Result<Diagnostics> {
        let nb = self.neighbour_extremes();
        let r = super::reduce_fields(
            D,
            bytemuck::cast_slice(&self.x),
            bytemuck::cast_slice(&self.v),
            super::Density::Number(&self.sigma),
            &self.phase,
            &self.p,
        );
        Ok(Diagnostics {
            t: self.t,
            dt: if self.step == 0 { self.dt_next } else { self.dt_last },
            step: self.step,
            kinetic_energy: r.kinetic_energy,
            max_speed: r.max_speed,
            max_density_dev: r.max_density_dev,
            max_compression: r.max_compression,
            mean_density_dev: r.mean_density_dev,
            particles: self.x.len() as u64,
            wall_crossings: self.crossings,
            non_finite: r.non_finite,
            neighbours_min: nb.0,
            neighbours_max: nb.1,
            wall_s: 0.0,
        })
    }
    fn counters(&self) -> Counters {
        self.counters
    }
    fn checkpoint(&mut self) -> Result<super::Checkpoint> {
        Ok(super::Checkpoint {
            dim: D,
            t: self.t,
            step: self.step,
            dt_next: self.dt_next,
            dt_last: self.dt_last,
            crossings: self.crossings,
            id: self.id.clone(),
            pos: bytemuck::cast_slice(&self.x).to_vec(),
            vel: bytemuck::cast_slice(&self.v).to_vec(),
            acc: bytemuck::cast_slice(&self.a).to_vec(),
            phase: self.phase.clone(),
            shift: bytemuck::cast_slice(&self.shift).to_vec(),
            sigma: if self.dsig.is_empty() { Vec::new() } else { self.sigma.clone() },
            dsig: self.dsig.clone(),
            carry: bytemuck::cast_slice(&self.xc).to_vec(),
        })
    }
    fn restore(&mut self, c: &super::Checkpoint) -> Result<()> {
        c.check(self.x.len(), D, !self.phase.is_empty(), !self.shift.is_empty(), self.p.density_form != 0)?;
        // in cell order, with its cell offsets (the identity on a checkpoint of this backend,
        // written in the order of its last sort, so a resumed run stays bit-identical)
        let (c, start) = c.in_cell_order(&self.p);
        self.x.copy_from_slice(bytemuck::cast_slice(&c.pos));
        self.v.copy_from_slice(bytemuck::cast_slice(&c.vel));
        self.a.copy_from_slice(bytemuck::cast_slice(&c.acc));
        self.id.copy_from_slice(&c.id);
        self.phase.copy_from_slice(&c.phase);
        self.shift.copy_from_slice(bytemuck::cast_slice(&c.shift));
        if !self.xc.is_empty() {
            if c.carry.is_empty() {
                self.xc.fill([0.0; D]);
            } else {
                self.xc.copy_from_slice(bytemuck::cast_slice(&c.carry));
            }
        }
        if !self.dsig.is_empty() {
            self.sigma.copy_from_slice(&c.sigma);
            self.dsig.copy_from_slice(&c.dsig);
        }
        self.t = c.t;
        self.step = c.step;
        self.dt_next = c.dt_next;
        self.dt_last = c.dt_last;
        self.crossings = c.crossings;
        // the grid and, with the summation density (not state, so not in the checkpoint), the
        // density of the restored positions: diagnostics() before the first step then reports
        // this state's neighbour counts and density, not none and the initial lattice's; the
        // next step recomputes both (the stage timers are left as they were)
        self.cell_start.copy_from_slice(&start);
        if self.dsig.is_empty() {
            let counters = self.counters;
            self.density();
            self.counters = counters;
        }
        self.grid_valid = true;
        Ok(())
    }
    /// In place: the kept particles are compacted in their order, the others written as records.
    fn slab_split(&mut self, cut: &super::slab::SlabCut, bounds: &[f64]) -> Result<super::slab::SlabOut> {
        use super::slab::{classify, put_record, KEEP, TO_LEFT, TO_RIGHT};
        super::slab::check_density(&self.p)?;
        super::slab::check_cut(cut, bounds, D)?;
        let (axis, n) = (cut.axis as usize, self.x.len());
        // the scene's, not the arrays' (empty in every scene while the backend holds no particle)
        let (multi, shifting) = (self.p.nphase > 1, self.p.shifting());
        let carry = self.p.pos_carry != 0;
        let mut out = super::slab::SlabOut::default();
        let mut w = 0;
        for i in 0..n {
            let m = classify(cut, bounds, self.id[i], self.x[i][axis]);
            if m & (TO_LEFT | TO_RIGHT) != 0 {
                let ph = if multi { self.phase[i] } else { 0 };
                let sh = shifting.then(|| &self.shift[i][..]);
                let xc = carry.then(|| &self.xc[i][..]);
                for (bit, buf) in [(TO_LEFT, &mut out.left), (TO_RIGHT, &mut out.right)] {
                    if m & bit != 0 {
                        put_record(buf, self.id[i], ph, &self.x[i], &self.v[i], &self.a[i], sh, xc);
                    }
                }
            }
            if m & KEEP != 0 {
                if w != i {
                    (self.x[w], self.v[w], self.a[w], self.id[w]) = (self.x[i], self.v[i], self.a[i], self.id[i]);
                    if multi {
                        self.phase[w] = self.phase[i];
                    }
                    if shifting {
                        self.shift[w] = self.shift[i];
                    }
                    if carry {
                        self.xc[w] = self.xc[i];
                    }
                }
                w += 1;
            }
        }
        out.kept = w;
        if w != n {
            self.resize(w);
            self.grid_valid = false;
        }
        Ok(out)
    }
    fn slab_append(&mut self, records: &[u32], halo: bool) -> Result<()> {
        let (multi, shifting, carry) = (self.p.nphase > 1, self.p.shifting(), self.p.pos_carry != 0);
        let rl = super::slab::record_len(D, shifting, carry);
        let count = super::slab::record_count(records, rl)?;
        if count == 0 {
            return Ok(());
        }
        let n = self.x.len();
        self.resize(n + count);
        for (k, r) in records.chunks_exact(rl).enumerate() {
            let i = n + k;
            let f = |j: usize| -> [f32; D] {
                let mut v = super::slab::record_field(r, D, j);
                std::array::from_fn(|_| v.next().unwrap_or(0.0))
            };
            self.id[i] = if halo { r[0] | super::slab::HALO_BIT } else { r[0] };
            if multi {
                self.phase[i] = r[1];
            }
            (self.x[i], self.v[i], self.a[i]) = (f(0), f(1), f(2));
            if shifting {
                self.shift[i] = f(3);
            }
            if carry {
                self.xc[i] = f(super::slab::carry_field(shifting));
            }
        }
        self.grid_valid = false;
        Ok(())
    }
    fn slab_state(&mut self) -> Result<super::slab::SlabState> {
        let (u2max, a2max) = super::slab::own_maxima(&self.id, &self.v, &self.a);
        Ok(super::slab::SlabState {
            u2max,
            a2max,
            t: self.t,
            step: self.step,
            dt_last: self.dt_last,
            crossings: self.crossings,
        })
    }
    fn set_next_dt(&mut self, dt: f64) -> Result<()> {
        self.dt_next = dt;
        Ok(())
    }
    fn reload(&mut self, c: &super::Checkpoint) -> Result<()> {
        let n = c.id.len();
        c.check(n, D, self.p.nphase > 1, self.p.shifting(), self.p.density_form != 0)?;
        self.resize(n);
        self.restore(c)
    }
    fn memory_bytes(&self) -> u64 {
        let n = self.x.len() as u64;
        let d = D as u64;
        n * (4 * d * 5 + 4 * 4 + 4 * 3 + 8)
            + 4 * (self.phase.len()
                + self.phase_tmp.len()
                + self.kappa.len()
                + self.cfrac.len()
                + self.depth_table.len()
                + self.dsig.len()
                + self.dsig_new.len()
                + self.dsig_shift.len()) as u64
            + 4 * d
                * (self.gradc.len() + self.shift.len() + self.shift_applied.len() + self.xc.len() + self.xc_tmp.len())
                    as u64
            + 4 * self.cell_start.len() as u64
    }
}

#[cfg(test)]
mod tests {
    /// A backend that held no particle (an MPI rank's empty slab) must size its per-particle
    /// surface-tension buffers again when particles come back: the kernel shares / raw
    /// curvatures with the curvature carried to the interface or averaged, none with "tangent".
    #[test]
    fn surface_tension_buffers_grow_back_after_an_empty_slab() {
        for (form, with_cfrac) in
            [("interface", true), ("interface_mean", true), ("tangent_mean", true), ("tangent", false)]
        {
            let scene = crate::validate::droplet::scene(1.0, 20, 0.1)
                .unwrap()
                .with_overrides(&[format!("surface_tension.curvature=\"{form}\"")])
                .unwrap();
            let set = crate::setup::particles(&scene).unwrap();
            let p = crate::setup::params(&scene, set.len()).unwrap();
            let mut be = super::Cpu::<2>::new(&p, &set, crate::solver::stepping(&scene)).unwrap();
            let n = set.len();
            be.resize(0);
            be.resize(n);
            assert_eq!(be.kappa.len(), n, "{form}: curvature");
            assert_eq!(be.cfrac.len(), if with_cfrac { n } else { 0 }, "{form}: kernel shares / raw curvatures");
        }
    }

    #[test]
    fn floor_i32_is_floor_then_cast_for_every_kind_of_value() {
        let mut xs =
            vec![0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 1e-30, -1e-30, 2.5e9, -2.5e9, 2147483520.0, -2147483648.0];
        xs.extend([f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, f32::MIN, f32::EPSILON, -f32::EPSILON]);
        // a sweep through the cell-index range, with the neighbours of every integer
        for k in -3000..3000 {
            let x = k as f32 * 0.37;
            xs.extend([x, x.next_up(), x.next_down(), k as f32, (k as f32).next_up(), (k as f32).next_down()]);
        }
        for x in xs {
            assert_eq!(super::floor_i32(x), x.floor() as i32, "x = {x:e}");
        }
    }
}
