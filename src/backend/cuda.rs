//! The CUDA backend: hand-written kernels (`kernels/*.cu`) driven through cudarc's driver API.
//!
//! Kernels come from build.rs's nvcc PTX when the build machine had nvcc, else from NVRTC at
//! start-up for the device's compute capability; a PTX the driver rejects falls back to NVRTC.
//! A step is a fixed sequence of launches on one stream (see `enqueue_step`), captured once into
//! CUDA graphs, with the time step reduced and applied on the device: the host reads the 72-byte
//! step state per batch of steps, the 88-byte watchdog reduction per check, and downloads fields
//! only at output times.
//!
//! Memory per particle (2D, one phase): positions, velocities (two buffers each), accelerations,
//! number density, pressure, pressure terms, ids (two buffers), sort keys, slots, buckets and the
//! permutation: 80 bytes, + 8 per grid cell ([`device_bytes`] counts every buffer).

use super::slab::{self, SlabCut, SlabMode, SlabOut, SlabState};
use super::{Backend, BackendInfo, Counters, Diagnostics, NeighbourExtreme, Snapshot, Stepping};
use crate::params::Params;
use crate::setup::ParticleSet;
use anyhow::{anyhow, bail, Context, Result};
use bytemuck::{Pod, Zeroable};
use cudarc::driver::sys::{CUdevice_attribute, CUresult};
use cudarc::driver::{
    CudaContext, CudaFunction, CudaSlice, CudaStream, DevicePtr, DeviceRepr, DriverError, LaunchConfig, PushKernelArg,
};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod ptx {
    include!(concat!(env!("OUT_DIR"), "/ptx.rs"));
}

/// Shared header, inlined into each source for NVRTC.
pub const COMMON_CUH: &str = include_str!("../../kernels/common.cuh");

/// (module name, CUDA source, nvcc PTX if the build had nvcc).
pub const MODULES: [(&str, &str, Option<&str>); 5] = [
    ("grid", include_str!("../../kernels/grid.cu"), ptx::GRID_PTX),
    ("integrate", include_str!("../../kernels/integrate.cu"), ptx::INTEGRATE_PTX),
    ("sph", include_str!("../../kernels/sph.cu"), ptx::SPH_PTX),
    ("diag", include_str!("../../kernels/diag.cu"), ptx::DIAG_PTX),
    ("exchange", include_str!("../../kernels/exchange.cu"), ptx::EXCHANGE_PTX),
];

/// The architecture build.rs gave nvcc.
pub const NVCC_ARCH: &str = ptx::NVCC_ARCH;

/// Threads of the large-grid scan kernels (fixed; each block scans CELL_TILE cells).
const SCAN_THREADS: u32 = 1024;
/// Cells per scan block; mirrors CELL_TILE in kernels/common.cuh.
const CELL_TILE: u32 = 4096;
/// Grids of at most this many cells are scanned by the last block of kick_drift (no launch).
const FUSED_SCAN_CELLS: usize = 8192;
/// Steps per captured CUDA graph (even, so a graph ends on the position buffer it starts from).
const GRAPH_STEPS: u64 = 16;
const _: () = assert!(GRAPH_STEPS % 2 == 0);
/// The continuity density re-summed every R <= this many steps gets graphs aligned to the
/// re-summation (the smallest even multiple of R of at least GRAPH_STEPS steps), with the
/// density kernel launched only on the steps that re-sum instead of on every step (where it
/// would exit at once).
const RESUM_GRAPH_MAX: u64 = 64;

/// The watchdog's on-device reductions; mirrors `struct DiagOut` in kernels/diag.cu.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct DiagOut {
    pub kinetic_energy: f64,
    pub dev_sum: f64,
    pub worst_dev: u64,
    pub worst_u2: u64,
    pub nb_min: u64,
    pub nb_max: u64,
    pub non_finite: u32,
    pub max_compression: u32,
    pub id_min: u32,
    pub id_max: u32,
    pub pos_min: [f32; 3],
    pub pos_max: [f32; 3],
}

// SAFETY: plain old data, mirrored by a C struct of the same layout (tests/params_layout.rs).
unsafe impl DeviceRepr for DiagOut {}
unsafe impl cudarc::driver::ValidAsZeroBits for DiagOut {}

/// Device-side time-stepping state; mirrors `struct StepState` in kernels/common.cuh.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct StepState {
    pub t: f64,
    pub t_target: f64,
    pub dt: f64,
    pub dt_raw: f64,
    pub dt_last: f64,
    pub steps: u64,
    pub umax2: u32,
    pub amax2: u32,
    pub crossings: u32,
    pub tiles_done: u32,
    pub blocks_done: u32,
    /// Continuity density: (steps + 1) mod 2^32 of the last step whose density pass re-summed.
    pub resum_mark: u32,
}

/// Mirrors `struct StepLimits` in kernels/common.cuh.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct StepLimits {
    pub dt_fixed: f64,
    pub cfl: f64,
    pub visc: f64,
    pub force: f64,
    pub c0: f64,
    pub nu_max: f64,
    pub h: f64,
    pub dt_surface: f64,
}

// SAFETY: plain #[repr(C)] structs of 4- and 8-byte scalars with the same layout as the CUDA
// structs (checked by tests/params_layout.rs).
unsafe impl DeviceRepr for Params {}
unsafe impl DeviceRepr for StepLimits {}
unsafe impl DeviceRepr for StepState {}
// SAFETY: all-zero bits are a valid StepState (t = 0, no steps).
unsafe impl cudarc::driver::ValidAsZeroBits for StepState {}

/// The CUDA source of one module with the shared header inlined (what NVRTC compiles).
pub fn nvrtc_source(src: &str) -> String {
    src.replace("#include \"common.cuh\"", COMMON_CUH)
}

/// Is a CUDA driver with at least one device present?
pub fn device_available() -> bool {
    // SAFETY: only probes whether the shared library can be opened.
    if !unsafe { cudarc::driver::sys::is_culib_present() } {
        return false;
    }
    CudaContext::device_count().map(|n| n > 0).unwrap_or(false)
}

fn no_device_reason() -> String {
    // SAFETY: only probes whether the shared library can be opened.
    if !unsafe { cudarc::driver::sys::is_culib_present() } {
        return "no CUDA driver (libcuda.so) on this machine".into();
    }
    match CudaContext::device_count() {
        Ok(0) => "the CUDA driver reports no device".into(),
        Ok(_) => "device present".into(),
        Err(e) => format!("the CUDA driver failed to initialise ({e:?})"),
    }
}

fn drv(e: DriverError, what: &str) -> anyhow::Error {
    anyhow!("CUDA error in {what}: {e:?}")
}

/// The loaded kernels and where they came from.
pub struct Kernels {
    pub funcs: HashMap<String, CudaFunction>,
    /// "nvcc PTX (compute_80)" or "NVRTC (compute_90)".
    pub origin: String,
}

/// NVRTC options of `--fast-math`: flush-to-zero, approximate square root and division.
pub const FAST_MATH_OPTS: [&str; 3] = ["-ftz=true", "-prec-sqrt=false", "-prec-div=false"];

/// The NVRTC options beyond `--std=c++17`, as compiled and as named in the kernel origin:
/// `--fast-math`'s, then SPHGPU_NVRTC_OPTS (extra options for experiments, e.g.
/// "--maxrregcount=64", space-separated; docs/performance.md records what they measured).
fn extra_nvrtc_options(fast_math: bool) -> Vec<String> {
    let mut o: Vec<String> = if fast_math { FAST_MATH_OPTS.map(String::from).to_vec() } else { Vec::new() };
    if let Ok(extra) = std::env::var("SPHGPU_NVRTC_OPTS") {
        o.extend(extra.split_whitespace().map(String::from));
    }
    o
}

fn compile_nvrtc(name: &str, src: &str, cc: (i32, i32), fast_math: bool) -> Result<String> {
    // SAFETY: only probes whether the shared library can be opened.
    if !unsafe { cudarc::nvrtc::sys::is_culib_present() } {
        bail!("kernel module `{name}` needs NVRTC (libnvrtc.so) at run time, and none was found: install the CUDA toolkit's NVRTC, or build on a machine with nvcc so the PTX is embedded");
    }
    let arch: &'static str = Box::leak(format!("compute_{}{}", cc.0, cc.1).into_boxed_str());
    let mut options = vec!["--std=c++17".to_string()];
    options.extend(extra_nvrtc_options(fast_math));
    let opts = cudarc::nvrtc::CompileOptions { arch: Some(arch), options, ..Default::default() };
    let ptx = cudarc::nvrtc::compile_ptx_with_opts(nvrtc_source(src), opts)
        .map_err(|e| anyhow!("NVRTC failed on kernels/{name}.cu: {e}"))?;
    Ok(ptx.to_src())
}

/// Load every module: embedded nvcc PTX first, NVRTC when there is none or the driver rejects it,
/// and always with `fast_math` (the embedded PTX is IEEE).
pub fn load_kernels(ctx: &Arc<CudaContext>, fast_math: bool) -> Result<Kernels> {
    let cc = ctx.compute_capability().map_err(|e| drv(e, "querying the compute capability"))?;
    let mut funcs = HashMap::new();
    let mut origins = Vec::new();
    for (name, src, ptx) in MODULES {
        let mut module = None;
        if let Some(p) = ptx.filter(|_| !fast_math) {
            match ctx.load_module(cudarc::nvrtc::Ptx::from_src(p)) {
                Ok(m) => {
                    module = Some(m);
                    origins.push(format!("nvcc PTX ({NVCC_ARCH})"));
                }
                Err(e) => eprintln!("sphgpu: the driver rejected the nvcc PTX of {name} ({e:?}); compiling with NVRTC"),
            }
        }
        let module = match module {
            Some(m) => m,
            None => {
                let p = compile_nvrtc(name, src, cc, fast_math)?;
                let extra: String = extra_nvrtc_options(fast_math).iter().map(|o| format!(" {o}")).collect();
                origins.push(format!("NVRTC (compute_{}{}{extra})", cc.0, cc.1));
                ctx.load_module(cudarc::nvrtc::Ptx::from_src(p))
                    .map_err(|e| drv(e, &format!("loading module {name}")))?
            }
        };
        for fname in entry_points(src) {
            let f = module.load_function(&fname).map_err(|e| drv(e, &format!("loading kernel {fname}")))?;
            funcs.insert(fname, f);
        }
    }
    origins.dedup();
    Ok(Kernels { funcs, origin: origins.join(", ") })
}

