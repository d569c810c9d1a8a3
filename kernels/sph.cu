// SPH interactions: summation density with the Tait EOS, and the Hu & Adams pressure and viscous
// forces fused with the closing half kick and the time-step reductions. A group of `tpp` threads
// shares each particle (tpp = 1 for large N).
#include "common.cuh"

// Sum over the tpp lanes of a group (tpp divides 32; all lanes of the warp take part).
__device__ __forceinline__ float group_sum(float v, unsigned tpp) {
    for (unsigned off = tpp >> 1; off > 0; off >>= 1) v += __shfl_xor_sync(SPH_FULL_MASK, v, off);
    return v;
}

template <int D>
__device__ void density(const Params& P, const float* const* x, const unsigned* __restrict__ cell_start,
                        float* __restrict__ sigma, float* __restrict__ pres, float2* __restrict__ pterm,
                        unsigned tpp) {
    unsigned g = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned i = g / tpp, lane = g & (tpp - 1);
    float sum = 0.0f;
    if (i < P.n) {
        float xi[D];
#pragma unroll
        for (int k = 0; k < D; ++k) xi[k] = x[k][i];
        float inv_h = 1.0f / P.h;
        for_each_neighbour<D>(P, x, cell_start, xi, lane, tpp,
                              [&](unsigned, const float*, float r2, unsigned) { sum += kernel_w(r2, inv_h, P.w_norm); });
    }
    sum = group_sum(sum, tpp);
    if (i < P.n && lane == 0) {
        float p = tait(P.mass[0] * sum, P.rho0[0], P.eos_b[0], P.gamma, P.p_background);
        float is2 = 1.0f / (sum * sum);
        sigma[i] = sum;
        pres[i] = p;
        pterm[i] = make_float2(p * is2, is2);  // (p / sigma^2, 1 / sigma^2) for the force loop
    }
}

#define DENSITY_ARGS                                                                                               \
    const Params P, const float *__restrict__ x0, const float *__restrict__ x1, const float *__restrict__ x2,      \
        const unsigned *__restrict__ cell_start, float *__restrict__ sigma, float *__restrict__ pres,             \
        float2 *__restrict__ pterm, unsigned tpp

extern "C" __global__ void density_2d(DENSITY_ARGS) {
    const float* x[3] = {x0, x1, x2};
    density<2>(P, x, cell_start, sigma, pres, pterm, tpp);
}
extern "C" __global__ void density_3d(DENSITY_ARGS) {
    const float* x[3] = {x0, x1, x2};
    density<3>(P, x, cell_start, sigma, pres, pterm, tpp);
}

template <int D>
__device__ void forces(const Params& P, const float* const* x, const float* const* v,
                       const unsigned* __restrict__ cell_start, const float2* __restrict__ pterm, float* const* acc,
                       float* const* vout, StepState* st, const StepLimits& L, unsigned tpp) {
    unsigned g = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned i = g / tpp, lane = g & (tpp - 1);
    bool active = i < P.n;
    float ai[D];
#pragma unroll
    for (int k = 0; k < D; ++k) ai[k] = 0.0f;
    float vi[D] = {};
    if (active) {
        float xi[D];
#pragma unroll
        for (int k = 0; k < D; ++k) {
            xi[k] = x[k][i];
            vi[k] = v[k][i];
        }
        float inv_h = 1.0f / P.h;
        float2 ti = pterm[i];
        float mu = P.mu[0];
        for_each_neighbour<D>(P, x, cell_start, xi, lane, tpp, [&](unsigned j, const float* r, float r2, unsigned s) {
            float f = kernel_f(r2, inv_h, P.gfac);
            float2 tj = __ldg(&pterm[j]);
            float pt = -(ti.x + tj.x) * f;
            float visc = mu * (ti.y + tj.y) * f * r2 / (r2 + P.eta2);
#pragma unroll
            for (int k = 0; k < D; ++k) {
                float vj = __ldg(&v[k][j]);
                if (s) vj = twice_wall_vel(P, s, k) - vj;
                ai[k] += pt * r[k] + visc * (vi[k] - vj);
            }
        });
    }
#pragma unroll
    for (int k = 0; k < D; ++k) ai[k] = group_sum(ai[k], tpp);
    float u2 = 0.0f, a2 = 0.0f;
    if (active && lane == 0) {
        float inv_m = 1.0f / P.mass[0];
        float dt = (float)st->dt;
#pragma unroll
        for (int k = 0; k < D; ++k) {
            float a = ai[k] * inv_m + P.gravity[k];
            float vn = vi[k] + 0.5f * dt * a;
            acc[k][i] = a;
            vout[k][i] = vn;
            u2 += vn * vn;
            a2 += a * a;
        }
    }
    // warp max, one atomic per warp, then the last block closes the step
#pragma unroll
    for (int off = 16; off > 0; off >>= 1) {
        u2 = fmaxf(u2, __shfl_xor_sync(SPH_FULL_MASK, u2, off));
        a2 = fmaxf(a2, __shfl_xor_sync(SPH_FULL_MASK, a2, off));
    }
    if ((threadIdx.x & 31u) == 0) {
        atomicMax(&st->umax2, __float_as_uint(u2));  // non-negative floats order as their bits
        atomicMax(&st->amax2, __float_as_uint(a2));
    }
    __shared__ bool last;
    __syncthreads();
    if (threadIdx.x == 0) {
        __threadfence();
        last = atomicAdd(&st->blocks_done, 1u) == gridDim.x - 1;
    }
    __syncthreads();
    if (last && threadIdx.x == 0) {
        __threadfence();
        finish_step(st, L);
        st->blocks_done = 0u;
    }
}

#define FORCE_ARGS                                                                                                 \
    const Params P, const float *__restrict__ x0, const float *__restrict__ x1, const float *__restrict__ x2,      \
        const float *__restrict__ v0, const float *__restrict__ v1, const float *__restrict__ v2,                  \
        const unsigned *__restrict__ cell_start, const float2 *__restrict__ pterm, float *a0, float *a1, float *a2, \
        float *vo0, float *vo1, float *vo2, StepState *st, const StepLimits L, unsigned tpp

extern "C" __global__ void forces_2d(FORCE_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* v[3] = {v0, v1, v2};
    float* a[3] = {a0, a1, a2};
    float* vo[3] = {vo0, vo1, vo2};
    forces<2>(P, x, v, cell_start, pterm, a, vo, st, L, tpp);
}
extern "C" __global__ void forces_3d(FORCE_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* v[3] = {v0, v1, v2};
    float* a[3] = {a0, a1, a2};
    float* vo[3] = {vo0, vo1, vo2};
    forces<3>(P, x, v, cell_start, pterm, a, vo, st, L, tpp);
}
