//! The slab exchange of a domain decomposition (`sphgpu mpi-run`, docs/mpi.md): which particles
//! cross a slab face or lie in a halo, the record they travel as, and the host implementation of
//! the [`Backend`] hooks that keep a rank's particles inside its backend between steps.
//!
//! A rank's backend holds its own particles and, during a step, the halo copies of its
//! neighbours' particles, marked by [`HALO_BIT`] in their id. Between two steps the driver
//! 1. splits off (removes and returns) the own particles that left the slab, and drops the halo
//!    ([`SlabMode::Migrate`]);
//! 2. appends the particles its neighbours sent;
//! 3. copies out the own particles within the halo width of each face ([`SlabMode::Halo`]);
//! 4. appends the neighbours' copies as halo particles.
//!
//! The CUDA backend does 1 and 3 on the device (kernels/exchange.cu) and moves only the records;
//! the CPU backend on its arrays. [`classify`] is the one rule both follow, [`put_record`] the
//! one record layout.

use super::{Backend, Checkpoint};
use anyhow::{bail, Result};
use bytemuck::{Pod, Zeroable};

/// Set in the id of a halo particle (a copy of a neighbour's particle, dropped after the step).
pub const HALO_BIT: u32 = 1 << 31;

/// What [`Backend::slab_split`] takes out of the backend.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SlabMode {
    /// Own particles whose owner is another rank leave (towards it); halo particles are dropped.
    Migrate = 0,
    /// Own particles within the halo width of a face with a neighbour are copied (and stay).
    Halo = 1,
}

/// One rank's view of the slabs, as the device kernels take it (mirrors `struct SlabCut` in
/// kernels/exchange.cu). The slab bounds themselves are passed beside it (ranks + 1 values).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct SlabCut {
    /// This rank's slab `[b0, b1)` along `axis` (m).
    pub b0: f64,
    pub b1: f64,
    /// Halo width (m).
    pub width: f64,
    pub axis: u32,
    /// [`SlabMode`] as a number.
    pub mode: u32,
    pub rank: i32,
    /// Neighbour ranks, -1 for none (a wall).
    pub left: i32,
    pub right: i32,
    /// Number of slab bounds (ranks + 1).
    pub nbounds: u32,
}

/// The split-off particles: records for the left and the right neighbour, and how many
/// particles the backend keeps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlabOut {
    pub left: Vec<u32>,
    pub right: Vec<u32>,
    pub kept: usize,
}

/// What the driver needs of a backend after a step: the own particles' largest |v|^2 and |a|^2
/// (halo copies left out: their outer layer has incomplete supports) and the step state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlabState {
    pub u2max: f32,
    pub a2max: f32,
    /// Simulated time (s) and steps taken.
    pub t: f64,
    pub step: u64,
    /// The last step taken (s).
    pub dt_last: f64,
    /// Wall crossings so far (halo copies included).
    pub crossings: u64,
}

/// [`classify`]: the particle stays in the backend.
pub const KEEP: u32 = 1;
/// [`classify`]: the particle (or its copy) goes to the left neighbour.
pub const TO_LEFT: u32 = 2;
/// [`classify`]: the particle (or its copy) goes to the right neighbour.
pub const TO_RIGHT: u32 = 4;

/// The rank owning coordinate `x`: as `mpi::decomp::Slabs::owner` (coordinates outside the box
/// count to the first and last slab). Mirrored in kernels/exchange.cu.
pub fn owner(bounds: &[f64], x: f64) -> usize {
    let n = bounds.len() - 1;
    bounds[1..n].partition_point(|b| *b <= x)
}

/// Where a particle with `id` at coordinate `c` (along the cut's axis) goes: a combination of
/// [`KEEP`], [`TO_LEFT`] and [`TO_RIGHT`] (0: dropped). Mirrored in kernels/exchange.cu.
pub fn classify(cut: &SlabCut, bounds: &[f64], id: u32, c: f32) -> u32 {
    let halo = id & HALO_BIT != 0;
    let c = c as f64;
    if cut.mode == SlabMode::Migrate as u32 {
        if halo {
            return 0;
        }
        let o = owner(bounds, c) as i32;
        if o == cut.rank {
            KEEP
        } else if o == cut.left || (o < cut.rank && cut.left >= 0 && o != cut.right) {
            TO_LEFT
        } else {
            TO_RIGHT
        }
    } else {
        if halo {
            return KEEP;
        }
        let mut m = KEEP;
        if cut.left >= 0 && c - cut.b0 < cut.width {
            m |= TO_LEFT;
        }
        if cut.right >= 0 && cut.b1 - c <= cut.width {
            m |= TO_RIGHT;
        }
        m
    }
}