/// Open device 0 with event tracking off (one stream; ordering is the stream's).
fn open_context() -> Result<Arc<CudaContext>> {
    if !device_available() {
        bail!("--backend cuda: no usable GPU ({}); run with --backend cpu or --backend auto", no_device_reason());
    }
    let ctx = CudaContext::new(0).map_err(|e| drv(e, "creating the context on device 0"))?;
    // SAFETY: all work goes to the one default stream, so cross-stream tracking is not needed.
    unsafe { ctx.disable_event_tracking() };
    Ok(ctx)
}

/// Print the device, the kernel origin and each kernel's registers and shared memory.
pub fn print_info(block: u32) {
    if !device_available() {
        println!("cuda backend: unavailable ({})", no_device_reason());
        return;
    }
    let r = (|| -> Result<()> {
        let ctx = open_context()?;
        let name = ctx.name().unwrap_or_default();
        let cc = ctx.compute_capability().unwrap_or((0, 0));
        let (free, total) = ctx.mem_get_info().unwrap_or((0, 0));
        println!(
            "cuda backend: {name}, compute capability {}.{}, {:.1} GiB free of {:.1} GiB",
            cc.0,
            cc.1,
            free as f64 / 1073741824.0,
            total as f64 / 1073741824.0
        );
        let k = load_kernels(&ctx, false)?;
        println!("kernels: {}", k.origin);
        let mut names: Vec<_> = k.funcs.keys().cloned().collect();
        names.sort();
        println!("{:<26} {:>5} {:>11} {:>10} {:>14}", "kernel", "regs", "static smem", "local B", "max threads");
        for n in names {
            let f = &k.funcs[&n];
            println!(
                "{:<26} {:>5} {:>11} {:>10} {:>14}",
                n,
                f.num_regs().unwrap_or(-1),
                f.shared_size_bytes().unwrap_or(-1),
                f.local_size_bytes().unwrap_or(-1),
                f.max_threads_per_block().unwrap_or(-1)
            );
        }
        println!(
            "block size {block}: {}",
            match check_block_size(&ctx, &k, block) {
                Ok(()) => "accepted".to_string(),
                Err(e) => e.to_string(),
            }
        );
        Ok(())
    })();
    if let Err(e) = r {
        println!("cuda backend: error: {e:#}");
    }
}

/// Reject a block size the device or a kernel cannot take, naming the limit.
pub fn check_block_size(ctx: &Arc<CudaContext>, k: &Kernels, block: u32) -> Result<()> {
    let dev_max = ctx.attribute(CUdevice_attribute::CU_DEVICE_ATTRIBUTE_MAX_THREADS_PER_BLOCK).unwrap_or(1024) as u32;
    let name = ctx.name().unwrap_or_else(|_| "this GPU".into());
    if block == 0 || block % 32 != 0 {
        bail!("--block-size {block}: must be a multiple of 32 (the kernels' warp reductions use whole warps)");
    }
    if block > dev_max {
        bail!("--block-size {block}: {name} allows at most {dev_max} threads per block");
    }
    let smem_max =
        ctx.attribute(CUdevice_attribute::CU_DEVICE_ATTRIBUTE_MAX_SHARED_MEMORY_PER_BLOCK).unwrap_or(49152) as u32;
    let mut names: Vec<&String> = k.funcs.keys().collect();
    names.sort();
    for n in names {
        if matches!(n.as_str(), "cell_tile_sums" | "cell_scan_apply" | "set_target" | "diagnose_finish")
            || n.starts_with("slab_")
            || n.starts_with("own_maxima")
        {
            continue; // fixed launch shapes
        }
        let f = &k.funcs[n];
        let m = f.max_threads_per_block().unwrap_or(1024) as u32;
        if block > m {
            bail!(
                "--block-size {block}: kernel {n} can run at most {m} threads per block on {name} (it uses {} registers per thread); choose {} or less",
                f.num_regs().unwrap_or(0),
                m / 32 * 32
            );
        }
        let dynamic = if n.starts_with("cell_ranges_reorder") { 4 * (block + 1) } else { 0 };
        let need = dynamic + f.shared_size_bytes().unwrap_or(0) as u32;
        if need > smem_max {
            bail!("--block-size {block}: kernel {n} would need {need} bytes of shared memory per block, {name} allows {smem_max}");
        }
    }
    Ok(())
}

/// Raw device pointer of a buffer (event tracking is off, so nothing to synchronise).
fn ptr<T>(s: &CudaSlice<T>, stream: &CudaStream) -> u64 {
    let (p, _sync) = s.device_ptr(stream);
    p
}

struct Buffers {
    pos: [[CudaSlice<f32>; 3]; 2],
    vel: [[CudaSlice<f32>; 3]; 2],
    acc: [CudaSlice<f32>; 3],
    sigma: CudaSlice<f32>,
    pres: CudaSlice<f32>,
    /// (p / sigma^2, 1 / sigma^2) per particle, float2.
    pterm: CudaSlice<f32>,
    id: [CudaSlice<u32>; 2],
    /// Phase ids (multiphase scenes only).
    phase: Option<[CudaSlice<u32>; 2]>,
    /// Colour gradient and curvature (surface tension only).
    gradc: Option<[CudaSlice<f32>; 3]>,
    kappa: Option<CudaSlice<f32>>,
    /// With `Params::CURV_INTERFACE` or `CURV_MEAN`: the other phase's kernel share per particle
    /// (CURV_INTERFACE), then with CURV_MEAN the raw curvatures once the shares are used; the
    /// distance-from-interface table (physics::kernel::plane_depth_table) only with
    /// CURV_INTERFACE.
    cfrac: Option<CudaSlice<f32>>,
    depth: Option<CudaSlice<f32>>,
    /// Particle-shifting displacement (shifting only).
    shift: Option<[CudaSlice<f32>; 3]>,
    /// Compensated drift (`pos_carry` only): the float32 remainder of each position, two
    /// buffers like the positions (the reorder copies one into the other).
    carry: Option<[[CudaSlice<f32>; 3]; 2]>,
    /// Continuity density with shifting: the displacement the last drift applied, in the step's
    /// new order (the reorder's copy), whose density change the force pass adds to sigma as an
    /// increment (not to the rate the next predictor reads).
    shift_applied: Option<[CudaSlice<f32>; 3]>,
    /// `density = "continuity"` only: sigma^n in the step's new order (the reorder's copy;
    /// `sigma` holds the state, sigma^{n+1} after the force pass) and d sigma/dt of the last
    /// force pass (the predictor's, read by the reorder at the old index).
    sig_step: Option<CudaSlice<f32>>,
    dsig: Option<CudaSlice<f32>>,
    /// Counting sort: cell hash per particle, its slot in the cell (then the sorted hashes),
    /// bucketed indices, the stable permutation, per-cell counts and per-tile sums.
    keys: CudaSlice<u32>,
    slots: CudaSlice<u32>,
    bucket: CudaSlice<u32>,
    perm: CudaSlice<u32>,
    count: CudaSlice<u32>,
    tile_sums: CudaSlice<u32>,
    cell_start: CudaSlice<u32>,
    state: CudaSlice<StepState>,
    diag: CudaSlice<DiagOut>,
}

/// Raw pointers of every buffer; unused third components alias the first.
#[derive(Clone, Copy)]
struct Ptrs {
    pos: [[u64; 3]; 2],
    vel: [[u64; 3]; 2],
    acc: [u64; 3],
    sigma: u64,
    pres: u64,
    pterm: u64,
    id: [u64; 2],
    /// 0 (null) when not allocated.
    phase: [u64; 2],
    gradc: [u64; 3],
    kappa: u64,
    cfrac: u64,
    depth: u64,
    shift: [u64; 3],
    /// 0 (null) without the compensated drift.
    carry: [[u64; 3]; 2],
    /// 0 (null) unless continuity density and shifting.
    shift_applied: [u64; 3],
    /// 0 (null) with the summation density.
    sig_step: u64,
    dsig: u64,
    keys: u64,
    slots: u64,
    bucket: u64,
    perm: u64,
    count: u64,
    tile_sums: u64,
    cell_start: u64,
    state: u64,
}

pub struct Cuda {
    ctx: Arc<CudaContext>,
    stream: Arc<CudaStream>,
    k: Kernels,
    origin: String,
    device: String,
    p: Params,
    limits: StepLimits,
    block: u32,
    n: u32,
    /// Particles the buffers hold (>= n; `reload` grows it by a quarter when it must).
    cap: usize,
    dim: usize,
    bufs: Buffers,
    ptrs: Ptrs,
    /// Buffer index holding the current positions and ids (flips every step).
    parity: usize,
    /// Threads per particle in density and forces.
    tpp: u32,
    /// The last block of kick_drift scans the cell counts (small grids) instead of two launches.
    fuse_scan: bool,
    /// Cell table by the paper's shared-memory kernel (default) or straight from the sort's scan.
    paper_cell_ranges: bool,
    /// The density and force kernels this scene runs (`body_kernels`).
    density_kernel: String,
    forces_kernel: String,
    /// The step graph for each starting position buffer and, with the continuity density's
    /// aligned graphs, each step count modulo the re-summation period (else 0).
    graphs: HashMap<(usize, u64), cudarc::driver::CudaGraph>,
    profile: bool,
    counters: Counters,
    memory: u64,
    host: StepState,
    /// The cell table matches the positions (false after a slab split or append until the next
    /// step; a restore builds it).
    grid_valid: bool,
    /// Buffers of the slab exchange (mpi-run only; allocated on first use).
    slab: Option<SlabBufs>,
}

/// Threads per particle for density and forces: enough groups to give every SM ~1024 threads,
/// a power of two in 1..=32, and 2 while N gives every SM 512-1024 threads (1 beyond). The
/// second rule is measured on the paper case (262,144 particles, H100: 0.2047 against 0.2148
/// ms/step in the developed flow; 1M particles are 15% slower with 2, so 1 stays from there).
pub fn threads_per_particle(n: usize, sms: usize) -> u32 {
    let n = n.max(1);
    let want = (sms * 1024) / n;
    let mut t = 1u32;
    while (t as usize) * 2 <= want && t < 32 {
        t *= 2;
    }
    if t == 1 && 2 * sms * 1024 >= n {
        t = 2;
    }
    t
}

