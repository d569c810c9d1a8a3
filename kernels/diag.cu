// Watchdog reductions on the device: the host reads one DiagOut (88 bytes) per check instead of
// downloading the fields. Runs on the state after a step: positions in cell order, cell table
// and number density of those positions, velocities after the closing kick.
#include "common.cuh"

__device__ __forceinline__ double warp_sum_d(double v) {
#pragma unroll
    for (int o = 16; o > 0; o >>= 1) v += __shfl_xor_sync(SPH_FULL_MASK, v, o);
    return v;
}

__device__ __forceinline__ unsigned long long warp_max_u64(unsigned long long v) {
#pragma unroll
    for (int o = 16; o > 0; o >>= 1) {
        unsigned long long w = __shfl_xor_sync(SPH_FULL_MASK, v, o);
        v = w > v ? w : v;
    }
    return v;
}

__device__ __forceinline__ unsigned long long warp_min_u64(unsigned long long v) {
#pragma unroll
    for (int o = 16; o > 0; o >>= 1) {
        unsigned long long w = __shfl_xor_sync(SPH_FULL_MASK, v, o);
        v = w < v ? w : v;
    }
    return v;
}

// One thread per particle; warp reductions, then one atomic per warp and field.
template <int D>
__device__ void diagnose(const Params& P, const float* const* x, const float* const* v,
                         const unsigned* __restrict__ cell_start, const float* __restrict__ sigma,
                         const unsigned* __restrict__ phase, DiagOut* out) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    double ke = 0.0, dev_sum = 0.0;
    unsigned long long wdev = 0, wu2 = 0, nmin = ~0ull, nmax = 0;
    unsigned bad = 0;
    float comp = 0.0f;
    if (i < P.n) {
        float xi[D];
        float u2 = 0.0f;
        bool finite = true;
#pragma unroll
        for (int k = 0; k < D; ++k) {
            xi[k] = x[k][i];
            float vk = v[k][i];
            u2 += vk * vk;
            finite = finite && isfinite(xi[k]) && isfinite(vk);
        }
        unsigned ph = phase ? phase[i] : 0u;
        float s = sigma[i];
        finite = finite && isfinite(s);
        float dev = fabsf(P.mass[ph] * s / P.rho0[ph] - 1.0f);
        comp = fmaxf(P.mass[ph] * s / P.rho0[ph] - 1.0f, 0.0f);  // NaN -> 0; non-finite counts above
        if (!finite) {
            dev = __int_as_float(0x7fffffff);  // NaN: the largest bit pattern, so it is the worst
            u2 = dev;
            bad = 1;
        }
        ke = 0.5 * (double)P.mass[ph] * (double)u2;
        dev_sum = (double)dev;
        wdev = ((unsigned long long)__float_as_uint(dev) << 32) | i;
        wu2 = ((unsigned long long)__float_as_uint(u2) << 32) | i;
        unsigned count = 0;
        if (finite) for_each_neighbour<D, true>(P, x, cell_start, xi, 0u, 1u, [&](unsigned, const float*, float, unsigned) { ++count; });
        nmin = ((unsigned long long)count << 32) | i;
        nmax = nmin;
    }
    ke = warp_sum_d(ke);
    dev_sum = warp_sum_d(dev_sum);
    wdev = warp_max_u64(wdev);
    wu2 = warp_max_u64(wu2);
    nmin = warp_min_u64(nmin);
    nmax = warp_max_u64(nmax);
    bad = __popc(__ballot_sync(SPH_FULL_MASK, bad));
#pragma unroll
    for (int o = 16; o > 0; o >>= 1) comp = fmaxf(comp, __shfl_xor_sync(SPH_FULL_MASK, comp, o));  // (not __reduce_add_sync: that needs sm_80)
    if ((threadIdx.x & 31u) == 0) {
        atomicAdd(&out->kinetic_energy, ke);
        atomicAdd(&out->dev_sum, dev_sum);
        atomicMax(&out->worst_dev, wdev);
        atomicMax(&out->worst_u2, wu2);
        atomicMin(&out->nb_min, nmin);
        atomicMax(&out->nb_max, nmax);
        if (bad) atomicAdd(&out->non_finite, bad);
        if (comp > 0.0f) atomicMax(&out->max_compression, __float_as_uint(comp));
    }
}

#define DIAG_ARGS                                                                                                 \
    const Params P, const float *__restrict__ x0, const float *__restrict__ x1, const float *__restrict__ x2,     \
        const float *__restrict__ v0, const float *__restrict__ v1, const float *__restrict__ v2,                 \
        const unsigned *__restrict__ cell_start, const float *__restrict__ sigma, const unsigned *__restrict__ phase, \
        DiagOut *out

extern "C" __global__ void diagnose_2d(DIAG_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* v[3] = {v0, v1, v2};
    diagnose<2>(P, x, v, cell_start, sigma, phase, out);
}
extern "C" __global__ void diagnose_3d(DIAG_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* v[3] = {v0, v1, v2};
    diagnose<3>(P, x, v, cell_start, sigma, phase, out);
}

// One thread: the ids and positions of the neighbour-count extremes.
extern "C" __global__ void diagnose_finish(const Params P, const float* x0, const float* x1, const float* x2,
                                           const unsigned* id, DiagOut* out) {
    if (threadIdx.x != 0 || blockIdx.x != 0 || P.n == 0) return;
    const float* x[3] = {x0, x1, x2};
    unsigned a = (unsigned)(out->nb_min & 0xffffffffull), b = (unsigned)(out->nb_max & 0xffffffffull);
    out->id_min = id[a];
    out->id_max = id[b];
    for (unsigned k = 0; k < 3; ++k) {
        out->pos_min[k] = k < P.dim ? x[k][a] : 0.0f;
        out->pos_max[k] = k < P.dim ? x[k][b] : 0.0f;
    }
}
