// Shared device maths and data layouts of sphgpu. Mirrors src/params.rs (Params) and
// src/backend/cuda.rs (StepState); tests/params_layout.rs keeps the sizes in step.
#pragma once

#define MAX_PHASES 4
#define SPH_FULL_MASK 0xffffffffu

// Params::st_curvature flags (src/params.rs Params::CURV_*; tests/params_layout.rs checks them)
#define CURV_INTERFACE 1u  // curvature carried to the interface (kernel shares, depth table)
#define CURV_MEAN 2u       // curvature replaced by its kernel mean (raw curvatures in cfrac)
#define CURV_TANGENT 4u    // divergence normalised by the moment across the normal

struct Params {
    unsigned dim, n, ncell[3], ncell_total, walls, nphase;
    float h, support;
    unsigned periodic;  // bit k: axis k is periodic
    float w_norm, gfac, eta2, p_background, gamma;
    float box_lo[3], box_hi[3], inv_cell[3], gravity[3];
    float wall_vel[6][3];
    float mass[MAX_PHASES], rho0[MAX_PHASES], mu[MAX_PHASES], eos_b[MAX_PHASES];
    float st_coef, st_eps;
    float shift_a;  // particle shifting coefficient (0 = off)
    unsigned clamp_negative;  // 1: p = max(p, 0) after the EOS (free surfaces)
    unsigned visc_form;  // 0: Laplacian (Morris / Hu & Adams); 1: Monaghan-Cleary-Gingold, (d + 2)
    unsigned cell_div;   // grid cells per support radius m (rows visited: 2m + 1 per axis)
    float cell_size[3];  // 1 / inv_cell (m)
    unsigned cell_div_x; // grid cells per support radius along x, m s (particles.x_split = s)
    float clip_pad_x;    // padding of a row's x clipping (m)
    unsigned st_curvature;  // surface tension: curvature flags, 1 carried to the interface, 2 kernel mean, 4 tangential normalisation (Params::CURV_*)
    unsigned density_form;     // 0: summation; 1: continuity (sigma evolved by its rate)
    unsigned density_resum;    // continuity: summation on steps (number from 1) divisible by this; 0 never
    float shift_pt;            // transport-velocity background pressure (Pa): shift form of Adami 2013; 0 = Skillen's
    unsigned pos_carry;        // 1: compensated drift (the float32 rounding remainder of each position is kept)
};


// Time-stepping state kept on the device so that a step needs no host round trip.
struct StepState {
    double t;          // simulated time (s)
    double t_target;   // next output time (s): the last step is shortened to land on it
    double dt;         // step to take next (clipped to t_target; 0 = target reached)
    double dt_raw;     // unclipped adaptive (or fixed) step
    double dt_last;    // last step taken
    unsigned long long steps;
    unsigned umax2;    // max |v|^2 of the step, as float bits (non-negative floats order as ints)
    unsigned amax2;    // max |a|^2
    unsigned crossings;
    unsigned tiles_done;   // last-block counters of the fused reductions (reset by the last block)
    unsigned blocks_done;
    // continuity density: (steps + 1) mod 2^32 of the step whose density pass re-summed, set by
    // that pass and read by the force pass, so the two agree whether or not the density kernel
    // was launched that step (a step graph leaves it out of the steps that do not re-sum)
    unsigned resum_mark;
};

// Knuth's two-sum: s = fl(a + b) and the exact error e, a + b = s + e (the intrinsics keep the
// compiler from contracting or reordering it; src/backend/mod.rs's two_sum is the same sequence).
__device__ __forceinline__ void two_sum(float a, float b, float& s, float& e) {
    s = __fadd_rn(a, b);
    float bb = __fsub_rn(s, a);
    e = __fadd_rn(__fsub_rn(a, __fsub_rn(s, bb)), __fsub_rn(b, bb));
}

// The initial evaluation (t = 0, before the first step): dt = 0 and no step counted yet.
__device__ __forceinline__ bool initial_step(const StepState* st) { return st->steps == 0ull && st->dt == 0.0; }