/// Bytes of device memory a scene allocates, and that per particle (rounded up): the buffers
/// of `Cuda::new`, optional ones only where the scene uses them.
pub fn device_bytes(p: &Params, n: usize, dim: usize) -> (u64, u64) {
    let (n, d) = (n as u64, dim as u64);
    let ncells = p.ncell_total as u64 + 1;
    let mut words = n * (2 * d + 2 * d + d); // positions and velocities (two buffers), accelerations
    words += n * (1 + 1 + 2 + 2); // number density, pressure, pressure terms, ids (two buffers)
    words += 4 * n; // sort keys, slots, buckets, permutation
    if p.nphase > 1 {
        words += 2 * n; // phase ids
    }
    if p.st_coef > 0.0 {
        words += n * (d + 1); // colour gradient, curvature
        if p.curvature_scratch() {
            words += n; // kernel shares / raw curvatures
        }
        if p.curvature_depth_table() {
            words += crate::physics::kernel::DEPTH_TABLE_LEN as u64; // depth table
        }
    }
    if p.pos_carry != 0 {
        words += 2 * n * d; // compensated drift: position remainders (two buffers)
    }
    if p.shifting() {
        words += n * d; // shifting displacement
        if p.density_form != 0 {
            words += n * d; // continuity: the shift the last drift applied
        }
    }
    if p.density_form != 0 {
        words += 2 * n; // continuity: the step's copy of sigma, d sigma/dt
    }
    words += 2 * ncells + ncells.div_ceil(CELL_TILE as u64); // counts, offsets, tile sums
    let bytes = 4 * words + 1024; // + step state, diagnostics
    (bytes, bytes.div_ceil(n.max(1)))
}

fn fname(base: &str, dim: usize) -> String {
    format!("{base}_{dim}d")
}

/// The density and force kernels a scene needs (kernels/sph.cu): `_plain` without phases, CSF
/// and shifting, `_shift` without phases and CSF but with shifting, `_box` without a periodic
/// axis. The leaner bodies use fewer registers (forces, 2D: 60 against 85 unbounded), so a scene
/// runs only the physics it has.
/// Experiment switch SPHGPU_BODY=full: the full bodies whatever the scene (docs/performance.md).
pub fn body_kernels(p: &Params) -> (String, String) {
    let d = p.dim as usize;
    // the continuity density is summed by the plain and shifting bodies only (the scene check
    // keeps it to one phase, so never with surface tension), so the experiment switch does not
    // apply
    let full = p.density_form == 0 && std::env::var("SPHGPU_BODY").is_ok_and(|v| v == "full");
    let one_phase = !full && p.nphase <= 1 && p.st_coef <= 0.0;
    let body = match (one_phase, p.shifting()) {
        (true, false) => "_plain",
        (true, true) => "_shift",
        (false, _) => "",
    };
    let bx = if !full && p.periodic == 0 { "_box" } else { "" };
    let density = fname(&format!("density{bx}"), d);
    let forces = fname(&format!("forces{body}{bx}"), d);
    (density, forces)
}

fn alloc<T: DeviceRepr + cudarc::driver::ValidAsZeroBits>(
    stream: &Arc<CudaStream>,
    n: usize,
    free: usize,
    per_particle: usize,
    what: &str,
) -> Result<CudaSlice<T>> {
    stream.alloc_zeros::<T>(n.max(1)).map_err(|e| {
        if e.0 == CUresult::CUDA_ERROR_OUT_OF_MEMORY {
            anyhow!(
                "GPU out of memory allocating {what}: this device has {:.2} GiB free, enough for about {} particles at {per_particle} bytes each; lower particles.resolution",
                free as f64 / 1073741824.0,
                free / per_particle.max(1)
            )
        } else {
            drv(e, &format!("allocating {what}"))
        }
    })
}

/// Every device buffer of a scene, for `n` particles (the capacity: `Cuda::reload` may run
/// fewer); optional ones only where the scene uses them.
fn alloc_buffers(
    stream: &Arc<CudaStream>,
    params: &Params,
    n: usize,
    dim: usize,
    free0: usize,
    per_particle: usize,
) -> Result<Buffers> {
    let ncells = params.ncell_total as usize + 1;
    let a = |len: usize, what: &str| alloc::<f32>(stream, len, free0, per_particle, what);
    let au = |len: usize, what: &str| alloc::<u32>(stream, len, free0, per_particle, what);
    let three = |what: &str| -> Result<[CudaSlice<f32>; 3]> {
        let comp = |k: usize| if k < dim { n } else { 1 };
        Ok([a(comp(0), what)?, a(comp(1), what)?, a(comp(2), what)?])
    };
    Ok(Buffers {
        pos: [three("positions")?, three("positions")?],
        vel: [three("velocities")?, three("velocities")?],
        acc: three("accelerations")?,
        sigma: a(n, "number density")?,
        pres: a(n, "pressure")?,
        pterm: a(2 * n, "pressure terms")?,
        id: [au(n, "ids")?, au(n, "ids")?],
        phase: if params.nphase > 1 { Some([au(n, "phase ids")?, au(n, "phase ids")?]) } else { None },
        gradc: if params.st_coef > 0.0 { Some(three("colour gradient")?) } else { None },
        kappa: if params.st_coef > 0.0 { Some(a(n, "curvature")?) } else { None },
        cfrac: if params.curvature_scratch() {
            Some(a(n, "kernel shares of the other phase / raw curvatures")?)
        } else {
            None
        },
        depth: if params.curvature_depth_table() {
            let table = crate::physics::kernel::plane_depth_table(dim, crate::physics::kernel::DEPTH_TABLE_LEN);
            Some(stream.clone_htod(&table).map_err(|e| drv(e, "uploading the depth table"))?)
        } else {
            None
        },
        shift: if params.shifting() { Some(three("shifting displacement")?) } else { None },
        carry: if params.pos_carry != 0 {
            Some([three("position remainders")?, three("position remainders")?])
        } else {
            None
        },
        shift_applied: if params.shifting() && params.density_form != 0 {
            Some(three("applied shifting displacement")?)
        } else {
            None
        },
        sig_step: if params.density_form != 0 { Some(a(n, "number density (step copy)")?) } else { None },
        dsig: if params.density_form != 0 { Some(a(n, "density rate")?) } else { None },
        keys: au(n, "sort keys")?,
        slots: au(n, "sort slots")?,
        bucket: au(n, "sort buckets")?,
        perm: au(n, "sort permutation")?,
        count: au(ncells, "cell counts")?,
        tile_sums: au(ncells.div_ceil(CELL_TILE as usize), "cell tile sums")?,
        cell_start: au(ncells, "cell offsets")?,
        state: alloc::<StepState>(stream, 1, free0, per_particle, "step state")?,
        diag: alloc::<DiagOut>(stream, 1, free0, per_particle, "diagnostics")?,
    })
}
/// The raw pointers of `bufs` (kernel arguments; unused third components alias the first).
fn ptrs_of(bufs: &Buffers, stream: &Arc<CudaStream>, dim: usize) -> Ptrs {
    let s = stream;
    let p3 = |b: &[CudaSlice<f32>; 3]| {
        let p0 = ptr(&b[0], s);
        [p0, if dim > 1 { ptr(&b[1], s) } else { p0 }, if dim > 2 { ptr(&b[2], s) } else { p0 }]
    };
    Ptrs {
        pos: [p3(&bufs.pos[0]), p3(&bufs.pos[1])],
        vel: [p3(&bufs.vel[0]), p3(&bufs.vel[1])],
        acc: p3(&bufs.acc),
        sigma: ptr(&bufs.sigma, s),
        pres: ptr(&bufs.pres, s),
        pterm: ptr(&bufs.pterm, s),
        id: [ptr(&bufs.id[0], s), ptr(&bufs.id[1], s)],
        phase: bufs.phase.as_ref().map_or([0, 0], |b| [ptr(&b[0], s), ptr(&b[1], s)]),
        gradc: bufs.gradc.as_ref().map_or([0; 3], p3),
        kappa: bufs.kappa.as_ref().map_or(0, |b| ptr(b, s)),
        cfrac: bufs.cfrac.as_ref().map_or(0, |b| ptr(b, s)),
        depth: bufs.depth.as_ref().map_or(0, |b| ptr(b, s)),
        shift: bufs.shift.as_ref().map_or([0; 3], p3),
        carry: bufs.carry.as_ref().map_or([[0; 3]; 2], |b| [p3(&b[0]), p3(&b[1])]),
        shift_applied: bufs.shift_applied.as_ref().map_or([0; 3], p3),
        sig_step: bufs.sig_step.as_ref().map_or(0, |b| ptr(b, s)),
        dsig: bufs.dsig.as_ref().map_or(0, |b| ptr(b, s)),
        keys: ptr(&bufs.keys, s),
        slots: ptr(&bufs.slots, s),
        bucket: ptr(&bufs.bucket, s),
        perm: ptr(&bufs.perm, s),
        count: ptr(&bufs.count, s),
        tile_sums: ptr(&bufs.tile_sums, s),
        cell_start: ptr(&bufs.cell_start, s),
        state: ptr(&bufs.state, s),
    }
}

pub fn create(
    params: &Params,
    set: &ParticleSet,
    st: Stepping,
    opts: &super::BackendOptions,
) -> Result<Box<dyn Backend>> {
    Ok(Box::new(Cuda::new(params, set, st, opts)?))
}

