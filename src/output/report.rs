//! JSON run summary.

use crate::backend::{BackendInfo, Counters, Diagnostics};
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    pub sphgpu_version: String,
    pub scene: String,
    pub dim: usize,
    pub particles: u64,
    pub backend: BackendInfo,
    pub steps: u64,
    pub t_end: f64,
    pub wall_seconds: f64,
    /// Steps and wall-clock seconds from t = 0 over every call of a resumed run (each part on
    /// whatever machine ran it); equal to `steps` and `wall_seconds` for a run that did not resume.
    pub total_steps: u64,
    pub total_wall_seconds: f64,
    pub ms_per_step: f64,
    pub particle_steps_per_second: f64,
    /// `Backend::memory_bytes`: on the GPU the driver's figure, rounded to its allocation
    /// granularity (32 MiB below about a million particles).
    pub memory_bytes: u64,
    /// `Backend::allocated_bytes`: the buffers by construction, exact at any size.
    pub memory_allocated_bytes: u64,
    pub steady_state_reached: bool,
    pub stop_reason: String,
    pub final_diagnostics: Diagnostics,
    pub counters: Counters,
    /// Where the run loop's wall time went (s): stepping, the watchdog's checks every
    /// CHECK_STEPS steps, and the work at output times (the caller's observer, frames,
    /// diagnostics.csv, the kept restart state, checkpoints). They sum to `wall_seconds`.
    pub wall_split: WallSplit,
}

/// [`RunSummary::wall_split`].
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct WallSplit {
    /// In `Backend::advance`: the steps (on the GPU: launches and the syncs they wait on).
    pub advance_s: f64,
    /// Diagnostics reductions and the watchdog's tests between output times.
    pub checks_s: f64,
    /// Everything at output times.
    pub outputs_s: f64,
}