// A zero-length step (a graph's steps left after the output time is reached): nothing moves and
// the kernels write no state.
__device__ __forceinline__ bool zero_step(const StepState* st) { return st->dt == 0.0 && st->steps > 0ull; }

// Continuity density: is the step being taken (st->steps + 1, counted from 1) a re-summation?
__device__ __forceinline__ bool resum_step(const Params& P, unsigned long long steps) {
    return P.density_resum != 0u && (steps + 1ull) % P.density_resum == 0ull;
}

// Continuity density: did this step's density pass re-sum (it ran, and it was due)?
__device__ __forceinline__ bool resummed(const StepState* st) {
    return st->resum_mark == (unsigned)(st->steps + 1ull);
}

// The watchdog's reductions (kernels/diag.cu); mirrors DiagOut in src/backend/cuda.rs.
struct DiagOut {
    double kinetic_energy;          // sum 1/2 m |v|^2
    double dev_sum;                 // sum |rho/rho0 - 1|
    unsigned long long worst_dev;   // (float bits of |rho/rho0 - 1|) << 32 | index (NaN sorts last)
    unsigned long long worst_u2;    // (float bits of |v|^2) << 32 | index
    unsigned long long nb_min;      // neighbour count << 32 | index (atomicMin; host sets ~0)
    unsigned long long nb_max;      // neighbour count << 32 | index (atomicMax)
    unsigned non_finite;            // particles with a non-finite position, velocity or density
    unsigned max_compression;       // float bits of max(rho/rho0 - 1, 0) (atomicMax on the bits)
    // filled by diagnose_finish: id and position of the particles with fewest / most neighbours
    unsigned id_min, id_max;
    float pos_min[3], pos_max[3];
};

struct StepLimits {
    double dt_fixed, cfl, visc, force, c0, nu_max, h, dt_surface;
};

// Wendland C2, support 2h: W = a (1 - q/2)^4 (2q + 1).
__device__ __forceinline__ float kernel_w(float r2, float inv_h, float a) {
    float q = sqrtf(r2) * inv_h;
    if (q >= 2.0f) return 0.0f;
    float t = 1.0f - 0.5f * q;
    float t2 = t * t;
    return a * t2 * t2 * (2.0f * q + 1.0f);
}

// grad_i W_ij = F r_ij, F = gfac (1 - q/2)^3.
// Entries of the distance-from-interface table (physics::kernel::DEPTH_TABLE_LEN).
#define DEPTH_TABLE_LEN 257u

// Distance (units of h) from a flat interface for the other phase's kernel share f, read from
// the table with linear interpolation (physics::kernel::depth_of, the same float arithmetic).
__device__ __forceinline__ float depth_of(const float* __restrict__ table, float f) {
    const float last = (float)(DEPTH_TABLE_LEN - 1u);
    float u = fminf(fminf(fmaxf(f, 0.0f), 0.5f) * 2.0f * last, last);
    unsigned k0 = min((unsigned)u, DEPTH_TABLE_LEN - 2u);
    float t = u - (float)k0;
    return table[k0] + t * (table[k0 + 1] - table[k0]);
}

__device__ __forceinline__ float kernel_f(float r2, float inv_h, float gfac) {
    float q = sqrtf(r2) * inv_h;
    if (q >= 2.0f) return 0.0f;
    float t = 1.0f - 0.5f * q;
    return gfac * t * t * t;
}

// Tait: p = B ((rho/rho0)^gamma - 1) + p_b.
__device__ __forceinline__ float tait(float rho, float rho0, float b, float gamma, float pb) {
    float r = rho / rho0;
    float pw;
    if (gamma == 7.0f) { float r2 = r * r; pw = r2 * r2 * r2 * r; }
    else if (gamma == 1.0f) pw = r;
    else pw = powf(r, gamma);
    return b * (pw - 1.0f) + pb;
}