impl Cuda {
    pub fn new(params: &Params, set: &ParticleSet, st: Stepping, opts: &super::BackendOptions) -> Result<Cuda> {
        let (block, profile) = (opts.block_size, opts.profile);
        let ctx = open_context()?;
        // a created stream: the legacy default stream cannot be captured into a graph
        let stream = ctx.new_stream().map_err(|e| drv(e, "creating a stream"))?;
        let k = load_kernels(&ctx, opts.fast_math)?;
        check_block_size(&ctx, &k, block)?;
        let origin = k.origin.clone();
        let cc = ctx.compute_capability().unwrap_or((0, 0));
        let device = format!("{} (sm_{}{})", ctx.name().unwrap_or_default(), cc.0, cc.1);
        let n = set.len();
        let dim = set.dim;
        let (free_dev, _) = ctx.mem_get_info().map_err(|e| drv(e, "reading free memory"))?;
        // SPHGPU_GPU_FREE_BYTES: pretend the device has this much free (tests of the message)
        let free0 = std::env::var("SPHGPU_GPU_FREE_BYTES").ok().and_then(|v| v.parse().ok()).unwrap_or(free_dev);
        let ncells = params.ncell_total as usize + 1;
        let (need, per_particle) = device_bytes(params, n, dim);
        if need > free0 as u64 {
            bail!(
                "GPU out of memory: {n} particles need {:.2} GiB ({per_particle} bytes each, cell tables included) and {device} has {:.2} GiB free, enough for about {} particles; lower particles.resolution",
                need as f64 / 1073741824.0,
                free0 as f64 / 1073741824.0,
                ((free0 as f64 * 0.98) / per_particle as f64) as u64
            );
        }
        let bufs = alloc_buffers(&stream, params, n, dim, free0, per_particle as usize)?;
        let (free1, _) = ctx.mem_get_info().map_err(|e| drv(e, "reading free memory"))?;
        let ptrs = ptrs_of(&bufs, &stream, dim);
        let limits = StepLimits {
            dt_fixed: st.dt_fixed,
            cfl: st.limits.cfl,
            visc: st.limits.viscous,
            force: st.limits.force,
            c0: st.c0,
            nu_max: params.nu_max() as f64,
            h: params.h as f64,
            dt_surface: st.dt_surface,
        };
        let sms = ctx.attribute(CUdevice_attribute::CU_DEVICE_ATTRIBUTE_MULTIPROCESSOR_COUNT).unwrap_or(100) as usize;
        let requested =
            opts.threads_per_particle.or_else(|| std::env::var("SPHGPU_TPP").ok().and_then(|s| s.parse::<u32>().ok()));
        let tpp = match requested {
            Some(t) if t.is_power_of_two() && t <= 32 => t,
            _ => threads_per_particle(n, sms),
        }
        .min(block);
        let fuse_scan = ncells <= FUSED_SCAN_CELLS;
        // experiment switch (docs/performance.md): SPHGPU_CELL_RANGES=scan skips the paper's
        // cell-range kernel
        let paper_cell_ranges = std::env::var("SPHGPU_CELL_RANGES").map_or(true, |s| s != "scan");
        let (density_kernel, forces_kernel) = body_kernels(params);
        let mut me = Cuda {
            ctx: ctx.clone(),
            stream: stream.clone(),
            k,
            origin,
            device,
            p: *params,
            limits,
            block,
            n: n as u32,
            cap: n,
            dim,
            bufs,
            ptrs,
            parity: 0,
            tpp,
            fuse_scan,
            paper_cell_ranges,
            density_kernel,
            forces_kernel,
            graphs: HashMap::new(),
            profile,
            counters: Counters::default(),
            memory: free_dev.saturating_sub(free1) as u64, // the driver's figure, not the override
            host: StepState::default(),
            grid_valid: true,
            slab: None,
        };
        me.upload(set)?;
        me.prime()?;
        Ok(me)
    }

    fn upload(&mut self, set: &ParticleSet) -> Result<()> {
        let d = self.dim;
        let n = set.len();
        for k in 0..d {
            let xs: Vec<f32> = (0..n).map(|i| set.pos[i * d + k]).collect();
            let vs: Vec<f32> = (0..n).map(|i| set.vel[i * d + k]).collect();
            self.stream.memcpy_htod(&xs, &mut self.bufs.pos[0][k]).map_err(|e| drv(e, "uploading positions"))?;
            self.stream.memcpy_htod(&vs, &mut self.bufs.vel[0][k]).map_err(|e| drv(e, "uploading velocities"))?;
            self.stream.synchronize().map_err(|e| drv(e, "uploading particles"))?;
        }
        let ids: Vec<u32> = (0..n as u32).collect();
        self.stream.memcpy_htod(&ids, &mut self.bufs.id[0]).map_err(|e| drv(e, "uploading ids"))?;
        if let Some(ph) = self.bufs.phase.as_mut() {
            self.stream.memcpy_htod(&set.phase, &mut ph[0]).map_err(|e| drv(e, "uploading phases"))?;
        }
        self.stream.synchronize().map_err(|e| drv(e, "uploading particles"))?;
        Ok(())
    }

    fn f(&self, name: &str) -> &CudaFunction {
        &self.k.funcs[name]
    }

    fn cfg(&self, grid: u32, block: u32, smem: u32) -> LaunchConfig {
        launch_cfg(grid, block, smem)
    }

    /// The initial evaluation at t = 0: sort, density and forces with dt = 0, then the first step.
    fn prime(&mut self) -> Result<()> {
        let st0 = StepState { t_target: 0.0, ..Default::default() };
        self.stream.memcpy_htod(&[st0], &mut self.bufs.state).map_err(|e| drv(e, "uploading step state"))?;
        self.stream.synchronize().map_err(|e| drv(e, "uploading step state"))?;
        // dt = 0: kick-drift changes nothing, forces give a(0); finish_step counts no step. The
        // initial density is the summation with either density form.
        self.enqueue_step(self.parity, None, true, true)?;
        self.parity ^= 1;
        self.read_state()?;
        Ok(())
    }

    fn read_state(&mut self) -> Result<StepState> {
        let v = self.download(&self.bufs.state, "reading step state")?;
        self.host = v[0];
        Ok(self.host)
    }

    /// Copy a buffer (or a view of one) to the host and wait for it.
    fn download<T: DeviceRepr, B: cudarc::driver::DevicePtr<T>>(&self, b: &B, what: &str) -> Result<Vec<T>> {
        let v = self.stream.clone_dtoh(b).map_err(|e| drv(e, what))?;
        self.stream.synchronize().map_err(|e| drv(e, what))?;
        Ok(v)
    }

    /// The first n entries of a per-particle buffer (its capacity may be larger).
    fn field<T: DeviceRepr>(&self, b: &CudaSlice<T>, what: &str) -> Result<Vec<T>> {
        self.download(&b.slice(0..(self.n as usize).min(b.len())), what)
    }

    /// The density + EOS kernel (`density_kernel`, tpp threads per particle) over the positions
    /// and phases of buffer `par` and the cell offsets in `cell_start`: the number density into
    /// `sigma` (a device pointer: the state array, or the continuity density's step copy), the
    /// pressure terms into pres / pterm. Step 4 of [`Self::enqueue_step`], and a restore's
    /// density.
    fn enqueue_density(&self, par: usize, sigma: u64) -> Result<()> {
        let pr = &self.ptrs;
        let tpp = self.tpp;
        let ggrid = (self.n as u64 * tpp as u64).div_ceil(self.block as u64) as u32;
        let mut l = self.stream.launch_builder(self.f(&self.density_kernel));
        l.arg(&self.p);
        for k in 0..3 {
            l.arg(&pr.pos[par][k]);
        }
        l.arg(&pr.cell_start).arg(&sigma).arg(&pr.pres).arg(&pr.pterm).arg(&pr.phase[par]).arg(&pr.state).arg(&tpp);
        // SAFETY: n-element positions and phases (null in single-phase scenes, never read then)
        // of buffer `par`, the offsets of that order (ncell_total + 1 entries), sigma and pres
        // (n) and pterm (2n floats), the step state; matches DENSITY_ARGS in kernels/sph.cu.
        unsafe { l.launch(self.cfg(ggrid, self.block, 0)) }.map_err(|e| drv(e, "density"))?;
        Ok(())
    }

