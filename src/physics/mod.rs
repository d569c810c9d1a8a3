//! Reference maths, one function per formula (see `docs/physics.md`).
//!
//! The CPU backend calls these directly; `kernels/common.cuh` carries the same formulas for the
//! GPU and the unit tests in this module pin both to the closed forms.

pub mod eos;
pub mod kernel;
pub mod timestep;
