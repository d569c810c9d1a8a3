//! # sphgpu
//!
//! Weakly-compressible SPH after K. Szewc, "SPH simulations using GPUs", TASK Quarterly 18(1), 2014:
//! Hu & Adams (2006) multiphase formulation, Wendland C2 kernel (support 2h), Tait equation of
//! state, ghost (mirror) particle walls with a moving lid, uniform-grid neighbour search with cell
//! size 2h, kick-drift-kick time integration. Two backends behind one trait: rayon on the CPU and
//! hand-written CUDA kernels on NVIDIA GPUs.
//!
//! See `docs/architecture.md` for the data flow of a step.

// Numeric kernels index several arrays with one loop variable; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]
// Input checks write `!(x > 0.0)` on purpose: the negation also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod backend;
pub mod bench;
pub mod cli;
pub mod docs;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod output;
pub mod params;
pub mod physics;
pub mod scene;
pub mod setup;
pub mod solver;
pub mod stability;
pub mod validate;

pub use backend::{Backend, BackendChoice, BackendOptions};
pub use scene::Scene;