    /// Enqueue one whole step starting from position buffer `par`. With `events`, record an
    /// event after each stage (profiling).
    /// `initial`: the density by summation also with the continuity density (the first evaluation).
    /// `density`: launch the density kernel (false only in an aligned graph's steps that do not
    /// re-sum the continuity density, where it would exit at once).
    fn enqueue_step(
        &self,
        par: usize,
        mut events: Option<&mut Vec<cudarc::driver::CudaEvent>>,
        initial: bool,
        density: bool,
    ) -> Result<()> {
        let d = self.dim;
        let q = 1 - par;
        let pr = &self.ptrs;
        let n = self.n;
        let b = self.block;
        let grid = n.div_ceil(b);
        let m = self.p.ncell_total + 1;
        let fuse = self.fuse_scan as u32;
        let s = &self.stream;
        let mark = |ev: &mut Option<&mut Vec<cudarc::driver::CudaEvent>>| -> Result<()> {
            if let Some(v) = ev.as_deref_mut() {
                v.push(
                    s.record_event(Some(cudarc::driver::sys::CUevent_flags::CU_EVENT_DEFAULT))
                        .map_err(|e| drv(e, "recording an event"))?,
                );
            }
            Ok(())
        };
        mark(&mut events)?;
        // 1. kick + drift + cell hash, counted per cell (velocities live in buffer 0)
        let f = self.f(&fname("kick_drift", d));
        let mut l = s.launch_builder(f);
        l.arg(&self.p);
        for k in 0..3 {
            l.arg(&pr.pos[par][k]);
        }
        for k in 0..3 {
            l.arg(&pr.vel[0][k]);
        }
        for k in 0..3 {
            l.arg(&pr.acc[k]);
        }
        l.arg(&pr.state).arg(&pr.keys).arg(&pr.slots).arg(&pr.count).arg(&pr.cell_start).arg(&m).arg(&fuse);
        for k in 0..3 {
            l.arg(&pr.shift[k]);
        }
        for k in 0..3 {
            l.arg(&pr.carry[par][k]);
        }
        // SAFETY: every pointer is a live allocation of at least n elements (third components
        // alias the first in 2D and are never read; shift and carry null where the scene has
        // none); the signature matches kernels/integrate.cu.
        unsafe { l.launch(self.cfg(grid, b, 0)) }.map_err(|e| drv(e, "kick_drift"))?;
        mark(&mut events)?;
        // 2. counting sort by cell: scan the counts (unless kick_drift's last block did), bucket,
        // then rank within each cell; the offsets land in cell_start, which step 3 rewrites
        // (the paper's kernel) with the same values.
        if !self.fuse_scan {
            let tiles = m.div_ceil(CELL_TILE);
            let mut l = s.launch_builder(self.f("cell_tile_sums"));
            l.arg(&pr.count).arg(&m).arg(&pr.tile_sums);
            // SAFETY: count has m entries, tile_sums ceil(m / CELL_TILE); matches kernels/grid.cu.
            unsafe { l.launch(self.cfg(tiles, SCAN_THREADS, 0)) }.map_err(|e| drv(e, "cell_tile_sums"))?;
            let mut l = s.launch_builder(self.f("cell_scan_apply"));
            l.arg(&pr.count).arg(&m).arg(&pr.tile_sums).arg(&pr.cell_start);
            // SAFETY: as above; cell_start has m entries.
            unsafe { l.launch(self.cfg(tiles, SCAN_THREADS, 0)) }.map_err(|e| drv(e, "cell_scan_apply"))?;
        }
        let mut l = s.launch_builder(self.f("cell_scatter"));
        l.arg(&pr.keys).arg(&pr.slots).arg(&n).arg(&pr.cell_start).arg(&pr.bucket);
        // SAFETY: n-element key, slot and bucket buffers; offsets + slot < n by construction.
        unsafe { l.launch(self.cfg(grid, b, 0)) }.map_err(|e| drv(e, "cell_scatter"))?;
        if self.paper_cell_ranges {
            let mut l = s.launch_builder(self.f("cell_rank"));
            l.arg(&pr.keys).arg(&n).arg(&pr.cell_start).arg(&pr.bucket).arg(&pr.slots).arg(&pr.perm);
            // SAFETY: as above; the sorted hashes overwrite the slots, which are no longer read.
            unsafe { l.launch(self.cfg(grid, b, 0)) }.map_err(|e| drv(e, "cell_rank"))?;
        }
        mark(&mut events)?;
        // 3. cell offsets (the paper's kernel: hash staged in shared memory) + reorder into cell
        // order; or rank + reorder in one pass over the scan's offsets
        let f = if self.paper_cell_ranges {
            self.f(&fname("cell_ranges_reorder", d))
        } else {
            self.f(&fname("cell_rank_reorder", d))
        };
        let mut l = s.launch_builder(f);
        if self.paper_cell_ranges {
            l.arg(&self.p).arg(&pr.slots).arg(&pr.perm).arg(&pr.cell_start);
        } else {
            l.arg(&self.p).arg(&pr.keys).arg(&pr.cell_start).arg(&pr.bucket);
        }
        for k in 0..3 {
            l.arg(&pr.pos[par][k]);
        }
        for k in 0..3 {
            l.arg(&pr.pos[q][k]);
        }
        for k in 0..3 {
            l.arg(&pr.vel[0][k]);
        }
        for k in 0..3 {
            l.arg(&pr.vel[1][k]);
        }
        l.arg(&pr.id[par]).arg(&pr.id[q]).arg(&pr.phase[par]).arg(&pr.phase[q]);
        // continuity density: sigma and its rate into the new order, the predicted pressure
        let continuity = pr.sig_step != 0 && !initial;
        let null = 0u64;
        if continuity {
            l.arg(&pr.sigma).arg(&pr.dsig).arg(&pr.sig_step).arg(&pr.pres).arg(&pr.pterm);
        } else {
            for _ in 0..5 {
                l.arg(&null);
            }
        }
        l.arg(&pr.state);
        // continuity density with shifting: the shift the drift applied, into the new order
        let carry_shift = continuity && pr.shift_applied[0] != 0;
        for k in 0..3 {
            l.arg(if carry_shift { &pr.shift[k] } else { &null });
        }
        for k in 0..3 {
            l.arg(if carry_shift { &pr.shift_applied[k] } else { &null });
        }
        // compensated drift: the position remainders into the new order (null without)
        for k in 0..3 {
            l.arg(&pr.carry[par][k]);
        }
        for k in 0..3 {
            l.arg(&pr.carry[q][k]);
        }
        // SAFETY: n-element buffers (phase pointers null in single-phase scenes, never read then;
        // the continuity pointers null with the summation density and in the initial step, the
        // shift pointers also without shifting; only components k < dim are touched),
        // cell_start has ncell_total + 1 entries; dynamic shared
        // memory holds block + 1 hashes.
        let smem = if self.paper_cell_ranges { 4 * (b + 1) } else { 0 };
        unsafe { l.launch(self.cfg(grid, b, smem)) }.map_err(|e| drv(e, "cell_ranges_reorder"))?;
        mark(&mut events)?;
        // 4. density + EOS (tpp threads per particle); the continuity density sums only in the
        // initial evaluation and on its re-summation steps, into the step copy the force pass reads
        let tpp = self.tpp;
        let ggrid = (n as u64 * tpp as u64).div_ceil(b as u64) as u32;
        // sigma^n of this step in the new order
        let sig_now = if pr.sig_step != 0 { &pr.sig_step } else { &pr.sigma };
        if !continuity || (self.p.density_resum > 0 && density) {
            // with the continuity density the kernel sums on its re-summation steps only
            // (decided on the device from the step count; the others leave at once)
            self.enqueue_density(q, *sig_now)?;
        }
        mark(&mut events)?;
        // 4b. surface tension: colour gradient, then curvature (only when the scene has it)
        if self.bufs.kappa.is_some() {
            let stages: &[&str] = if self.p.st_curvature & Params::CURV_MEAN != 0 {
                &["colour_gradient", "curvature", "curvature_mean"]
            } else {
                &["colour_gradient", "curvature"]
            };
            for &stage in stages {
                let f = self.f(&fname(stage, d));
                let mut l = s.launch_builder(f);
                l.arg(&self.p);
                for k in 0..3 {
                    l.arg(&pr.pos[q][k]);
                }
                l.arg(&pr.cell_start).arg(&pr.sigma).arg(&pr.pterm).arg(&pr.phase[q]);
                for k in 0..3 {
                    l.arg(&pr.gradc[k]);
                }
                l.arg(&pr.kappa).arg(&pr.cfrac).arg(&pr.depth).arg(&tpp);
                // SAFETY: surface tension implies two phases, so phase, gradc and kappa are
                // allocated n-element buffers; cfrac (n) is allocated with CURV_INTERFACE or
                // CURV_MEAN, else null, and depth (DEPTH_TABLE_LEN) with CURV_INTERFACE, else null
                // (the kernels test the same flags); matches ST_ARGS in kernels/sph.cu.
                unsafe { l.launch(self.cfg(ggrid, b, 0)) }.map_err(|e| drv(e, stage))?;
            }
        }
        mark(&mut events)?;
        // 5. forces + closing half kick + dt reduction; the last block finishes the step
        let f = self.f(&self.forces_kernel);
        let mut l = s.launch_builder(f);
        l.arg(&self.p);
        for k in 0..3 {
            l.arg(&pr.pos[q][k]);
        }
        for k in 0..3 {
            l.arg(&pr.vel[1][k]);
        }
        l.arg(&pr.cell_start).arg(&pr.pterm);
        for k in 0..3 {
            l.arg(&pr.acc[k]);
        }
        for k in 0..3 {
            l.arg(&pr.vel[0][k]);
        }
        l.arg(&pr.state).arg(&self.limits).arg(&pr.phase[q]).arg(sig_now);
        l.arg(&pr.kappa);
        for k in 0..3 {
            l.arg(&pr.shift[k]);
        }
        // continuity density: the corrected sigma into the state array, and the rate
        if pr.sig_step != 0 {
            l.arg(&pr.sigma).arg(&pr.dsig);
        } else {
            l.arg(&null).arg(&null);
        }
        // with shifting also the shift the drift applied (null otherwise)
        for k in 0..3 {
            l.arg(&pr.shift_applied[k]);
        }
        l.arg(&tpp);
        // SAFETY: as above; reads velocity buffer 1 and writes buffer 0, never the same; the
        // optional buffers are null exactly when the scene does not use them.
        unsafe { l.launch(self.cfg(ggrid, b, 0)) }.map_err(|e| drv(e, "forces"))?;
        mark(&mut events)?;
        Ok(())
    }

    /// Run `count` steps (graphs, or timed single launches when profiling).
    fn run_steps(&mut self, count: u64) -> Result<()> {
        if count > 0 {
            self.grid_valid = true;
        }
        // the continuity density re-summed every `resum` steps: graphs aligned to it
        let resum = self.p.density_resum as u64;
        let aligned = self.bufs.dsig.is_some() && resum > 1 && resum <= RESUM_GRAPH_MAX;
        let len = if aligned {
            let period = if resum % 2 == 0 { resum } else { 2 * resum };
            period * GRAPH_STEPS.div_ceil(period)
        } else {
            GRAPH_STEPS
        };
        let mut left = count;
        while left > 0 {
            if self.profile || left < len {
                // a lone step (profiling; the last before an output; every step of an MPI rank,
                // whose particle count changes each time): launched directly, no graph to capture
                let mut ev = Vec::new();
                self.enqueue_step(self.parity, self.profile.then_some(&mut ev), false, true)?;
                if self.profile {
                    self.stream.synchronize().map_err(|e| drv(e, "a step"))?;
                    let ms = |a: usize, b: usize| -> Duration {
                        Duration::from_secs_f64(ev[a].elapsed_ms(&ev[b]).unwrap_or(0.0) as f64 / 1e3)
                    };
                    self.counters.integrate += ms(0, 1);
                    self.counters.sort += ms(1, 2);
                    self.counters.cell_ranges += ms(2, 3);
                    self.counters.density += ms(3, 4);
                    self.counters.surface_tension += ms(4, 5);
                    self.counters.forces += ms(5, 6); // includes the dt reduction (fused)
                }
                self.parity ^= 1;
                left -= 1;
                continue;
            }
            // GRAPH_STEPS steps in one graph per starting parity (an even count: the parity after
            // it is the one before); with the aligned re-summation graphs, `len` steps per parity
            // and phase (the device's step count modulo R before the graph; host.steps is
            // current at entry, and only the last graph before an output can hold zero steps)
            let phase = if aligned { (self.host.steps + (count - left)) % resum } else { 0 };
            let key = (self.parity, phase);
            if !self.graphs.contains_key(&key) {
                self.stream
                    .begin_capture(cudarc::driver::sys::CUstreamCaptureMode::CU_STREAM_CAPTURE_MODE_THREAD_LOCAL)
                    .map_err(|e| drv(e, "beginning graph capture"))?;
                let mut par = self.parity;
                let mut r = Ok(());
                for k in 0..len {
                    let density = !aligned || (phase + k + 1) % resum == 0;
                    r = r.and_then(|_| self.enqueue_step(par, None, false, density));
                    par ^= 1;
                }
                let g = self
                    .stream
                    .end_capture(cudarc::driver::sys::CUgraphInstantiate_flags(0))
                    .map_err(|e| drv(e, "instantiating the step graph"))?;
                r?;
                let g = g.ok_or_else(|| anyhow!("CUDA graph capture produced no graph"))?;
                self.graphs.insert(key, g);
            }
            self.graphs[&key].launch().map_err(|e| drv(e, "launching the step graph"))?;
            left -= len;
        }
        Ok(())
    }

