// SPH interactions: summation density with the Tait EOS, and the Hu & Adams pressure and viscous
// forces fused with the closing half kick and the time-step reductions.
#include "common.cuh"

template <int D>
__device__ void density(const Params P, const float* const* x, const unsigned* cell_start, float* sigma, float* pres) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= P.n) return;
    float xi[D];
#pragma unroll
    for (int k = 0; k < D; ++k) xi[k] = x[k][i];
    float inv_h = 1.0f / P.h;
    float sum = 0.0f;
    for_each_neighbour<D>(P, x, cell_start, xi,
                          [&](unsigned, const float*, float r2, unsigned) { sum += kernel_w(r2, inv_h, P.w_norm); });
    sigma[i] = sum;
    pres[i] = tait(P.mass[0] * sum, P.rho0[0], P.eos_b[0], P.gamma, P.p_background);
}

extern "C" __global__ void density_2d(const Params P, const float* x0, const float* x1, const float* x2,
                                      const unsigned* cell_start, float* sigma, float* pres) {
    const float* x[3] = {x0, x1, x2};
    density<2>(P, x, cell_start, sigma, pres);
}
extern "C" __global__ void density_3d(const Params P, const float* x0, const float* x1, const float* x2,
                                      const unsigned* cell_start, float* sigma, float* pres) {
    const float* x[3] = {x0, x1, x2};
    density<3>(P, x, cell_start, sigma, pres);
}

__device__ __forceinline__ void atomic_max_nonneg(unsigned* addr, float v) {
    atomicMax(addr, __float_as_uint(v));
}

template <int D>
__device__ void forces(const Params P, const float* const* x, const float* const* v, const unsigned* cell_start,
                       const float* sigma, const float* pres, float* const* acc, float* const* vout, StepState* st) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    float u2 = 0.0f, a2 = 0.0f;
    if (i < P.n) {
        float xi[D], vi[D], ai[D];
#pragma unroll
        for (int k = 0; k < D; ++k) {
            xi[k] = x[k][i];
            vi[k] = v[k][i];
            ai[k] = 0.0f;
        }
        float inv_h = 1.0f / P.h;
        float si = sigma[i];
        float inv_si2 = 1.0f / (si * si);
        float pi_s = pres[i] * inv_si2;
        float mu = P.mu[0];
        for_each_neighbour<D>(P, x, cell_start, xi, [&](unsigned j, const float* r, float r2, unsigned s) {
            float f = kernel_f(r2, inv_h, P.gfac);
            float sj = sigma[j];
            float inv_sj2 = 1.0f / (sj * sj);
            float pterm = -(pi_s + pres[j] * inv_sj2) * f;
            float visc = mu * (inv_si2 + inv_sj2) * f * r2 / (r2 + P.eta2);
#pragma unroll
            for (int k = 0; k < D; ++k) {
                float vj = v[k][j];
                if (s) vj = twice_wall_vel(P, s, k) - vj;
                ai[k] += pterm * r[k] + visc * (vi[k] - vj);
            }
        });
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
    // warp max, one atomic per warp
#pragma unroll
    for (int off = 16; off > 0; off >>= 1) {
        u2 = fmaxf(u2, __shfl_xor_sync(SPH_FULL_MASK, u2, off));
        a2 = fmaxf(a2, __shfl_xor_sync(SPH_FULL_MASK, a2, off));
    }
    if ((threadIdx.x & 31u) == 0) {
        atomic_max_nonneg(&st->umax2, u2);
        atomic_max_nonneg(&st->amax2, a2);
    }
}

#define FORCE_ARGS                                                                                                \
    const Params P, const float *x0, const float *x1, const float *x2, const float *v0, const float *v1,          \
        const float *v2, const unsigned *cell_start, const float *sigma, const float *pres, float *a0, float *a1, \
        float *a2, float *vo0, float *vo1, float *vo2, StepState *st

extern "C" __global__ void forces_2d(FORCE_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* v[3] = {v0, v1, v2};
    float* a[3] = {a0, a1, a2};
    float* vo[3] = {vo0, vo1, vo2};
    forces<2>(P, x, v, cell_start, sigma, pres, a, vo, st);
}
extern "C" __global__ void forces_3d(FORCE_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* v[3] = {v0, v1, v2};
    float* a[3] = {a0, a1, a2};
    float* vo[3] = {vo0, vo1, vo2};
    forces<3>(P, x, v, cell_start, sigma, pres, a, vo, st);
}