// Pressure of particle i of phase ph at number density s (max(p, 0) with eos.clamp_negative),
// and the force loop's (p / s^2, 1 / s^2); backend::pressure_terms on the host.
__device__ __forceinline__ void write_pressure(const Params& P, unsigned ph, float s, unsigned i,
                                               float* __restrict__ pres, float2* __restrict__ pterm) {
    float p = tait(P.mass[ph] * s, P.rho0[ph], P.eos_b[ph], P.gamma, P.p_background);
    if (P.clamp_negative) p = fmaxf(p, 0.0f);  // free surface: no tension
    float is2 = 1.0f / (s * s);
    pres[i] = p;
    pterm[i] = make_float2(p * is2, is2);
}

// Does the image mask s mirror axis k (through its low or its high wall)?
__device__ __forceinline__ bool mirrors_axis(unsigned s, int k) { return (s & (3u << (2 * k))) != 0u; }


template <int D>
__device__ __forceinline__ void cell_coord(const Params& P, const float* x, int* c) {
#pragma unroll
    for (int k = 0; k < D; ++k) {
        int v = (int)floorf((x[k] - P.box_lo[k]) * P.inv_cell[k]);
        c[k] = min(max(v, 0), (int)P.ncell[k] - 1);
    }
}

template <int D>
__device__ __forceinline__ unsigned cell_hash(const Params& P, const int* c) {
    unsigned h = 0;
#pragma unroll
    for (int k = D - 1; k >= 0; --k) h = h * P.ncell[k] + (unsigned)c[k];
    return h;
}

template <int D>
__device__ __forceinline__ unsigned near_walls(const Params& P, const float* x) {
    unsigned m = 0;
#pragma unroll
    for (int k = 0; k < D; ++k) {
        if (x[k] - P.box_lo[k] < P.support) m |= 1u << (2 * k);
        if (P.box_hi[k] - x[k] < P.support) m |= 1u << (2 * k + 1);
    }
    return m & P.walls;
}

__device__ __forceinline__ bool valid_mirror(unsigned s) { return (s & (s >> 1) & 0x15u) == 0; }

template <int D>
__device__ __forceinline__ void mirror(const Params& P, const float* x, unsigned s, float* y) {
#pragma unroll
    for (int k = 0; k < D; ++k) {
        y[k] = x[k];
        if (s & (1u << (2 * k))) y[k] = 2.0f * P.box_lo[k] - x[k];
        else if (s & (1u << (2 * k + 1))) y[k] = 2.0f * P.box_hi[k] - x[k];
    }
}

// 2 * mean velocity of the walls in mask s, component k (ghost velocity = this - v_j).
__device__ __forceinline__ float twice_wall_vel(const Params& P, unsigned s, int k) {
    float u = 0.0f;
    int cnt = 0;
#pragma unroll
    for (int b = 0; b < 6; ++b)
        if (s & (1u << b)) { u += P.wall_vel[b][k]; ++cnt; }
    return cnt ? u * (2.0f / (float)cnt) : 0.0f;
}

// f for each image of neighbour j (at xj, already shifted across periodic seams) through the
// walls in `near` (every valid subset: faces, edges, corners) that lies within the support.
template <int D, typename F>
__device__ __forceinline__ void visit_images(const Params& P, const float* xi, const float* xj, unsigned near,
                                             float s2, unsigned j, F& f) {
    for (unsigned s = near; s != 0; s = (s - 1) & near) {
        if (!valid_mirror(s)) continue;
        float y[D], ri[D];
        mirror<D>(P, xj, s, y);
        float ri2 = 0.0f;
#pragma unroll
        for (int k = 0; k < D; ++k) {
            ri[k] = xi[k] - y[k];
            ri2 += ri[k] * ri[k];
        }
        if (ri2 < s2) f(j, ri, ri2, s);
    }
}