    /// Download a device buffer set (one per component) into an interleaved vector.
    fn interleave(&self, comps: &[CudaSlice<f32>; 3]) -> Result<Vec<f32>> {
        let d = self.dim;
        let n = self.n as usize;
        let mut out = vec![0.0f32; n * d];
        for (k, c) in comps.iter().enumerate().take(d) {
            let h = self.field(c, "downloading a field")?;
            for i in 0..n {
                out[i * d + k] = h[i];
            }
        }
        Ok(out)
    }

    /// Ids of the particles in the current order.
    pub fn ids(&self) -> Result<Vec<u32>> {
        self.field(&self.bufs.id[self.parity], "downloading ids")
    }

    /// Phase ids in the current order (empty in single-phase scenes).
    fn phases(&self) -> Result<Vec<u32>> {
        match &self.bufs.phase {
            Some(b) => self.field(&b[self.parity], "downloading phases"),
            None => Ok(Vec::new()),
        }
    }
}

/// Device buffers of the slab exchange (`sphgpu mpi-run`), allocated on first use and grown on
/// demand: bounds, block counts and offsets, the records of the kept, sent and received
/// particles, and a pinned host buffer that stages the sent and received records.
struct SlabBufs {
    bounds: CudaSlice<f64>,
    counts: CudaSlice<u32>,
    offsets: CudaSlice<u32>,
    /// kept, left, right totals; then the two maxima of `own_maxima`
    small: CudaSlice<u32>,
    keep: CudaSlice<u32>,
    send: CudaSlice<u32>,
    recv: CudaSlice<u32>,
    pinned: cudarc::driver::PinnedHostSlice<u32>,
}

/// A 1D launch of `grid` blocks (at least one) of `block` threads.
fn launch_cfg(grid: u32, block: u32, smem: u32) -> LaunchConfig {
    LaunchConfig { grid_dim: (grid.max(1), 1, 1), block_dim: (block, 1, 1), shared_mem_bytes: smem }
}

/// Threads per block of the slab kernels (fixed launch shape).
const SLAB_BLOCK: u32 = 256;

/// One `slab_unpack` launch (kernels/exchange.cu): `count` records of `rl` words at the device
/// address `records` into the particle slots from `offset` on, halo copies marked when `halo`
/// is 1; `fields` as `Cuda::slab_fields`.
struct SlabUnpack {
    records: u64,
    count: u32,
    offset: u32,
    halo: u32,
    rl: u32,
}

impl SlabUnpack {
    fn launch(&self, s: &CudaStream, f: &CudaFunction, fields: &[u64; 17]) -> Result<()> {
        let mut l = s.launch_builder(f);
        l.arg(&self.records).arg(&self.count).arg(&self.offset).arg(&self.halo).arg(&self.rl);
        for x in fields {
            l.arg(x);
        }
        // SAFETY: the caller's: `count` records at `records`, and offset + count within the
        // particle buffers the fields point to; the signature matches SLAB_UNPACK_ARGS.
        unsafe { l.launch(launch_cfg(self.count.div_ceil(SLAB_BLOCK), SLAB_BLOCK, 0)) }
            .map_err(|e| drv(e, "slab_unpack"))?;
        Ok(())
    }
}

// SAFETY: #[repr(C)] of 8- and 4-byte scalars mirrored by `struct SlabCut` in kernels/exchange.cu
// (tests/params_layout.rs checks the size).
unsafe impl DeviceRepr for SlabCut {}

/// `buf` holding at least `len` elements (reallocated, contents lost, when it does not).
fn ensure_len<T: DeviceRepr + cudarc::driver::ValidAsZeroBits>(
    stream: &Arc<CudaStream>,
    buf: &mut CudaSlice<T>,
    len: usize,
    what: &str,
) -> Result<()> {
    if buf.len() < len {
        *buf = stream.alloc_zeros::<T>(len + len / 4).map_err(|e| drv(e, &format!("allocating {what}")))?;
    }
    Ok(())
}

impl Cuda {
    /// The pointer arguments of the slab kernels: positions, velocities, accelerations, ids,
    /// phases, shifts and position remainders of the current order (null where the scene has
    /// none).
    fn slab_fields(&self) -> [u64; 17] {
        let (pr, par) = (&self.ptrs, self.parity);
        let mut f = [0u64; 17];
        f[0..3].copy_from_slice(&pr.pos[par]);
        f[3..6].copy_from_slice(&pr.vel[0]);
        f[6..9].copy_from_slice(&pr.acc);
        f[11..14].copy_from_slice(&pr.shift);
        f[14..17].copy_from_slice(&pr.carry[par]);
        f[9] = pr.id[par];
        f[10] = pr.phase[par];
        f
    }

    fn slab_bufs(&mut self, nbounds: usize, nblocks: usize) -> Result<&mut SlabBufs> {
        if self.slab.is_none() {
            let au = |len: usize, what: &str| self.stream.alloc_zeros::<u32>(len).map_err(|e| drv(e, what));
            // SAFETY: the pinned buffer is written before it is read.
            let pinned = unsafe { self.ctx.alloc_pinned_with_flags::<u32>(1 << 16, 0) }
                .map_err(|e| drv(e, "allocating pinned host memory"))?;
            self.slab = Some(SlabBufs {
                bounds: self.stream.alloc_zeros::<f64>(nbounds).map_err(|e| drv(e, "allocating slab bounds"))?,
                counts: au(3 * nblocks, "allocating slab counts")?,
                offsets: au(3 * nblocks, "allocating slab offsets")?,
                small: au(5, "allocating slab totals")?,
                keep: au(1, "allocating slab records")?,
                send: au(1, "allocating slab records")?,
                recv: au(1, "allocating slab records")?,
                pinned,
            });
        }
        let s = self.stream.clone();
        let b = self.slab.as_mut().expect("allocated above");
        ensure_len(&s, &mut b.bounds, nbounds, "slab bounds")?;
        ensure_len(&s, &mut b.counts, 3 * nblocks, "slab counts")?;
        ensure_len(&s, &mut b.offsets, 3 * nblocks, "slab offsets")?;
        Ok(b)
    }
}

/// A pinned host buffer of at least `len` words (reallocated when it is smaller).
fn ensure_pinned(ctx: &Arc<CudaContext>, p: &mut cudarc::driver::PinnedHostSlice<u32>, len: usize) -> Result<()> {
    if p.len() < len {
        // SAFETY: the pinned buffer is written before it is read.
        *p = unsafe { ctx.alloc_pinned_with_flags::<u32>(len + len / 4, 0) }
            .map_err(|e| drv(e, "allocating pinned host memory"))?;
    }
    Ok(())
}

