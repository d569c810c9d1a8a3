// Time integration (kick-drift-kick leapfrog) and the device-side time-step control.
#include "common.cuh"

// v += dt/2 a; x += dt v (walls reflect a particle that crossed them); then the cell hash of the
// new position as the sort key, counted into its cell (the slot goes to `slots`); for small grids
// the last block also scans the counts into bucket offsets. With the compensated drift (carry[0]
// not null) the step is added to x + carry exactly and the rounding remainder kept in carry, so
// steps below float32's spacing of x are not lost (Cpu::kick_drift does the same).
template <int D>
__device__ void kick_drift(const Params& P, float* const* xs, float* const* vs, const float* const* as, StepState* st,
                           unsigned* keys, unsigned* slots, unsigned* count, unsigned* offsets, unsigned m,
                           unsigned fuse_scan, const float* const* shift, float* const* carry) {
    __shared__ unsigned warp_sums[32];
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned key = 0;
    if (i < P.n) {
        float dt = (float)st->dt;
        float x[D];
        unsigned crossed = 0;
        // a zero-length step moves nothing and leaves the remainders as they are
        bool comp = carry[0] && dt > 0.0f;
#pragma unroll
        for (int k = 0; k < D; ++k) {
            float v = vs[k][i] + 0.5f * dt * as[k][i];
            float xk, e = 0.0f;
            if (comp) {
                float d = dt * v;
                if (shift[0]) d += shift[k][i];
                two_sum(xs[k][i], d + carry[k][i], xk, e);
            } else {
                xk = xs[k][i] + dt * v;
                // particle shifting (computed by the last forces pass; a zero-length step moves nothing)
                if (shift[0] && dt > 0.0f) xk += shift[k][i];
            }
            if (P.periodic & (1u << k)) {
                float l = P.box_hi[k] - P.box_lo[k], f;
                if (xk < P.box_lo[k]) { two_sum(xk, l, xk, f); e += f; }
                else if (xk >= P.box_hi[k]) { two_sum(xk, -l, xk, f); e += f; }
            } else if (xk < P.box_lo[k] || xk > P.box_hi[k]) {
                // the mirror image 2 wall - (x + e) of the true position
                float wall = xk < P.box_lo[k] ? P.box_lo[k] : P.box_hi[k], f;
                two_sum(2.0f * wall, -xk, xk, f);
                e = f - e;
                v = -v;
                ++crossed;
            }
            if (comp) carry[k][i] = e;
            xs[k][i] = xk;
            vs[k][i] = v;
            x[k] = xk;
        }
        if (crossed) atomicAdd(&st->crossings, crossed);
        int c[3];
        cell_coord<D>(P, x, c);
        key = cell_hash<D>(P, c);
        keys[i] = key;
    }
    unsigned slot = count_key(key, i < P.n, count);
    if (i < P.n) slots[i] = slot;
    last_block_scan(count, m, offsets, fuse_scan, &st->tiles_done, warp_sums);
}

#define KD_ARGS                                                                                                   \
    const Params P, float *x0, float *x1, float *x2, float *v0, float *v1, float *v2, const float *a0,            \
        const float *a1, const float *a2, StepState *st, unsigned *keys, unsigned *slots, unsigned *count,          \
        unsigned *offsets, unsigned m, unsigned fuse_scan, const float *sh0, const float *sh1, const float *sh2,  \
        float *c0, float *c1, float *c2

#define KD_ARRAYS                                 \
    float* x[3] = {x0, x1, x2};                   \
    float* v[3] = {v0, v1, v2};                   \
    const float* a[3] = {a0, a1, a2};             \
    const float* sh[3] = {sh0, sh1, sh2};         \
    float* cr[3] = {c0, c1, c2};

extern "C" __global__ void kick_drift_2d(KD_ARGS) {
    KD_ARRAYS
    kick_drift<2>(P, x, v, a, st, keys, slots, count, offsets, m, fuse_scan, sh, cr);
}
extern "C" __global__ void kick_drift_3d(KD_ARGS) {
    KD_ARRAYS
    kick_drift<3>(P, x, v, a, st, keys, slots, count, offsets, m, fuse_scan, sh, cr);
}

// Set the next output time and re-clip the pending step.
extern "C" __global__ void set_target(StepState* st, double t_target, double dt_fixed) {
    if (threadIdx.x != 0 || blockIdx.x != 0) return;
    st->t_target = t_target;
    clip_dt(st, dt_fixed);
}