// Lower bound of the distance along axis k from xk to the particles of row `row` (an unwrapped
// cell index); edge rows of a walled axis reach to infinity outward (particles on a wall are
// clamped into them). Padded by CLIP_PAD cells. Mirrors row_gap in src/backend/cpu.rs.
#define CLIP_PAD 1e-4f
__device__ __forceinline__ float row_gap(const Params& P, unsigned periodic, int k, int row, float xk) {
    float cs = P.cell_size[k];
    bool walled = !(periodic & (1u << k));
    float lo = P.box_lo[k] + (float)row * cs;
    float below = (walled && row <= 0) ? 0.0f : lo - xk;
    float above = (walled && row >= (int)P.ncell[k] - 1) ? 0.0f : xk - (lo + cs);
    return fmaxf(fmaxf(below, above) - CLIP_PAD * cs, 0.0f);
}

// Visit every real neighbour j of x_i and every ghost image of j within the support:
// f(j, r_ij, r2, mask). With m = P.cell_div cells per support the rows c - m ..= c + m of the
// transverse axes are visited (3 in 2D, 9 in 3D for the paper's m = 1); cells along x are
// contiguous in the sorted order, so a row is one CSR index range, clipped along x to the
// half-width the support circle leaves at the row's distance, and a row beyond the support is
// skipped. The padded clipping drops only candidates the distance test would reject, so m = 1
// visits what the unclipped 3^(d-1) rows do, in the same order. Mirrors View::visit in
// src/backend/cpu.rs. `lane` and `tpp`: the candidates of a row are split over a group of tpp
// threads (tpp = 1 for large N; up to 32 for small N, where one thread per particle leaves most
// of the GPU idle). PER = false compiles the seam handling out (for scenes with no periodic
// axis: 12 registers fewer in the force kernels); the host picks it only when P.periodic == 0.
template <int D, bool PER, typename F>
__device__ __forceinline__ void for_each_neighbour(const Params& P, const float* const* x, const unsigned* cell_start,
                                                   const float* xi, unsigned lane, unsigned tpp, F&& f) {
    const unsigned per = PER ? P.periodic : 0u;
    unsigned near = near_walls<D>(P, xi);
    int c[3];
    cell_coord<D>(P, xi, c);
    float s2 = P.support * P.support;
    const int m = (int)P.cell_div, w = 2 * m + 1, mx = (int)P.cell_div_x;
    const int nrow = (D == 2) ? w : w * w;
    const int nx = (int)P.ncell[0];
    const int nseg = (per & 1u) ? 3 : 1;
    const float lx = P.box_hi[0] - P.box_lo[0];
    for (int o = 0; o < nrow; ++o) {
        int nc[3] = {0, c[1] + (o % w) - m, (D == 3) ? c[2] + (o / w) - m : 0};
        float shift[3] = {0.0f, 0.0f, 0.0f};
        bool inside = true;
        float gap2 = 0.0f;
#pragma unroll
        for (int k = 1; k < D; ++k) {
            float g = row_gap(P, per, k, nc[k], xi[k]);
            gap2 += g * g;
            int n = (int)P.ncell[k];
            float l = P.box_hi[k] - P.box_lo[k];
            if (nc[k] < 0) {
                if (per & (1u << k)) { nc[k] += n; shift[k] = -l; } else inside = false;
            } else if (nc[k] >= n) {
                if (per & (1u << k)) { nc[k] -= n; shift[k] = l; } else inside = false;
            }
        }
        if (!inside || gap2 >= s2) continue;
        // on a walled axis clamp x into the box first: a particle past a wall sits in the edge
        // cell (cell_coord clamps it), and its own cell and its neighbours' must stay in the span
        float x0 = (per & 1u) ? xi[0] : fminf(fmaxf(xi[0], P.box_lo[0]), P.box_hi[0]);
        float hw = sqrtf(s2 - gap2) + P.clip_pad_x;
        int xlo = max((int)floorf((x0 - hw - P.box_lo[0]) * P.inv_cell[0]), c[0] - mx);
        int xhi = min((int)floorf((x0 + hw - P.box_lo[0]) * P.inv_cell[0]), c[0] + mx);
        // up to three x segments: the cells inside the box, and across a periodic seam the
        // wrapped cells below 0 and above nx - 1
        for (int sg = 0; sg < nseg; ++sg) {
            int lo = sg == 0 ? max(xlo, 0) : (sg == 1 ? xlo + nx : 0);
            int hi = sg == 0 ? min(xhi, nx - 1) : (sg == 1 ? nx - 1 : xhi - nx);
            if (lo > hi) continue;
            nc[0] = lo;
            shift[0] = sg == 0 ? 0.0f : (sg == 1 ? -lx : lx);
            unsigned h0 = cell_hash<D>(P, nc);
            unsigned h1 = h0 + (unsigned)(hi - lo);
            unsigned jb = cell_start[h0], je = cell_start[h1 + 1];
            for (unsigned j = jb + lane; j < je; j += tpp) {
                float xj[D], r[D];
                float r2 = 0.0f;
#pragma unroll
                for (int k = 0; k < D; ++k) {
                    xj[k] = __ldg(&x[k][j]);
                    if (PER) xj[k] += shift[k];  // (x + 0.0f is not folded: -0.0)
                    r[k] = xi[k] - xj[k];
                    r2 += r[k] * r[k];
                }
                if (r2 < s2) {
                    f(j, r, r2, 0u);
                    if (near) visit_images<D>(P, xi, xj, near, s2, j, f);
                }
            }
        }
    }
}