/// Words of one particle record: id, phase, position, velocity, acceleration, (with particle
/// shifting) the shift and (with the compensated drift) the position remainder, each float by
/// its bits.
pub fn record_len(dim: usize, shifting: bool, carry: bool) -> usize {
    2 + dim * (3 + shifting as usize + carry as usize)
}

/// The record field (of [`record_field`]) that holds the position remainder.
pub fn carry_field(shifting: bool) -> usize {
    3 + shifting as usize
}

/// Records in `records` of `rl` words each, or an error for a torn message.
pub fn record_count(records: &[u32], rl: usize) -> Result<usize> {
    if records.len() % rl != 0 {
        bail!("a particle message of {} words is not a whole number of {rl}-word records", records.len());
    }
    Ok(records.len() / rl)
}

/// Field `k` of record `r` (0 position, 1 velocity, 2 acceleration, 3 shift or remainder, 4
/// remainder after a shift): `dim` floats.
pub fn record_field(r: &[u32], dim: usize, k: usize) -> impl Iterator<Item = f32> + '_ {
    r[2 + k * dim..2 + (k + 1) * dim].iter().map(|w| f32::from_bits(*w))
}

/// Append one particle's record to `out` (the layout of [`record_len`]).
#[allow(clippy::too_many_arguments)]
pub fn put_record(
    out: &mut Vec<u32>,
    id: u32,
    phase: u32,
    x: &[f32],
    v: &[f32],
    a: &[f32],
    shift: Option<&[f32]>,
    carry: Option<&[f32]>,
) {
    out.push(id);
    out.push(phase);
    for f in [x, v, a].into_iter().chain(shift).chain(carry) {
        out.extend(f.iter().map(|w| w.to_bits()));
    }
}

/// What a scene's particles carry besides id, position, velocity and acceleration: the record
/// layout of [`record_len`] and the checkpoint arrays that are not empty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Carried {
    pub multiphase: bool,
    pub shifting: bool,
    pub carry: bool,
}

impl Carried {
    /// The scene's (a backend that holds no particle has empty arrays either way).
    pub fn of(p: &crate::params::Params) -> Carried {
        Carried { multiphase: p.nphase > 1, shifting: p.shifting(), carry: p.pos_carry != 0 }
    }
}

/// Append the particles of `records` to checkpoint `c`, setting [`HALO_BIT`] in their ids when
/// `halo`.
fn append_records(c: &mut Checkpoint, records: &[u32], halo: bool, with: Carried) -> Result<()> {
    let Carried { multiphase, shifting, carry } = with;
    let d = c.dim;
    let rl = record_len(d, shifting, carry);
    if carry && c.carry.len() != c.pos.len() {
        c.carry.resize(c.pos.len(), 0.0); // a backend that holds no particle
    }
    record_count(records, rl)?;
    for r in records.chunks_exact(rl) {
        c.id.push(if halo { r[0] | HALO_BIT } else { r[0] });
        if multiphase {
            c.phase.push(r[1]);
        }
        c.pos.extend(record_field(r, d, 0));
        c.vel.extend(record_field(r, d, 1));
        c.acc.extend(record_field(r, d, 2));
        if shifting {
            c.shift.extend(record_field(r, d, 3));
        }
        if carry {
            c.carry.extend(record_field(r, d, carry_field(shifting)));
        }
    }
    Ok(())
}

/// [`Backend::slab_append`] through the checkpoint and [`Backend::reload`] (the CUDA backend,
/// when the records do not fit its buffers: reload grows them).
pub fn append_via_checkpoint<B: Backend + ?Sized>(
    be: &mut B,
    records: &[u32],
    halo: bool,
    with: Carried,
) -> Result<()> {
    if records.is_empty() {
        return Ok(());
    }
    let mut c = be.checkpoint()?;
    append_records(&mut c, records, halo, with)?;
    be.reload(&c)
}

/// The slab records carry positions, velocities and accelerations, not an evolved density.
pub fn check_density(p: &crate::params::Params) -> Result<()> {
    if p.density_form != 0 {
        anyhow::bail!(
            "the slab exchange does not carry the continuity density: use density = \"summation\" with mpi-run"
        );
    }
    Ok(())
}

