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
    pub ms_per_step: f64,
    pub particle_steps_per_second: f64,
    pub memory_bytes: u64,
    pub steady_state_reached: bool,
    pub stop_reason: String,
    pub final_diagnostics: Diagnostics,
    pub counters: Counters,
}