// ---- counting-sort building blocks ----
#define SCAN_ITEMS 4
#define CELL_TILE (1024 * SCAN_ITEMS)  // cells per block of the large-grid scan

// Exclusive scan of one value per thread over the block (blockDim.x a multiple of 32); the block
// total goes to *total. warp_sums: 32 shared words. Every thread of the block must call it.
__device__ __forceinline__ unsigned block_scan_excl(unsigned v, unsigned* warp_sums, unsigned* total) {
    unsigned lane = threadIdx.x & 31u, warp = threadIdx.x >> 5;
    unsigned nw = (blockDim.x + 31u) >> 5;
    unsigned x = v;
#pragma unroll
    for (unsigned o = 1; o < 32; o <<= 1) {
        unsigned y = __shfl_up_sync(SPH_FULL_MASK, x, o);
        if (lane >= o) x += y;
    }
    if (lane == 31) warp_sums[warp] = x;
    __syncthreads();
    if (warp == 0) {
        unsigned w = lane < nw ? warp_sums[lane] : 0u;
#pragma unroll
        for (unsigned o = 1; o < 32; o <<= 1) {
            unsigned y = __shfl_up_sync(SPH_FULL_MASK, w, o);
            if (lane >= o) w += y;
        }
        warp_sums[lane] = w;  // inclusive prefix over warps
    }
    __syncthreads();
    unsigned base = warp > 0 ? warp_sums[warp - 1] : 0u;
    *total = warp_sums[nw - 1];
    __syncthreads();  // warp_sums may be reused at once
    return base + x - v;
}

// offsets[c] = carry + sum of count[lo..c) for c in [lo, hi), zeroing count; returns the carry
// past hi. Coalesced chunks of SCAN_ITEMS per thread; loads bypass L1 (__ldcg) so that the last
// block of a grid sees the other blocks' atomics.
__device__ __forceinline__ unsigned scan_range(unsigned* count, unsigned lo, unsigned hi, unsigned* offsets,
                                               unsigned carry, unsigned* warp_sums) {
    for (unsigned base = lo; base < hi; base += blockDim.x * SCAN_ITEMS) {
        unsigned c0 = base + threadIdx.x * SCAN_ITEMS;
        unsigned v[SCAN_ITEMS];
        unsigned s = 0;
#pragma unroll
        for (int k = 0; k < SCAN_ITEMS; ++k) {
            v[k] = c0 + k < hi ? __ldcg(&count[c0 + k]) : 0u;
            s += v[k];
        }
        unsigned total;
        unsigned ex = carry + block_scan_excl(s, warp_sums, &total);
#pragma unroll
        for (int k = 0; k < SCAN_ITEMS; ++k) {
            if (c0 + k < hi) {
                offsets[c0 + k] = ex;
                count[c0 + k] = 0u;
            }
            ex += v[k];
        }
        carry += total;
    }
    return carry;
}