/// Reject a cut that does not fit the scene: its axis beyond the dimension, or a bound count
/// other than the bounds given.
pub fn check_cut(cut: &SlabCut, bounds: &[f64], dim: usize) -> Result<()> {
    if cut.axis as usize >= dim || cut.nbounds as usize != bounds.len() || bounds.len() < 2 {
        bail!(
            "slab cut along axis {} with {} bounds ({} given) does not fit a {dim}D scene",
            cut.axis,
            cut.nbounds,
            bounds.len()
        );
    }
    Ok(())
}

/// Largest |v|^2 and |a|^2 over the particles that are not halo copies (ids, and velocities and
/// accelerations of `d` components each).
pub fn own_maxima<const D: usize>(id: &[u32], vel: &[[f32; D]], acc: &[[f32; D]]) -> (f32, f32) {
    let (mut u2, mut a2) = (0.0f32, 0.0f32);
    for i in 0..id.len() {
        if id[i] & HALO_BIT != 0 {
            continue;
        }
        let (mut su, mut sa) = (0.0f32, 0.0f32);
        for k in 0..D {
            su += vel[i][k] * vel[i][k];
            sa += acc[i][k] * acc[i][k];
        }
        u2 = u2.max(su);
        a2 = a2.max(sa);
    }
    (u2, a2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::{BackendChoice, BackendOptions};

    fn cut(mode: SlabMode) -> SlabCut {
        SlabCut { b0: 0.3, b1: 0.6, width: 0.1, axis: 0, mode: mode as u32, rank: 1, left: 0, right: 2, nbounds: 4 }
    }
    const BOUNDS: [f64; 4] = [0.0, 0.3, 0.6, 1.0];

    #[test]
    fn owner_and_classes() {
        assert_eq!(
            [owner(&BOUNDS, -1.0), owner(&BOUNDS, 0.3), owner(&BOUNDS, 0.59), owner(&BOUNDS, 2.0)],
            [0, 1, 1, 2]
        );
        let (m, h) = (cut(SlabMode::Migrate), cut(SlabMode::Halo));
        assert_eq!(classify(&m, &BOUNDS, 5, 0.45), KEEP);
        assert_eq!(classify(&m, &BOUNDS, 5, 0.29), TO_LEFT);
        assert_eq!(classify(&m, &BOUNDS, 5, 0.6), TO_RIGHT);
        assert_eq!(classify(&m, &BOUNDS, 5 | HALO_BIT, 0.45), 0, "the halo is dropped");
        assert_eq!(classify(&h, &BOUNDS, 5, 0.35), KEEP | TO_LEFT);
        assert_eq!(classify(&h, &BOUNDS, 5, 0.5), KEEP | TO_RIGHT);
        assert_eq!(classify(&h, &BOUNDS, 5, 0.45), KEEP);
        // a slab narrower than two halo widths copies a particle both ways
        let narrow = SlabCut { width: 0.2, ..h };
        assert_eq!(classify(&narrow, &BOUNDS, 5, 0.45), KEEP | TO_LEFT | TO_RIGHT);
        assert!(check_cut(&m, &BOUNDS, 2).is_ok());
        assert!(check_cut(&SlabCut { axis: 2, ..m }, &BOUNDS, 2).is_err(), "axis beyond the dimension");
        assert!(check_cut(&m, &BOUNDS[..3], 2).is_err(), "bound count");
    }

    /// The CPU backend's in-place split and append give what the rule gives on its checkpoint.
    #[test]
    fn cpu_split_and_append_follow_the_rule() {
        let scene = crate::scene::Scene::default_cavity();
        let opts = BackendOptions { choice: BackendChoice::Cpu, ..Default::default() };
        let mut be = crate::solver::build(&scene, &opts).unwrap();
        assert_eq!(be.advance(f64::INFINITY, 3).unwrap(), 3);
        let mut c = be.checkpoint().unwrap();
        for id in c.id.iter_mut().filter(|id| **id % 7 == 0) {
            *id |= HALO_BIT;
        }
        be.restore(&c).unwrap();
        let d = c.dim;
        let expect = |c: &Checkpoint, k: &SlabCut| {
            let (mut l, mut r, mut kept) = (Vec::new(), Vec::new(), Vec::new());
            for i in 0..c.id.len() {
                let m = classify(k, &BOUNDS, c.id[i], c.pos[i * d]);
                let s = i * d..(i + 1) * d;
                for (bit, out) in [(TO_LEFT, &mut l), (TO_RIGHT, &mut r)] {
                    if m & bit != 0 {
                        put_record(
                            out,
                            c.id[i],
                            0,
                            &c.pos[s.clone()],
                            &c.vel[s.clone()],
                            &c.acc[s.clone()],
                            None,
                            None,
                        );
                    }
                }
                if m & KEEP != 0 {
                    kept.push(c.id[i]);
                }
            }
            (l, r, kept)
        };
        let (l, r, _) = expect(&c, &cut(SlabMode::Halo));
        let out = be.slab_split(&cut(SlabMode::Halo), &BOUNDS).unwrap();
        assert!(!l.is_empty() && !r.is_empty());
        assert_eq!((out.left, out.right, out.kept), (l, r, c.id.len()));
        let (l, r, kept_ids) = expect(&c, &cut(SlabMode::Migrate));
        let out = be.slab_split(&cut(SlabMode::Migrate), &BOUNDS).unwrap();
        assert_eq!((&out.left, &out.right, out.kept), (&l, &r, kept_ids.len()));
        assert_eq!(be.checkpoint().unwrap().id, kept_ids, "the kept particles, in their order");
        // back in: the left ones as halo copies
        be.slab_append(&r, false).unwrap();
        be.slab_append(&l, true).unwrap();
        let after = be.checkpoint().unwrap();
        let rl = record_len(d, false, false);
        let mut ids = kept_ids.clone();
        ids.extend(r.chunks(rl).map(|w| w[0]));
        ids.extend(l.chunks(rl).map(|w| w[0] | HALO_BIT));
        assert_eq!(after.id, ids);
        let k = kept_ids.len();
        assert_eq!(
            &after.pos[k * d..(k + 1) * d],
            &r[2..2 + d].iter().map(|w| f32::from_bits(*w)).collect::<Vec<_>>()[..]
        );
        assert!(be.slab_append(&r[..rl - 1], false).is_err(), "a torn record is an error");
        // own maxima leave the halo out
        let st = be.slab_state().unwrap();
        let (mut u2, mut a2) = (0.0f32, 0.0f32);
        for i in 0..after.id.len() {
            if after.id[i] & HALO_BIT == 0 {
                let s = i * d..(i + 1) * d;
                u2 = u2.max(after.vel[s.clone()].iter().map(|x| x * x).sum());
                a2 = a2.max(after.acc[s].iter().map(|x| x * x).sum());
            }
        }
        assert_eq!((st.u2max, st.a2max), (u2, a2));
    }

    /// A rank that keeps none of its particles and then receives some keeps their phases and
    /// their position remainders (the flags come from the scene, not from the then empty arrays).
    #[test]
    fn cpu_round_trip_through_zero_particles_keeps_phases_and_remainders() {
        let scene = crate::scene::Scene::load(std::path::Path::new("cases/droplet.toml"))
            .unwrap()
            .with_overrides(&["particles.resolution=24".into()])
            .unwrap();
        let opts = BackendOptions { choice: BackendChoice::Cpu, ..Default::default() };
        let mut be = crate::solver::build(&scene, &opts).unwrap();
        assert_eq!(be.advance(f64::INFINITY, 5).unwrap(), 5);
        let before = be.checkpoint().unwrap();
        assert!(before.carry.iter().any(|&e| e != 0.0), "nonzero remainders after 5 steps");
        // rank 1 owns nothing: every particle leaves, to the left below 0.5, to the right above
        let bounds = [0.0, 0.5, 0.5, 1.0];
        let c = SlabCut { b0: 0.5, b1: 0.5, ..cut(SlabMode::Migrate) };
        let out = be.slab_split(&c, &bounds).unwrap();
        assert_eq!(out.kept, 0);
        be.slab_append(&out.left, false).unwrap();
        be.slab_append(&out.right, false).unwrap();
        let after = be.checkpoint().unwrap();
        let d = before.dim;
        let by_id = |c: &Checkpoint| {
            let bits =
                |v: &[f32], i: usize| -> Vec<u32> { v[i * d..(i + 1) * d].iter().map(|x| x.to_bits()).collect() };
            let mut v: Vec<(u32, u32, Vec<u32>, Vec<u32>)> =
                (0..c.id.len()).map(|i| (c.id[i], c.phase[i], bits(&c.pos, i), bits(&c.carry, i))).collect();
            v.sort_unstable();
            v
        };
        assert!(before.phase.contains(&1), "a two-phase scene");
        assert_eq!(by_id(&after), by_id(&before));
    }
}