impl Backend for Cuda {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            kind: "cuda".into(),
            device: self.device.clone(),
            block_size: Some(self.block),
            kernels: Some(if self.bufs.dsig.is_some() {
                format!("{}; continuity density, {}", self.origin, self.forces_kernel)
            } else {
                format!("{}; {}, {}", self.origin, self.density_kernel, self.forces_kernel)
            }),
        }
    }
    fn time(&self) -> f64 {
        self.host.t
    }
    fn steps(&self) -> u64 {
        self.host.steps
    }
    fn advance(&mut self, t_target: f64, max_steps: u64) -> Result<u64> {
        let t0 = Instant::now();
        let start_steps = self.host.steps;
        let mut l = self.stream.launch_builder(self.f("set_target"));
        let dt_fixed = self.limits.dt_fixed;
        l.arg(&self.ptrs.state).arg(&t_target).arg(&dt_fixed);
        // SAFETY: one thread on the step state.
        unsafe { l.launch(self.cfg(1, 32, 0)) }.map_err(|e| drv(e, "set_target"))?;
        loop {
            let st = self.read_state()?;
            let taken = st.steps - start_steps;
            if st.dt == 0.0 || taken >= max_steps {
                break;
            }
            if !(st.dt_raw > 0.0 && st.dt_raw.is_finite()) {
                return Err(crate::solver::watchdog::RunFailure {
                    mode: crate::solver::watchdog::Mode::NonFinite,
                    step: st.steps,
                    t: st.t,
                    message: format!(
                        "the adaptive time step became {:e} at t = {:.6} s (step {}): the flow has blown up",
                        st.dt_raw, st.t, st.steps
                    ),
                }
                .into());
            }
            // a remainder within LAND_TOL of a whole number of steps is landed by stretching
            // the last one (clip_dt), so it needs no further (zero-length, full-cost) step
            let est = ((t_target - st.t) / st.dt_raw - super::LAND_TOL).ceil().max(1.0);
            let est = if est.is_finite() { est as u64 } else { u64::MAX };
            let chunk = est.min(max_steps - taken).min(4096);
            self.run_steps(chunk)?;
        }
        self.stream.synchronize().map_err(|e| drv(e, "synchronising"))?;
        let taken = self.host.steps - start_steps;
        self.counters.steps += taken;
        self.counters.total += t0.elapsed();
        Ok(taken)
    }
    fn snapshot(&mut self) -> Result<Snapshot> {
        let st = self.read_state()?;
        let phase = self.phases()?;
        let sigma = self.field(&self.bufs.sigma, "downloading density")?;
        // the continuity density's pres is the predictor's (p of sigma*): report p of sigma
        let p = match &self.bufs.dsig {
            None => self.field(&self.bufs.pres, "downloading pressure")?,
            Some(_) => super::pressures(&self.p, &sigma),
        };
        Ok(Snapshot {
            dim: self.dim,
            time: st.t,
            step: st.steps,
            id: self.ids()?,
            pos: self.interleave(&self.bufs.pos[self.parity])?,
            vel: self.interleave(&self.bufs.vel[0])?,
            rho: sigma.iter().enumerate().map(|(i, s)| s * self.p.mass[Params::phase_of(&phase, i)]).collect(),
            p,
            phase: if phase.is_empty() { vec![0; self.n as usize] } else { phase },
        })
    }
    /// The watchdog's reductions on the device (kernels/diag.cu): the 88-byte DiagOut and the
    /// 72-byte step state cross the bus, not the fields.
    fn diagnostics(&mut self) -> Result<Diagnostics> {
        let st = self.read_state()?;
        let init = DiagOut { nb_min: u64::MAX, ..Default::default() };
        self.stream.memcpy_htod(&[init], &mut self.bufs.diag).map_err(|e| drv(e, "resetting diagnostics"))?;
        let pr = self.ptrs;
        let par = self.parity;
        let diag = ptr(&self.bufs.diag, &self.stream);
        let s = &self.stream;
        let mut l = s.launch_builder(self.f(&fname("diagnose", self.dim)));
        l.arg(&self.p);
        for k in 0..3 {
            l.arg(&pr.pos[par][k]);
        }
        for k in 0..3 {
            l.arg(&pr.vel[0][k]);
        }
        l.arg(&pr.cell_start).arg(&pr.sigma).arg(&pr.phase[par]).arg(&diag);
        // SAFETY: n-element fields of the current order (phase null in single-phase scenes),
        // the cell table of these positions, one DiagOut; matches DIAG_ARGS in kernels/diag.cu.
        unsafe { l.launch(self.cfg(self.n.div_ceil(self.block), self.block, 0)) }.map_err(|e| drv(e, "diagnose"))?;
        let mut l = s.launch_builder(self.f("diagnose_finish"));
        l.arg(&self.p);
        for k in 0..3 {
            l.arg(&pr.pos[par][k]);
        }
        l.arg(&pr.id[par]).arg(&diag);
        // SAFETY: one thread reading two particles named by the reduction (indices < n).
        unsafe { l.launch(self.cfg(1, 32, 0)) }.map_err(|e| drv(e, "diagnose_finish"))?;
        let r = self.download(&self.bufs.diag, "reading diagnostics")?[0];
        let idx_val = |w: u64| f32::from_bits((w >> 32) as u32) as f64;
        let nb = |w: u64, id: u32, pos: [f32; 3]| {
            if self.grid_valid {
                NeighbourExtreme { count: (w >> 32) as u32, id, pos }
            } else {
                NeighbourExtreme::default()
            }
        };
        Ok(Diagnostics {
            t: st.t,
            dt: if st.steps == 0 { st.dt_raw } else { st.dt_last },
            step: st.steps,
            kinetic_energy: r.kinetic_energy,
            max_speed: idx_val(r.worst_u2).sqrt(),
            max_density_dev: idx_val(r.worst_dev),
            max_compression: f32::from_bits(r.max_compression) as f64,
            mean_density_dev: r.dev_sum / (self.n.max(1) as f64),
            particles: self.n as u64,
            wall_crossings: st.crossings as u64,
            non_finite: r.non_finite as u64,
            neighbours_min: nb(r.nb_min, r.id_min, r.pos_min),
            neighbours_max: nb(r.nb_max, r.id_max, r.pos_max),
            wall_s: 0.0,
        })
    }
    fn counters(&self) -> Counters {
        self.counters
    }
    fn checkpoint(&mut self) -> Result<super::Checkpoint> {
        let st = self.read_state()?;
        let shift = match &self.bufs.shift {
            Some(b) => self.interleave(b)?,
            None => Vec::new(),
        };
        Ok(super::Checkpoint {
            dim: self.dim,
            t: st.t,
            step: st.steps,
            dt_next: st.dt_raw,
            dt_last: st.dt_last,
            crossings: st.crossings as u64,
            id: self.ids()?,
            pos: self.interleave(&self.bufs.pos[self.parity])?,
            vel: self.interleave(&self.bufs.vel[0])?,
            acc: self.interleave(&self.bufs.acc)?,
            phase: self.phases()?,
            shift,
            sigma: match &self.bufs.dsig {
                Some(_) => self.field(&self.bufs.sigma, "downloading density")?,
                None => Vec::new(),
            },
            dsig: match &self.bufs.dsig {
                Some(b) => self.field(b, "downloading density rates")?,
                None => Vec::new(),
            },
            carry: match &self.bufs.carry {
                Some(b) => self.interleave(&b[self.parity])?,
                None => Vec::new(),
            },
        })
    }
    fn restore(&mut self, c: &super::Checkpoint) -> Result<()> {
        let d = self.dim;
        let n = self.n as usize;
        c.check(n, d, self.bufs.phase.is_some(), self.bufs.shift.is_some(), self.bufs.dsig.is_some())?;
        // in cell order, with its cell offsets (the identity on a checkpoint of a backend, which
        // holds the order of its last sort)
        let (c, start) = c.in_cell_order(&self.p);
        let c = c.as_ref();
        let comp = |v: &[f32], k: usize| -> Vec<f32> { (0..n).map(|i| v[i * d + k]).collect() };
        let par = self.parity;
        for k in 0..d {
            let s = &self.stream;
            s.memcpy_htod(&comp(&c.pos, k), &mut self.bufs.pos[par][k]).map_err(|e| drv(e, "restoring positions"))?;
            s.memcpy_htod(&comp(&c.vel, k), &mut self.bufs.vel[0][k]).map_err(|e| drv(e, "restoring velocities"))?;
            s.memcpy_htod(&comp(&c.acc, k), &mut self.bufs.acc[k]).map_err(|e| drv(e, "restoring accelerations"))?;
            if let Some(b) = self.bufs.shift.as_mut() {
                s.memcpy_htod(&comp(&c.shift, k), &mut b[k]).map_err(|e| drv(e, "restoring shifts"))?;
            }
            if let Some(b) = self.bufs.carry.as_mut() {
                // an older checkpoint without them: zero remainders
                let r = if c.carry.is_empty() { vec![0.0; n] } else { comp(&c.carry, k) };
                s.memcpy_htod(&r, &mut b[par][k]).map_err(|e| drv(e, "restoring position remainders"))?;
            }
            s.synchronize().map_err(|e| drv(e, "restoring"))?;
        }
        self.stream.memcpy_htod(&c.id, &mut self.bufs.id[par]).map_err(|e| drv(e, "restoring ids"))?;
        if let Some(b) = self.bufs.phase.as_mut() {
            self.stream.memcpy_htod(&c.phase, &mut b[par]).map_err(|e| drv(e, "restoring phases"))?;
        }
        if let Some(b) = self.bufs.dsig.as_mut() {
            let s = &self.stream;
            s.memcpy_htod(&c.sigma, &mut self.bufs.sigma).map_err(|e| drv(e, "restoring densities"))?;
            s.memcpy_htod(&c.dsig, b).map_err(|e| drv(e, "restoring density rates"))?;
        }
        // the grid and, with the summation density (not state, so not in the checkpoint), the
        // density of the restored positions: diagnostics() and snapshot() before the first step
        // then report this state's neighbour counts and density, not none and the initial
        // lattice's; the next step recomputes both
        self.stream.memcpy_htod(&start, &mut self.bufs.cell_start).map_err(|e| drv(e, "restoring cell offsets"))?;
        if self.bufs.dsig.is_none() && self.n > 0 {
            // a state of no steps and dt = 0 (the initial evaluation's): the kernel leaves at
            // once in a zero-length step of a run under way; the restored state follows
            let init = StepState::default();
            self.stream.memcpy_htod(&[init], &mut self.bufs.state).map_err(|e| drv(e, "restoring step state"))?;
            self.enqueue_density(par, self.ptrs.sigma)?;
        }
        let st = StepState {
            t: c.t,
            t_target: c.t,
            dt: 0.0,
            dt_raw: c.dt_next,
            dt_last: c.dt_last,
            steps: c.step,
            crossings: c.crossings as u32,
            ..Default::default()
        };
        self.stream.memcpy_htod(&[st], &mut self.bufs.state).map_err(|e| drv(e, "restoring step state"))?;
        self.host = st;
        self.stream.synchronize().map_err(|e| drv(e, "restoring"))?;
        self.grid_valid = true;
        Ok(())
    }
    fn memory_bytes(&self) -> u64 {
        self.memory
    }
    fn allocated_bytes(&self) -> u64 {
        device_bytes(&self.p, self.cap, self.dim).0
    }
    /// A new particle set in place (MPI ranks: own + halo particles each step): the buffers
    /// are reused while the set fits and grown by a quarter beyond it; the step graphs, which
    /// bake in the count and the buffers, are dropped.
    /// On the device: classify, count, scan and pack (kernels/exchange.cu); only the records of
    /// the particles that go cross the bus, staged through pinned host memory.
    fn slab_split(&mut self, cut: &SlabCut, bounds: &[f64]) -> Result<SlabOut> {
        let (n, d) = (self.n, self.dim);
        slab::check_cut(cut, bounds, d)?;
        slab::check_density(&self.p)?;
        // the raw copies below do not make the context current themselves
        self.ctx.bind_to_thread().map_err(|e| drv(e, "binding the context"))?;
        let rl = slab::record_len(d, self.bufs.shift.is_some(), self.bufs.carry.is_some());
        let nb = n.div_ceil(SLAB_BLOCK).max(1);
        let fields = self.slab_fields();
        let (xa, id) = (fields[cut.axis as usize], fields[9]);
        let fc = self.f("slab_count").clone();
        let fs = self.f("slab_scan").clone();
        let fp = self.f(&fname("slab_pack", d)).clone();
        let fu = self.f(&fname("slab_unpack", d)).clone();
        let (s, ctx) = (self.stream.clone(), self.ctx.clone());
        let b = self.slab_bufs(bounds.len(), nb as usize)?;
        s.memcpy_htod(bounds, &mut b.bounds.slice_mut(0..bounds.len())).map_err(|e| drv(e, "uploading slab bounds"))?;
        let (pb, pc, po, ps) = (ptr(&b.bounds, &s), ptr(&b.counts, &s), ptr(&b.offsets, &s), ptr(&b.small, &s));
        let mut l = s.launch_builder(&fc);
        l.arg(cut).arg(&pb).arg(&xa).arg(&id).arg(&n).arg(&pc);
        // SAFETY: n particles of the current order; counts hold 3 * nb words.
        unsafe { l.launch(launch_cfg(nb, SLAB_BLOCK, 0)) }.map_err(|e| drv(e, "slab_count"))?;
        let mut l = s.launch_builder(&fs);
        l.arg(&pc).arg(&nb).arg(&po).arg(&ps);
        // SAFETY: one block scans the 3 * nb counts.
        unsafe { l.launch(launch_cfg(1, SCAN_THREADS, 0)) }.map_err(|e| drv(e, "slab_scan"))?;
        let mut tot = [0u32; 3];
        s.memcpy_dtoh(&b.small.slice(0..3), &mut tot).map_err(|e| drv(e, "reading slab totals"))?;
        s.synchronize().map_err(|e| drv(e, "reading slab totals"))?;
        let (kept, nl, nr) = (tot[0] as usize, tot[1] as usize, tot[2] as usize);
        let migrate = cut.mode == SlabMode::Migrate as u32;
        let rewrite = migrate && kept != n as usize;
        if rewrite {
            ensure_len(&s, &mut b.keep, kept * rl, "slab records")?;
        }
        let words = (nl + nr) * rl;
        ensure_len(&s, &mut b.send, words.max(1), "slab records")?;
        ensure_pinned(&ctx, &mut b.pinned, words)?;
        let keep = if rewrite { ptr(&b.keep, &s) } else { 0u64 };
        let left = ptr(&b.send, &s);
        let right = left + (4 * nl * rl) as u64;
        let rl32 = rl as u32;
        let mut l = s.launch_builder(&fp);
        l.arg(cut).arg(&pb).arg(&n).arg(&po);
        for f in &fields {
            l.arg(f);
        }
        l.arg(&keep).arg(&left).arg(&right).arg(&rl32);
        // SAFETY: the record buffers hold the scanned totals; fields of n particles.
        unsafe { l.launch(launch_cfg(nb, SLAB_BLOCK, 0)) }.map_err(|e| drv(e, "slab_pack"))?;
        if rewrite && kept > 0 {
            // kept <= n records into the first kept slots of the particle arrays
            SlabUnpack { records: keep, count: kept as u32, offset: 0, halo: 0, rl: rl32 }.launch(&s, &fu, &fields)?;
        }
        let mut out = SlabOut { kept: if migrate { kept } else { n as usize }, ..Default::default() };
        if words > 0 {
            let host = b.pinned.as_mut_slice().map_err(|e| drv(e, "staging slab records"))?;
            // SAFETY: `words` words of the send buffer into the pinned buffer (at least as long).
            unsafe { cudarc::driver::result::memcpy_dtoh_async(&mut host[..words], left, s.cu_stream()) }
                .map_err(|e| drv(e, "downloading slab records"))?;
            s.synchronize().map_err(|e| drv(e, "downloading slab records"))?;
            out.left = host[..nl * rl].to_vec();
            out.right = host[nl * rl..words].to_vec();
        } else {
            s.synchronize().map_err(|e| drv(e, "splitting the slab"))?;
        }
        if migrate && kept as u32 != self.n {
            self.graphs.clear();
            self.grid_valid = false;
            self.n = kept as u32;
            self.p.n = kept as u32;
        }
        Ok(out)
    }
    fn slab_append(&mut self, records: &[u32], halo: bool) -> Result<()> {
        let d = self.dim;
        let rl = slab::record_len(d, self.bufs.shift.is_some(), self.bufs.carry.is_some());
        let count = slab::record_count(records, rl)?;
        if count == 0 {
            return Ok(());
        }
        if self.n as usize + count > self.cap {
            let with = slab::Carried::of(&self.p);
            return slab::append_via_checkpoint(self, records, halo, with);
            // grows the buffers
        }
        self.ctx.bind_to_thread().map_err(|e| drv(e, "binding the context"))?;
        let fields = self.slab_fields();
        let fu = self.f(&fname("slab_unpack", d)).clone();
        let (s, ctx) = (self.stream.clone(), self.ctx.clone());
        let offset = self.n;
        let b = self.slab_bufs(2, 1)?;
        ensure_len(&s, &mut b.recv, records.len(), "slab records")?;
        ensure_pinned(&ctx, &mut b.pinned, records.len())?;
        let host = b.pinned.as_mut_slice().map_err(|e| drv(e, "staging slab records"))?;
        host[..records.len()].copy_from_slice(records);
        let recv = ptr(&b.recv, &s);
        // SAFETY: the pinned buffer stays untouched until the synchronize below.
        unsafe { cudarc::driver::result::memcpy_htod_async(recv, &host[..records.len()], s.cu_stream()) }
            .map_err(|e| drv(e, "uploading slab records"))?;
        let count32 = count as u32;
        // n + count <= cap slots
        SlabUnpack { records: recv, count: count32, offset, halo: halo as u32, rl: rl as u32 }
            .launch(&s, &fu, &fields)?;
        s.synchronize().map_err(|e| drv(e, "appending slab records"))?;
        self.graphs.clear();
        self.grid_valid = false;
        self.n += count32;
        self.p.n = self.n;
        Ok(())
    }
    fn slab_state(&mut self) -> Result<SlabState> {
        let (n, d) = (self.n, self.dim);
        let fields = self.slab_fields();
        let fm = self.f(&fname("own_maxima", d)).clone();
        let s = self.stream.clone();
        let b = self.slab_bufs(2, 1)?;
        s.memcpy_htod(&[0u32; 2], &mut b.small.slice_mut(3..5)).map_err(|e| drv(e, "clearing maxima"))?;
        let out = ptr(&b.small, &s) + 12;
        let mut l = s.launch_builder(&fm);
        l.arg(&n);
        for f in &fields {
            l.arg(f);
        }
        l.arg(&out);
        // SAFETY: n particles; two words at out.
        unsafe { l.launch(launch_cfg(n.div_ceil(SLAB_BLOCK), SLAB_BLOCK, 0)) }.map_err(|e| drv(e, "own_maxima"))?;
        let mut m = [0u32; 2];
        s.memcpy_dtoh(&b.small.slice(3..5), &mut m).map_err(|e| drv(e, "reading maxima"))?;
        let st = self.read_state()?;
        Ok(SlabState {
            u2max: f32::from_bits(m[0]),
            a2max: f32::from_bits(m[1]),
            t: st.t,
            step: st.steps,
            dt_last: st.dt_last,
            crossings: st.crossings as u64,
        })
    }
    fn set_next_dt(&mut self, dt: f64) -> Result<()> {
        let mut st = self.read_state()?;
        st.dt_raw = dt;
        self.stream.memcpy_htod(&[st], &mut self.bufs.state).map_err(|e| drv(e, "setting the step"))?;
        self.stream.synchronize().map_err(|e| drv(e, "setting the step"))?;
        self.host = st;
        Ok(())
    }
    fn reload(&mut self, c: &super::Checkpoint) -> Result<()> {
        let n = c.id.len();
        if n == 0 {
            bail!("a CUDA backend cannot hold zero particles");
        }
        if n > self.cap {
            let cap = n + n / 4;
            let (free, _) = self.ctx.mem_get_info().map_err(|e| drv(e, "reading free memory"))?;
            let (_, per_particle) = device_bytes(&self.p, cap, self.dim);
            self.graphs.clear();
            self.stream.synchronize().map_err(|e| drv(e, "synchronising"))?;
            // the old buffers go first, so that the new ones can use their memory
            let old = std::mem::replace(&mut self.bufs, alloc_buffers(&self.stream, &self.p, 1, self.dim, free, 1)?);
            drop(old);
            let (free, _) = self.ctx.mem_get_info().map_err(|e| drv(e, "reading free memory"))?;
            self.bufs = alloc_buffers(&self.stream, &self.p, cap, self.dim, free, per_particle as usize)?;
            self.ptrs = ptrs_of(&self.bufs, &self.stream, self.dim);
            self.cap = cap;
        }
        if n as u32 != self.n {
            self.graphs.clear();
            self.n = n as u32;
            self.p.n = n as u32;
        }
        self.restore(c)
    }
}

