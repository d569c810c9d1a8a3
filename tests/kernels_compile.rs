//! Every kernels/*.cu file compiles with NVRTC for sm_80 and sm_90 (no GPU needed).
//! `.ci/run` installs NVRTC from PyPI and sets SPHGPU_REQUIRE_NVRTC=1, so in CI a missing
//! library fails the test instead of skipping it.

#[test]
fn every_kernel_compiles_with_nvrtc_for_sm80_and_sm90() {
    // SAFETY: only probes whether the shared library can be opened.
    let present = unsafe { cudarc::nvrtc::sys::is_culib_present() };
    if !present {
        assert!(
            std::env::var_os("SPHGPU_REQUIRE_NVRTC").is_none(),
            "SPHGPU_REQUIRE_NVRTC is set but libnvrtc was not found on LD_LIBRARY_PATH"
        );
        eprintln!("skipped: libnvrtc not found (pip install nvidia-cuda-nvrtc-cu12; see .ci/run)");
        return;
    }
    for arch in ["compute_80", "compute_90"] {
        let mods = sphgpu::backend::cuda::compile_all_nvrtc(arch).unwrap_or_else(|e| panic!("{e:#}"));
        assert_eq!(mods.len(), sphgpu::backend::cuda::MODULES.len());
        for (name, len) in mods {
            assert!(len > 1000, "{name} for {arch}: PTX only {len} bytes");
        }
    }
}

#[test]
fn every_entry_point_exists_for_both_dimensions() {
    let all: String = sphgpu::backend::cuda::MODULES.iter().map(|m| m.1).collect();
    for stage in [
        "kick_drift",
        "cell_ranges_reorder",
        "cell_rank_reorder",
        "density",
        "forces",
        "diagnose",
        "slab_pack",
        "slab_unpack",
        "own_maxima",
    ] {
        for d in ["2d", "3d"] {
            // `extern "C" __global__ void [attributes] name(`
            let name = format!(" {stage}_{d}(");
            let found = all.lines().any(|l| l.starts_with("extern \"C\" __global__ void") && l.contains(&name));
            assert!(found, "missing the entry point {stage}_{d}");
        }
    }
}

#[test]
fn entry_point_names_skip_attributes() {
    let src = "extern \"C\" __global__ void __maxnreg__(FORCES_2D_MAXNREG) forces_2d(FORCE_ARGS) {\n\
               extern \"C\" __global__ void density_2d(DENSITY_ARGS) {\n";
    assert_eq!(sphgpu::backend::cuda::entry_points(src), ["forces_2d", "density_2d"]);
    let all: Vec<String> =
        sphgpu::backend::cuda::MODULES.iter().flat_map(|m| sphgpu::backend::cuda::entry_points(m.1)).collect();
    // names pasted by the preprocessor (##) would not be found by load_function
    assert!(all.iter().all(|n| !n.starts_with("__") && !n.is_empty() && !n.contains('#')), "{all:?}");
    assert!(all.contains(&"slab_count".to_string()) && all.contains(&"slab_pack_3d".to_string()), "{all:?}");
    assert!(all.contains(&"forces_2d".to_string()));
    // a macro attribute without parentheses: the name is the last word before the parameters
    let src = "extern \"C\" __global__ void PLAIN_2D_BOUNDS forces_plain_2d(FORCE_ARGS) FORCE_ENTRY(2, false, true)\n";
    assert_eq!(sphgpu::backend::cuda::entry_points(src), ["forces_plain_2d"]);
}

#[test]
fn every_scene_kind_finds_its_density_and_force_kernels() {
    let all: Vec<String> =
        sphgpu::backend::cuda::MODULES.iter().flat_map(|m| sphgpu::backend::cuda::entry_points(m.1)).collect();
    let mut seen = std::collections::BTreeSet::new();
    for dim in [2u32, 3] {
        for (nphase, st, shift) in [(1u32, 0.0f32, 0.0f32), (2, 0.0, 0.0), (2, 1.0, 0.0), (1, 0.0, 0.5)] {
            for periodic in [0u32, 1, 2] {
                let p = sphgpu::params::Params {
                    dim,
                    nphase,
                    st_coef: st,
                    shift_a: shift,
                    periodic,
                    ..bytemuck::Zeroable::zeroed()
                };
                let (dens, forces) = sphgpu::backend::cuda::body_kernels(&p);
                for k in [&dens, &forces] {
                    assert!(
                        all.contains(k),
                        "no kernel {k} for dim {dim}, {nphase} phases, st {st}, shift {shift}, periodic {periodic}"
                    );
                }
                let plain = nphase == 1 && st == 0.0 && shift == 0.0;
                assert_eq!(forces.contains("_plain"), plain, "{forces}");
                // one phase with shifting: the single-phase body with the grad C sum
                assert_eq!(forces.contains("_shift"), nphase == 1 && shift > 0.0, "{forces}");
                assert_eq!(forces.contains("_box") && dens.contains("_box"), periodic == 0, "{forces} {dens}");
                seen.insert(forces);
            }
        }
    }
    assert_eq!(seen.len(), 12, "{seen:?}");
}
