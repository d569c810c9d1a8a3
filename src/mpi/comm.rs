//! Bounded point-to-point communication over rsmpi: every exchange and every reduction is made of
//! non-blocking sends and probes polled against a deadline, so a rank that died or hangs makes
//! the others stop with an error naming it (then `MPI_Abort`) instead of waiting forever.
//!
//! Reductions are gathered on rank 0 and sent back (O(ranks) messages, fine for the tens of ranks
//! a slab decomposition is good for) rather than `MPI_Allreduce`, so rank 0 knows which rank is
//! silent.

use ::mpi::datatype::Equivalence;
use ::mpi::request::{scope, Request};
use ::mpi::topology::SimpleCommunicator;
use ::mpi::traits::*;
use std::time::{Duration, Instant};

/// Message tags: each kind of message has its own, and one per direction, so that a rank whose
/// left and right neighbour are the same rank (two ranks on a periodic axis) tells them apart.
pub mod tag {
    pub const MIGRATE_LEFT: i32 = 10;
    pub const MIGRATE_RIGHT: i32 = 11;
    pub const HALO_LEFT: i32 = 20;
    pub const HALO_RIGHT: i32 = 21;
    pub const REDUCE_UP: i32 = 30;
    pub const REDUCE_DOWN: i32 = 31;
}

/// Per-element reduction operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    Sum,
    Max,
    Min,
}

pub struct Comm {
    pub world: SimpleCommunicator,
    pub rank: i32,
    pub size: i32,
    /// How long to wait for any one message before declaring its sender dead.
    pub timeout: Duration,
    /// The step being taken (for error messages).
    pub step: u64,
    /// Time spent inside exchanges and reductions (communication + waiting for slower ranks).
    pub comm_time: Duration,
}

impl Comm {
    pub fn new(world: SimpleCommunicator, timeout: Duration) -> Self {
        let (rank, size) = (world.rank(), world.size());
        Comm { world, rank, size, timeout, step: 0, comm_time: Duration::ZERO }
    }

    /// Print a one-line error naming this rank and abort the whole job (every rank, through
    /// mpirun). Never returns.
    pub fn fail(&self, msg: &str) -> ! {
        fail_on(&self.world, self.rank, self.size, msg)
    }

    /// Send `sends` (destination, tag, data) and receive one message from each of `recvs`
    /// (source, tag), returned in the order of `recvs`. Aborts the job after `timeout` without
    /// progress from a peer.
    pub fn exchange<T: Equivalence + Clone>(
        &mut self,
        what: &str,
        sends: &[(i32, i32, &[T])],
        recvs: &[(i32, i32)],
    ) -> Vec<Vec<T>> {
        let t0 = Instant::now();
        let world = &self.world;
        let timeout = self.timeout;
        let mut got: Vec<Option<Vec<T>>> = vec![None; recvs.len()];
        let (rank, size, step) = (self.rank, self.size, self.step);
        scope(|sc| {
            let mut reqs: Vec<Option<Request<'_, [T], _>>> = sends
                .iter()
                .map(|(dest, tg, data)| Some(world.process_at_rank(*dest).immediate_send_with_tag(sc, *data, *tg)))
                .collect();
            let mut deadline = Instant::now() + timeout;
            let mut spins = 0u32;
            loop {
                let mut progress = false;
                let mut pending = false;
                for (k, &(src, tg)) in recvs.iter().enumerate() {
                    if got[k].is_none() {
                        match world.process_at_rank(src).immediate_matched_probe_with_tag(tg) {
                            Some(m) => {
                                got[k] = Some(m.matched_receive_vec().0);
                                progress = true;
                            }
                            None => pending = true,
                        }
                    }
                }
                for r in reqs.iter_mut() {
                    if let Some(q) = r.take() {
                        match q.test() {
                            Ok(_) => progress = true,
                            Err(q) => {
                                *r = Some(q);
                                pending = true;
                            }
                        }
                    }
                }
                if !pending {
                    return;
                }
                if progress {
                    deadline = Instant::now() + timeout;
                    spins = 0;
                } else if Instant::now() > deadline {
                    // name the peers we still wait for: unanswered receives, unfinished sends
                    let mut who: Vec<i32> =
                        recvs.iter().zip(&got).filter(|(_, g)| g.is_none()).map(|((s, _), _)| *s).collect();
                    for (r, (d, _, _)) in reqs.iter().zip(sends) {
                        if r.is_some() {
                            who.push(*d);
                        }
                    }
                    who.sort_unstable();
                    who.dedup();
                    let names: Vec<String> = who.iter().map(|r| r.to_string()).collect();
                    // abort here: the unfinished requests must not be dropped (rsmpi panics)
                    fail_on(
                        world,
                        rank,
                        size,
                        &format!(
                            "no message from rank {} for {:.0} s during the {what} of step {step}: that rank died or hangs; \
                             aborting the run (SPHGPU_MPI_TIMEOUT=SECONDS sets the limit)",
                            names.join(", "),
                            timeout.as_secs_f64(),
                        ),
                    );
                }
                // back off: spin a little, then yield the core to ranks that still compute
                spins += 1;
                if spins < 64 {
                    std::hint::spin_loop();
                } else if spins < 256 {
                    std::thread::yield_now();
                } else {
                    std::thread::sleep(Duration::from_micros(((spins - 255) as u64).min(1000)));
                }
            }
        });
        self.comm_time += t0.elapsed();
        got.into_iter().map(|g| g.unwrap_or_default()).collect()
    }

    /// Element-wise reduction of `vals` over all ranks with `ops[k]` on element k; every rank gets
    /// the result. Gathered on rank 0 in rank order, so sums are reproducible run to run.
    pub fn all_reduce(&mut self, what: &str, vals: &[f64], ops: &[Op]) -> Vec<f64> {
        assert_eq!(vals.len(), ops.len());
        if self.size == 1 {
            return vals.to_vec();
        }
        if self.rank == 0 {
            let recvs: Vec<(i32, i32)> = (1..self.size).map(|r| (r, tag::REDUCE_UP)).collect();
            let parts = self.exchange::<f64>(what, &[], &recvs);
            let mut out = vals.to_vec();
            for (r, p) in parts.iter().enumerate() {
                if p.len() != out.len() {
                    self.fail(&format!("rank {} sent {} values to the {what}, expected {}", r + 1, p.len(), out.len()));
                }
                for (k, o) in out.iter_mut().enumerate() {
                    *o = match ops[k] {
                        Op::Sum => *o + p[k],
                        Op::Max => o.max(p[k]),
                        Op::Min => o.min(p[k]),
                    };
                }
            }
            let sends: Vec<(i32, i32, &[f64])> = (1..self.size).map(|r| (r, tag::REDUCE_DOWN, &out[..])).collect();
            self.exchange::<f64>(what, &sends, &[]);
            out
        } else {
            let mut r = self.exchange::<f64>(what, &[(0, tag::REDUCE_UP, vals)], &[(0, tag::REDUCE_DOWN)]);
            r.pop().unwrap_or_default()
        }
    }
}

/// Print a one-line error naming `rank` and abort every rank of `world`.
fn fail_on(world: &SimpleCommunicator, rank: i32, size: i32, msg: &str) -> ! {
    eprintln!("error: rank {rank} of {size}: {msg}");
    world.abort(2)
}
