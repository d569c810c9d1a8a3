//! The Rust and CUDA declarations of Params, StepState, StepLimits, DiagOut and SlabCut have the same layout:
//! NVRTC compiles static_asserts of the Rust sizes against kernels/common.cuh (NVRTC has no
//! offsetof; all fields are 4- or 8-byte scalars in declaration order, so a size match plus the
//! CPU/GPU parity test catch a reordering).

use sphgpu::backend::cuda::{DiagOut, StepLimits, StepState, COMMON_CUH};
use sphgpu::params::Params;
use std::mem::size_of;

#[test]
fn cuda_structs_match_rust() {
    // SAFETY: only probes whether the shared library can be opened.
    if !unsafe { cudarc::nvrtc::sys::is_culib_present() } {
        assert!(std::env::var_os("SPHGPU_REQUIRE_NVRTC").is_none(), "SPHGPU_REQUIRE_NVRTC set but libnvrtc not found");
        eprintln!("skipped: libnvrtc not found");
        return;
    }
    let checks = [
        format!("static_assert(sizeof(Params) == {}, \"Params size\");", size_of::<Params>()),
        format!("static_assert(sizeof(StepState) == {}, \"StepState size\");", size_of::<StepState>()),
        format!("static_assert(sizeof(StepLimits) == {}, \"StepLimits size\");", size_of::<StepLimits>()),
        format!("static_assert(sizeof(DiagOut) == {}, \"DiagOut size\");", size_of::<DiagOut>()),
        // the curvature flags of Params::st_curvature
        format!("static_assert(CURV_INTERFACE == {}u, \"CURV_INTERFACE\");", Params::CURV_INTERFACE),
        format!("static_assert(CURV_MEAN == {}u, \"CURV_MEAN\");", Params::CURV_MEAN),
        format!("static_assert(CURV_TANGENT == {}u, \"CURV_TANGENT\");", Params::CURV_TANGENT),
    ];
    let src = format!("{COMMON_CUH}\n{}\nextern \"C\" __global__ void probe() {{}}\n", checks.join("\n"));
    let opts = cudarc::nvrtc::CompileOptions {
        arch: Some("compute_80"),
        options: vec!["--std=c++17".into()],
        ..Default::default()
    };
    cudarc::nvrtc::compile_ptx_with_opts(src, opts.clone()).unwrap_or_else(|e| panic!("layout mismatch: {e}"));
    // the slab exchange's cut (kernels/exchange.cu)
    let exchange = sphgpu::backend::cuda::MODULES.iter().find(|m| m.0 == "exchange").expect("exchange module").1;
    let src = format!(
        "{}\nstatic_assert(sizeof(SlabCut) == {}, \"SlabCut size\");\n",
        sphgpu::backend::cuda::nvrtc_source(exchange),
        size_of::<sphgpu::backend::slab::SlabCut>()
    );
    cudarc::nvrtc::compile_ptx_with_opts(src, opts).unwrap_or_else(|e| panic!("SlabCut layout mismatch: {e}"));
}
