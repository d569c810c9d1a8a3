// Time integration (kick-drift-kick leapfrog) and the device-side time-step control.
#include "common.cuh"

// v += dt/2 a; x += dt v (walls reflect a particle that crossed them); then the cell hash of the
// new position, as the key of the sort (value = particle index).
template <int D>
__device__ void kick_drift(const Params P, float* x0, float* x1, float* x2, float* v0, float* v1, float* v2,
                           const float* a0, const float* a1, const float* a2, StepState* st, unsigned* keys,
                           unsigned* vals) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= P.n) return;
    float* xs[3] = {x0, x1, x2};
    float* vs[3] = {v0, v1, v2};
    const float* as[3] = {a0, a1, a2};
    float dt = (float)st->dt;
    float x[D];
    unsigned crossed = 0;
#pragma unroll
    for (int k = 0; k < D; ++k) {
        float v = vs[k][i] + 0.5f * dt * as[k][i];
        float xk = xs[k][i] + dt * v;
        if (xk < P.box_lo[k]) { xk = 2.0f * P.box_lo[k] - xk; v = -v; ++crossed; }
        else if (xk > P.box_hi[k]) { xk = 2.0f * P.box_hi[k] - xk; v = -v; ++crossed; }
        xs[k][i] = xk;
        vs[k][i] = v;
        x[k] = xk;
    }
    if (crossed) atomicAdd(&st->crossings, crossed);
    int c[3];
    cell_coord<D>(P, x, c);
    keys[i] = cell_hash<D>(P, c);
    vals[i] = i;
}

extern "C" __global__ void kick_drift_2d(const Params P, float* x0, float* x1, float* x2, float* v0, float* v1,
                                         float* v2, const float* a0, const float* a1, const float* a2,
                                         StepState* st, unsigned* keys, unsigned* vals) {
    kick_drift<2>(P, x0, x1, x2, v0, v1, v2, a0, a1, a2, st, keys, vals);
}
extern "C" __global__ void kick_drift_3d(const Params P, float* x0, float* x1, float* x2, float* v0, float* v1,
                                         float* v2, const float* a0, const float* a1, const float* a2,
                                         StepState* st, unsigned* keys, unsigned* vals) {
    kick_drift<3>(P, x0, x1, x2, v0, v1, v2, a0, a1, a2, st, keys, vals);
}

// Shorten the step so that it lands on t_target; 0 once there (later steps are no-ops).
// The same rule as the CPU backend's `advance`.
__device__ void clip_dt(StepState* st, double dt_fixed) {
    double rem = st->t_target - st->t;
    double dt = st->dt_raw;
    if (rem <= 1e-9 * dt) dt = 0.0;
    else if (st->t + dt > st->t_target) dt = rem;
    else if (dt_fixed == 0.0 && st->t + 1.5 * dt > st->t_target) dt = 0.5 * rem;
    st->dt = dt;
}

// One thread: account the step just taken, compute the next step from the reduced maxima.
extern "C" __global__ void finish_step(StepState* st, const StepLimits L) {
    if (threadIdx.x != 0 || blockIdx.x != 0) return;
    if (st->dt > 0.0) {
        st->t += st->dt;
        st->steps += 1;
        st->dt_last = st->dt;
    }
    double dt;
    if (L.dt_fixed > 0.0) {
        dt = L.dt_fixed;
    } else {
        double umax = sqrt((double)__uint_as_float(st->umax2));
        double amax = sqrt((double)__uint_as_float(st->amax2));
        dt = L.cfl * L.h / (L.c0 + umax);
        if (L.nu_max > 0.0) dt = fmin(dt, L.visc * L.h * L.h / L.nu_max);
        if (amax > 0.0) dt = fmin(dt, L.force * sqrt(L.h / amax));
    }
    st->dt_raw = dt;
    st->umax2 = 0u;
    st->amax2 = 0u;
    clip_dt(st, L.dt_fixed);
}

// Set the next output time and re-clip the pending step.
extern "C" __global__ void set_target(StepState* st, double t_target, double dt_fixed) {
    if (threadIdx.x != 0 || blockIdx.x != 0) return;
    st->t_target = t_target;
    clip_dt(st, dt_fixed);
}