impl Drop for Cuda {
    fn drop(&mut self) {
        self.graphs.clear();
        let _ = self.stream.synchronize();
        let _ = &self.ctx;
    }
}

/// The kernel names of a module: each line `extern "C" __global__ void [__attr__(...)] name(`.
pub fn entry_points(src: &str) -> Vec<String> {
    src.lines()
        .filter_map(|l| l.strip_prefix("extern \"C\" __global__ void "))
        .map(|rest| {
            // skip attributes such as __maxnreg__(64) or __launch_bounds__(256)
            let mut r = rest.trim_start();
            while r.starts_with("__") && r.find('(').is_some_and(|p| r[..p].ends_with("__")) {
                r = r.find(')').map_or("", |p| r[p + 1..].trim_start());
            }
            // the name is the last word before the parameter list (a macro attribute may precede it)
            r.split('(').next().unwrap_or("").split_whitespace().last().unwrap_or("").to_string()
        })
        .collect()
}

/// Compile every kernel module with NVRTC for `arch` (e.g. "compute_80") without a GPU; returns
/// (module, PTX length) per module. Used by the CI test that proves every .cu file compiles.
pub fn compile_all_nvrtc(arch: &'static str) -> Result<Vec<(String, usize)>> {
    let mut out = Vec::new();
    for (name, src, _) in MODULES {
        // SAFETY: only probes whether the shared library can be opened.
        if !unsafe { cudarc::nvrtc::sys::is_culib_present() } {
            bail!("libnvrtc not found: pip install nvidia-cuda-nvrtc-cu12 and add its lib folder to LD_LIBRARY_PATH");
        }
        let opts = cudarc::nvrtc::CompileOptions {
            arch: Some(arch),
            options: vec!["--std=c++17".into()],
            ..Default::default()
        };
        let ptx = cudarc::nvrtc::compile_ptx_with_opts(nvrtc_source(src), opts)
            .with_context(|| format!("kernels/{name}.cu for {arch}"))?;
        let text = ptx.to_src();
        // every entry point the loader will ask for is in the PTX under that name
        for e in entry_points(src) {
            if !text.contains(&format!(".entry {e}(")) {
                bail!("kernels/{name}.cu: the loader looks for the kernel `{e}`, which the PTX for {arch} does not define");
            }
        }
        out.push((name.to_string(), text.len()));
    }
    Ok(out)
}

#[cfg(test)]
mod tpp_tests {
    #[test]
    fn threads_per_particle_rule() {
        // 132 SMs (H100 SXM): the sizes measured in docs/performance.md
        let t = |n| super::threads_per_particle(n, 132);
        assert_eq!([t(4096), t(16384), t(65536), t(262144), t(1048576), t(4194304)], [32, 8, 2, 2, 1, 1]);
        assert_eq!(t(270_336), 2); // 2 x 132 x 1024: the last N with two
        assert_eq!(t(270_337), 1);
        assert_eq!(t(0), 32);
    }
}
