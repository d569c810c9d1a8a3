// Shared device maths and data layouts of sphgpu. Mirrors src/params.rs (Params) and
// src/backend/cuda.rs (StepState); tests/params_layout.rs keeps the sizes in step.
#pragma once

#define MAX_PHASES 4
#define SPH_FULL_MASK 0xffffffffu

struct Params {
    unsigned dim, n, ncell[3], ncell_total, walls, nphase;
    float h, support, inv_cell, w_norm, gfac, eta2, p_background, gamma;
    float box_lo[3], box_hi[3], gravity[3];
    float wall_vel[6][3];
    float mass[MAX_PHASES], rho0[MAX_PHASES], mu[MAX_PHASES], eos_b[MAX_PHASES];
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
    unsigned pad;
};

struct StepLimits {
    double dt_fixed, cfl, visc, force, c0, nu_max, h;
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


template <int D>
__device__ __forceinline__ void cell_coord(const Params& P, const float* x, int* c) {
#pragma unroll
    for (int k = 0; k < D; ++k) {
        int v = (int)floorf((x[k] - P.box_lo[k]) * P.inv_cell);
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

// Visit every real neighbour j of x_i and every ghost image of j within the support:
// f(j, r_ij, r2, mask). Rows of up to three x-adjacent cells are one CSR index range.
template <int D, typename F>
__device__ __forceinline__ void for_each_neighbour(const Params& P, const float* const* x, const unsigned* cell_start,
                                                   const float* xi, F&& f) {
    unsigned near = near_walls<D>(P, xi);
    int c[3];
    cell_coord<D>(P, xi, c);
    float s2 = P.support * P.support;
    int xlo = max(c[0] - 1, 0);
    int xhi = min(c[0] + 1, (int)P.ncell[0] - 1);
    const int nrow = (D == 2) ? 3 : 9;
    for (int o = 0; o < nrow; ++o) {
        int nc[3] = {xlo, c[1] + (o % 3) - 1, (D == 3) ? c[2] + (o / 3) - 1 : 0};
        if (nc[1] < 0 || nc[1] >= (int)P.ncell[1]) continue;
        if (D == 3 && (nc[2] < 0 || nc[2] >= (int)P.ncell[2])) continue;
        unsigned h0 = cell_hash<D>(P, nc);
        unsigned h1 = h0 + (unsigned)(xhi - xlo);
        unsigned jb = cell_start[h0], je = cell_start[h1 + 1];
        for (unsigned j = jb; j < je; ++j) {
            float xj[D], r[D];
            float r2 = 0.0f;
#pragma unroll
            for (int k = 0; k < D; ++k) {
                xj[k] = x[k][j];
                r[k] = xi[k] - xj[k];
                r2 += r[k] * r[k];
            }
            if (r2 < s2) {
                f(j, r, r2, 0u);
                if (near) {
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
            }
        }
    }
}