// Count key into count[key] and return its slot among the keys counted there: one atomic per run
// of equal keys in the warp (neighbouring particles share cells). Threads with valid == false
// take part in the vote only.
__device__ __forceinline__ unsigned count_key(unsigned key, bool valid, unsigned* count) {
    unsigned active = __ballot_sync(SPH_FULL_MASK, valid);
    unsigned slot = 0;
    if (valid) {
        unsigned lane = threadIdx.x & 31u;
        unsigned peers = __match_any_sync(active, key);
        unsigned leader = __ffs(peers) - 1u;
        unsigned base = 0;
        if (lane == leader) base = atomicAdd(&count[key], (unsigned)__popc(peers));
        base = __shfl_sync(peers, base, leader);
        slot = base + __popc(peers & ((1u << lane) - 1u));
    }
    return slot;
}

// With `fuse_scan` (small grids), the last block of the grid scans the m counts into offsets.
__device__ __forceinline__ void last_block_scan(unsigned* count, unsigned m, unsigned* offsets, unsigned fuse_scan,
                                                unsigned* tiles_done, unsigned* warp_sums) {
    if (!fuse_scan) return;
    __shared__ bool last;
    __threadfence();  // this thread's counts are visible before the block counts itself done
    __syncthreads();
    if (threadIdx.x == 0) last = atomicAdd(tiles_done, 1u) == gridDim.x - 1;
    __syncthreads();
    if (!last) return;
    __threadfence();
    scan_range(count, 0, m, offsets, 0u, warp_sums);
    if (threadIdx.x == 0) *tiles_done = 0u;
}

// ---- time-step control (the CPU backend's rules, on the device) ----

// Shorten the step so that it lands on t_target; 0 once there (later steps are no-ops). A
// remainder within 1e-6 of a step is the sum's rounding (after 12,000 steps of 2.5e-5 to an
// output at 0.3 s, 2.9e-14 s): that step is stretched to land on the target instead of leaving
// a sliver step (backend::LAND_TOL, the CPU backend's rule).
__device__ __forceinline__ void clip_dt(StepState* st, double dt_fixed) {
    double rem = st->t_target - st->t;
    double dt = st->dt_raw;
    double tol = 1e-6 * dt;
    if (rem <= tol) dt = 0.0;
    else if (st->t + dt >= st->t_target - tol) dt = rem;
    else if (dt_fixed == 0.0 && st->t + 1.5 * dt > st->t_target) dt = 0.5 * rem;
    st->dt = dt;
}

// Account the step just taken and compute the next one from the reduced maxima (one thread).
__device__ __forceinline__ void finish_step(StepState* st, const StepLimits& L) {
    if (st->dt > 0.0) {
        st->t += st->dt;
        st->steps += 1;
        st->dt_last = st->dt;
    }
    double dt;
    if (L.dt_fixed > 0.0) {
        dt = L.dt_fixed;
    } else {
        double umax = sqrt((double)__uint_as_float(atomicAdd(&st->umax2, 0u)));
        double amax = sqrt((double)__uint_as_float(atomicAdd(&st->amax2, 0u)));
        dt = L.cfl * L.h / (L.c0 + umax);
        if (L.nu_max > 0.0) dt = fmin(dt, L.visc * L.h * L.h / L.nu_max);
        if (amax > 0.0) dt = fmin(dt, L.force * sqrt(L.h / amax));
        dt = fmin(dt, L.dt_surface);
    }
    st->dt_raw = dt;
    st->umax2 = 0u;
    st->amax2 = 0u;
    clip_dt(st, L.dt_fixed);
}
