//! Helpers shared by the integration tests.
#![allow(dead_code)]

use sphgpu::backend::{BackendChoice, BackendOptions};

/// Options for `choice`, or None (with the reason printed) when that backend cannot run here.
/// With SPHGPU_REQUIRE_GPU=1 (set on the GPU machine) a missing GPU fails instead of skipping.
pub fn backend(choice: BackendChoice) -> Option<BackendOptions> {
    if choice == BackendChoice::Cuda && !sphgpu::backend::cuda::device_available() {
        assert!(
            std::env::var_os("SPHGPU_REQUIRE_GPU").is_none(),
            "SPHGPU_REQUIRE_GPU is set but no CUDA device is usable"
        );
        eprintln!("skipped: no CUDA device on this machine");
        return None;
    }
    let block_size = std::env::var("SPHGPU_BLOCK_SIZE").ok().and_then(|s| s.parse().ok()).unwrap_or(256);
    Some(BackendOptions { choice, block_size, ..Default::default() })
}

/// Expand one test body per backend: `per_backend!(name, |opts| { ... });`
#[macro_export]
macro_rules! per_backend {
    ($name:ident, $body:expr) => {
        mod $name {
            use super::*;
            #[test]
            fn cpu() {
                if let Some(o) = common::backend(sphgpu::backend::BackendChoice::Cpu) {
                    ($body)(o)
                }
            }
            #[test]
            fn cuda() {
                if let Some(o) = common::backend(sphgpu::backend::BackendChoice::Cuda) {
                    ($body)(o)
                }
            }
        }
    };
}

/// The sphgpu binary: `SPHGPU_EXE` when set (test executables copied to another machine, where
/// the build's path does not exist), else the one cargo built for this test.
#[allow(dead_code)]
pub fn sphgpu_exe() -> String {
    std::env::var("SPHGPU_EXE").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sphgpu").to_string())
}

/// The relative L2 difference |a - b| / |a| of two fields (flattened components).
pub fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| ((*x - *y) as f64).powi(2)).sum();
    let den: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum();
    (num / den.max(1e-300)).sqrt()
}
