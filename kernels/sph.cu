// SPH interactions: summation density with the Tait EOS, and the Hu & Adams pressure and viscous
// forces fused with the closing half kick and the time-step reductions. A group of `tpp` threads
// shares each particle (tpp = 1 for large N).
#include "common.cuh"

// Sum over the tpp lanes of a group (tpp divides 32; all lanes of the warp take part).
__device__ __forceinline__ float group_sum(float v, unsigned tpp) {
    for (unsigned off = tpp >> 1; off > 0; off >>= 1) v += __shfl_xor_sync(SPH_FULL_MASK, v, off);
    return v;
}

// Phase of particle i; `phase` is null in single-phase scenes (no array allocated).
__device__ __forceinline__ unsigned phase_of(const unsigned* __restrict__ phase, unsigned i) {
    return phase ? __ldg(&phase[i]) : 0u;
}

template <int D, bool PER>
__device__ void density(const Params& P, const float* const* x, const unsigned* __restrict__ cell_start,
                        float* __restrict__ sigma, float* __restrict__ pres, float2* __restrict__ pterm,
                        const unsigned* __restrict__ phase, StepState* st, unsigned tpp) {
    // the continuity density sums only in the initial evaluation and on its re-summation steps,
    // and a zero-length step (nothing moved; the force pass writes nothing) sums nothing (a
    // uniform exit: the whole grid leaves)
    if (zero_step(st)) return;
    if (P.density_form != 0u && !initial_step(st) && !resum_step(P, st->steps)) return;
    unsigned g = blockIdx.x * blockDim.x + threadIdx.x;
    // a re-summation: tell the force pass (one thread; nothing else here reads the mark)
    if (P.density_form != 0u && g == 0u && !initial_step(st)) st->resum_mark = (unsigned)(st->steps + 1ull);
    unsigned i = g / tpp, lane = g & (tpp - 1);
    float sum = 0.0f;
    if (i < P.n) {
        float xi[D];
#pragma unroll
        for (int k = 0; k < D; ++k) xi[k] = x[k][i];
        float inv_h = 1.0f / P.h;
        for_each_neighbour<D, PER>(P, x, cell_start, xi, lane, tpp, [&](unsigned, const float*, float r2, unsigned) {
            sum += kernel_w(r2, inv_h, P.w_norm);
        });
    }
    sum = group_sum(sum, tpp);
    if (i < P.n && lane == 0) {
        sigma[i] = sum;
        write_pressure(P, phase_of(phase, i), sum, i, pres, pterm);
    }
}

#define DENSITY_ARGS                                                                                               \
    const Params P, const float *__restrict__ x0, const float *__restrict__ x1, const float *__restrict__ x2,      \
        const unsigned *__restrict__ cell_start, float *__restrict__ sigma, float *__restrict__ pres,             \
        float2 *__restrict__ pterm, const unsigned *__restrict__ phase, StepState *st, unsigned tpp

// density_*: any scene; density_box_*: no periodic axis (the seam handling compiled out)
#define DENSITY_ENTRY(DIM, PER)                                         \
    {                                                                   \
        const float* x[3] = {x0, x1, x2};                               \
        density<DIM, PER>(P, x, cell_start, sigma, pres, pterm, phase, st, tpp); \
    }
extern "C" __global__ void density_2d(DENSITY_ARGS) DENSITY_ENTRY(2, true)
extern "C" __global__ void density_3d(DENSITY_ARGS) DENSITY_ENTRY(3, true)
extern "C" __global__ void density_box_2d(DENSITY_ARGS) DENSITY_ENTRY(2, false)
extern "C" __global__ void density_box_3d(DENSITY_ARGS) DENSITY_ENTRY(3, false)

// Interface normal direction (Adami, Hu & Adams 2010 eq. 14 with equal weights): the geometric
// colour gradient g_i = sigma_i sum_j (1/sigma_i^2 + 1/sigma_j^2) c_ij grad W_ij, c_ij = 1/2 across
// phases, 0 within a phase. Its size does not depend on the density ratio, so the reliability test
// |g| > 0.01/h means the same on both sides of the interface. The density-weighted gradient that
// carries the force (c~_ij = rho_i / (rho_i + rho_j)) is summed in the force loop.
template <int D>
__device__ void colour_gradient(const Params& P, const float* const* x, const unsigned* __restrict__ cell_start,
                                const float* __restrict__ sigma, const float2* __restrict__ pterm,
                                const unsigned* __restrict__ phase, float* const* gc, float* __restrict__ cfrac,
                                unsigned tpp) {
    unsigned g = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned i = g / tpp, lane = g & (tpp - 1);
    float acc[D] = {};
    float si = 0.0f, oth = 0.0f, tot = 0.0f;
    const bool share = (P.st_curvature & CURV_INTERFACE) != 0u;  // cfrac and depth allocated
    if (i < P.n) {
        float xi[D];
#pragma unroll
        for (int k = 0; k < D; ++k) xi[k] = x[k][i];
        float inv_h = 1.0f / P.h;
        unsigned pi = phase[i];
        si = sigma[i];
        float is2 = pterm[i].y;
        for_each_neighbour<D, true>(P, x, cell_start, xi, lane, tpp, [&](unsigned j, const float* r, float r2, unsigned) {
            bool other = __ldg(&phase[j]) != pi;
            if (share) {  // the other phase's share of sum_j V_j W_ij (curvature at the interface)
                float wv = kernel_w(r2, inv_h, P.w_norm) * sqrtf(__ldg(&pterm[j]).y);
                tot += wv;
                if (other) oth += wv;
            }
            if (!other) return;
            float w = (is2 + __ldg(&pterm[j]).y) * 0.5f * kernel_f(r2, inv_h, P.gfac);
#pragma unroll
            for (int k = 0; k < D; ++k) acc[k] += w * r[k];
        });
    }
#pragma unroll
    for (int k = 0; k < D; ++k) acc[k] = group_sum(acc[k], tpp);
    if (share) {  // a scene-wide switch: every lane of the warp takes part
        oth = group_sum(oth, tpp);
        tot = group_sum(tot, tpp);
    }
    if (i < P.n && lane == 0) {
#pragma unroll
        for (int k = 0; k < D; ++k) gc[k][i] = si * acc[k];
        if (share) cfrac[i] = tot > 0.0f ? oth / tot : 0.0f;
    }
}

// Unit normal of a colour gradient, or false when |grad c| <= eps (not reliable).
template <int D>
__device__ __forceinline__ bool unit_normal(const float* g, float eps2, float* n) {
    float m2 = 0.0f;
#pragma unroll
    for (int k = 0; k < D; ++k) m2 += g[k] * g[k];
    if (!(m2 > eps2)) return false;
    float inv = 1.0f / sqrtf(m2);
#pragma unroll
    for (int k = 0; k < D; ++k) n[k] = g[k] * inv;
    return true;
}

// Curvature as the reproducing divergence of the normal (Adami 2010 eq. 20), reliable pairs only;
// with CURV_TANGENT normalised by the second moment across the normal, (D - 1) num / sum (r^2 -
// (r . n_i)^2) F V (the CPU backend's Cpu::curvature explains why).
template <int D>
__device__ void curvature(const Params& P, const float* const* x, const unsigned* __restrict__ cell_start,
                          const float2* __restrict__ pterm, const unsigned* __restrict__ phase,
                          const float* const* gc, float* __restrict__ kappa, float* __restrict__ cfrac,
                          const float* __restrict__ depth, unsigned tpp) {
    unsigned g = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned i = g / tpp, lane = g & (tpp - 1);
    float num = 0.0f, den = 0.0f;
    bool reliable = false;
    const bool tangent = (P.st_curvature & CURV_TANGENT) != 0u;
    if (i < P.n) {
        float xi[D], gi[D], ni[D];
#pragma unroll
        for (int k = 0; k < D; ++k) {
            xi[k] = x[k][i];
            gi[k] = gc[k][i];
        }
        float eps2 = P.st_eps * P.st_eps;
        reliable = unit_normal<D>(gi, eps2, ni);
        if (reliable) {
            float inv_h = 1.0f / P.h;
            unsigned pi = phase[i];
            for_each_neighbour<D, true>(P, x, cell_start, xi, lane, tpp, [&](unsigned j, const float* r, float r2, unsigned s) {
                float gj[D], nj[D];
#pragma unroll
                for (int k = 0; k < D; ++k) gj[k] = __ldg(&gc[k][j]);
                if (!unit_normal<D>(gj, eps2, nj)) return;
#pragma unroll
                for (int k = 0; k < D; ++k)
                    if (mirrors_axis(s, k)) nj[k] = -nj[k];  // mirrored normal of a ghost image
                float phi = __ldg(&phase[j]) == pi ? 1.0f : -1.0f;
                float fv = kernel_f(r2, inv_h, P.gfac) * sqrtf(__ldg(&pterm[j]).y);
                float dot = 0.0f;
#pragma unroll
                for (int k = 0; k < D; ++k) dot += (ni[k] - phi * nj[k]) * r[k];
                num += dot * fv;
                if (tangent) {
                    float rn = 0.0f;
#pragma unroll
                    for (int k = 0; k < D; ++k) rn += r[k] * ni[k];
                    den += (r2 - rn * rn) * fv;
                } else {
                    den += r2 * fv;
                }
            });
        }
    }
    num = group_sum(num, tpp);
    den = group_sum(den, tpp);
    if (i < P.n && lane == 0) {
        float dfac = tangent ? (float)D - 1.0f : (float)D;
        float k = (reliable && den != 0.0f) ? dfac * num / den : 0.0f;
        if ((P.st_curvature & CURV_INTERFACE) && k != 0.0f) {
            // the curvature of the interface, not of the level set through the particle:
            // kappa / (1 + d kappa / (D - 1)), d the distance into the particle's own phase
            float d = P.h * depth_of(depth, cfrac[i]);
            float q = 1.0f + d * k / ((float)D - 1.0f);
            if (q > 0.25f) k /= q;
        }
        // CURV_MEAN: the raw curvature goes to cfrac (its share, if any, was read above, by this
        // particle only), and curvature_mean writes the kernel mean to kappa
        if (P.st_curvature & CURV_MEAN)
            cfrac[i] = k;
        else
            kappa[i] = k;
    }
}

// CURV_MEAN: kappa_i = sum_j s_ij kappa_j V_j W_ij / sum_j V_j W_ij over the particles with
// a curvature (i itself included; s_ij = -1 across the interface), from the raw curvatures the
// curvature pass left in cfrac (the CPU backend's Cpu::curvature_mean).
template <int D>
__device__ void curvature_mean(const Params& P, const float* const* x, const unsigned* __restrict__ cell_start,
                               const float2* __restrict__ pterm, const unsigned* __restrict__ phase,
                               float* __restrict__ kappa, const float* __restrict__ raw, unsigned tpp) {
    unsigned g = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned i = g / tpp, lane = g & (tpp - 1);
    float num = 0.0f, den = 0.0f, ki = 0.0f;
    if (i < P.n) {
        ki = raw[i];
        if (ki != 0.0f) {
            float xi[D];
#pragma unroll
            for (int k = 0; k < D; ++k) xi[k] = x[k][i];
            float inv_h = 1.0f / P.h;
            unsigned pi = phase[i];
            for_each_neighbour<D, true>(P, x, cell_start, xi, lane, tpp, [&](unsigned j, const float* r, float r2, unsigned) {
                float kj = __ldg(&raw[j]);
                if (kj == 0.0f) return;
                float wv = kernel_w(r2, inv_h, P.w_norm) * sqrtf(__ldg(&pterm[j]).y);
                num += (__ldg(&phase[j]) == pi ? kj : -kj) * wv;
                den += wv;
            });
        }
    }
    num = group_sum(num, tpp);
    den = group_sum(den, tpp);
    if (i < P.n && lane == 0) kappa[i] = (ki != 0.0f && den > 0.0f) ? num / den : ki;
}

#define ST_ARGS                                                                                                \
    const Params P, const float *__restrict__ x0, const float *__restrict__ x1, const float *__restrict__ x2,  \
        const unsigned *__restrict__ cell_start, const float *__restrict__ sigma,                              \
        const float2 *__restrict__ pterm, const unsigned *__restrict__ phase, float *gc0, float *gc1, float *gc2, \
        float *__restrict__ kappa, float *__restrict__ cfrac, const float *__restrict__ depth, unsigned tpp

extern "C" __global__ void colour_gradient_2d(ST_ARGS) {
    const float* x[3] = {x0, x1, x2};
    float* gc[3] = {gc0, gc1, gc2};
    colour_gradient<2>(P, x, cell_start, sigma, pterm, phase, gc, cfrac, tpp);
}
extern "C" __global__ void colour_gradient_3d(ST_ARGS) {
    const float* x[3] = {x0, x1, x2};
    float* gc[3] = {gc0, gc1, gc2};
    colour_gradient<3>(P, x, cell_start, sigma, pterm, phase, gc, cfrac, tpp);
}
extern "C" __global__ void curvature_2d(ST_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* gc[3] = {gc0, gc1, gc2};
    curvature<2>(P, x, cell_start, pterm, phase, gc, kappa, cfrac, depth, tpp);
}
extern "C" __global__ void curvature_3d(ST_ARGS) {
    const float* x[3] = {x0, x1, x2};
    const float* gc[3] = {gc0, gc1, gc2};
    curvature<3>(P, x, cell_start, pterm, phase, gc, kappa, cfrac, depth, tpp);
}
extern "C" __global__ void curvature_mean_2d(ST_ARGS) {
    const float* x[3] = {x0, x1, x2};
    curvature_mean<2>(P, x, cell_start, pterm, phase, kappa, cfrac, tpp);
}
extern "C" __global__ void curvature_mean_3d(ST_ARGS) {
    const float* x[3] = {x0, x1, x2};
    curvature_mean<3>(P, x, cell_start, pterm, phase, kappa, cfrac, tpp);
}

// FULL = false: the single-phase body (no phase ids or CSF; shifting only with SHIFT), chosen by
// the host for scenes without them; the extra accumulators and loads of the full body cost
// registers (forces_2d: 85 unbounded) even when their branches are never taken.
template <int D, bool FULL, bool SHIFT, bool PER>
__device__ void forces(const Params& P, const float* const* x, const float* const* v,
                       const unsigned* __restrict__ cell_start, const float2* __restrict__ pterm, float* const* acc,
                       float* const* vout, StepState* st, const StepLimits& L, const unsigned* __restrict__ phase,
                       const float* __restrict__ sigma, const float* __restrict__ kappa,
                       float* const* shift, float* __restrict__ sig_out, float* __restrict__ dsig_out,
                       const float* const* shift_applied, unsigned tpp) {
    unsigned g = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned i = g / tpp, lane = g & (tpp - 1);
    bool active = i < P.n;
    // continuity density: d sigma_i/dt = sum_j f_ij (v_i - v_j') . r_ij, v_j' the mirror of v_j
    // for an image (the rate of the summation with its images), then sigma += dt rate; plain
    // bodies only (the scene check allows it with one phase)
    bool cont = !FULL && dsig_out != nullptr;
    // with shifting (SHIFT bodies) sigma also takes the density change of the shift the drift
    // applied, sum_j f_ij (s_i - s_j') . r_ij (s_j' mirrored for an image, as a velocity), as an
    // increment, not in the rate the next predictor reads (a full shift drifted in a short step
    // would be a huge rate there); none in the first evaluation (dt = 0)
    bool shinc = SHIFT && cont && shift_applied[0] != nullptr && st->dt > 0.0;
    float rate = 0.0f, dshift = 0.0f;
    float ai[D], grad_c[D], grad_cw[D];
#pragma unroll
    for (int k = 0; k < D; ++k) {
        ai[k] = 0.0f;
        grad_c[k] = 0.0f;
        grad_cw[k] = 0.0f;
    }
    if (!FULL) {
        phase = nullptr;
        kappa = nullptr;
    }
    // CSF only where the curvature is set (reliable normal); uniform across the tpp lanes of i
    bool csf = FULL && kappa != nullptr && i < P.n && kappa[i] != 0.0f;
    bool shifting = (FULL || SHIFT) && shift[0] != nullptr;
    // the shift's form: the transport-velocity pressure (Adami, Hu & Adams 2013) or Skillen's
    bool transport = shifting && P.shift_pt > 0.0f;
    float vi[D] = {};
    float sai[D] = {};
    if (active) {
        float xi[D];
#pragma unroll
        for (int k = 0; k < D; ++k) {
            xi[k] = x[k][i];
            vi[k] = v[k][i];
            if (shinc) sai[k] = shift_applied[k][i];
        }
        float inv_h = 1.0f / P.h;
        float2 ti = pterm[i];
        unsigned pi = phase_of(phase, i);
        bool gravity_on = P.gravity[0] != 0.0f || P.gravity[1] != 0.0f || P.gravity[2] != 0.0f;
        float mu_i = P.mu[pi];
        float rho_i = FULL ? P.mass[pi] * sigma[i] : 0.0f;
        for_each_neighbour<D, PER>(P, x, cell_start, xi, lane, tpp, [&](unsigned j, const float* r, float r2, unsigned s) {
            float f = kernel_f(r2, inv_h, P.gfac);
            float2 tj = __ldg(&pterm[j]);
            unsigned ph_j = phase ? __ldg(&phase[j]) : pi;
            bool cross = FULL && ph_j != pi;
            float mu = mu_i;
            if (FULL && phase) {
                float mu_j = P.mu[ph_j];
                mu = 2.0f * mu_i * mu_j / (mu_i + mu_j);  // harmonic mean across phases
            }
            float pj = tj.x;
            if (s && gravity_on) {
                // ghost pressure with the hydrostatic correction p_j + rho_j g.(x_ghost - x_j)
                float gd = 0.0f;
#pragma unroll
                for (int k = 0; k < D; ++k)  // mirrored (wall-normal) axes only
                    if (mirrors_axis(s, k)) gd += P.gravity[k] * (xi[k] - r[k] - __ldg(&x[k][j]));
                float rho_gj = P.mass[ph_j] * rsqrtf(tj.y);
                pj += rho_gj * gd * tj.y;
            }
            // the other phase's density (cross-phase pressure and colour gradient only)
            float rho_j = cross ? P.mass[ph_j] * __ldg(&sigma[j]) : 0.0f;
            float pt;
            if (cross) {
                // across phases the density-weighted inter-particle pressure of Adami, Hu & Adams
                // (2010): p~ = (rho_j p_i + rho_i p_j) / (rho_i + rho_j), ~ the light particle's
                float pbar = (rho_j * (ti.x / ti.y) + rho_i * (pj / tj.y)) / (rho_i + rho_j);
                pt = -(ti.y + tj.y) * pbar * f;
            } else {
                pt = -(ti.x + pj) * f;
            }
            // v_i - v_j, with a ghost's no-slip velocity 2 u_wall - v_j
            float vij[D];
            float vr_m = 0.0f;
#pragma unroll
            for (int k = 0; k < D; ++k) {
                float vj = __ldg(&v[k][j]);
                if (cont) vr_m += (vi[k] - (mirrors_axis(s, k) ? -vj : vj)) * r[k];
                if (s) vj = twice_wall_vel(P, s, k) - vj;
                vij[k] = vi[k] - vj;
            }
            if (cont) rate += f * vr_m;
            if (shinc) {
                float sr = 0.0f;
#pragma unroll
                for (int k = 0; k < D; ++k) {
                    float sj = __ldg(&shift_applied[k][j]);
                    sr += (sai[k] - (mirrors_axis(s, k) ? -sj : sj)) * r[k];
                }
                dshift += f * sr;
            }
            float visc_f = mu * (ti.y + tj.y) * f;
            if (P.visc_form == 1u) {
                // central-force form (Monaghan, Cleary & Gingold 2006): (d + 2) (v_ij . r_ij) r_ij
                float vr = 0.0f;
#pragma unroll
                for (int k = 0; k < D; ++k) vr += vij[k] * r[k];
                float vis = visc_f * ((float)D + 2.0f) * vr / (r2 + P.eta2);
#pragma unroll
                for (int k = 0; k < D; ++k) ai[k] += pt * r[k] + vis * r[k];
            } else {
                float visc = visc_f * r2 / (r2 + P.eta2);
#pragma unroll
                for (int k = 0; k < D; ++k) ai[k] += pt * r[k] + visc * vij[k];
            }
            if (csf && cross) {
                // density-weighted colour gradient (Adami 2010 eq. 14-15): c~_ij = rho_i / (rho_i + rho_j)
                float w = (ti.y + tj.y) * rho_i / (rho_i + rho_j) * f;
#pragma unroll
                for (int k = 0; k < D; ++k) grad_cw[k] += w * r[k];
            }
            if (shifting) {
                // V_j grad W_ij (V_j = 1/sigma_j), or with a transport pressure (V_i^2 + V_j^2) grad W_ij
                float w = transport ? f * (ti.y + tj.y) : f * sqrtf(tj.y);
#pragma unroll
                for (int k = 0; k < D; ++k) grad_c[k] += w * r[k];
            }
        });
    }
#pragma unroll
    for (int k = 0; k < D; ++k) ai[k] = group_sum(ai[k], tpp);
    if (cont) rate = group_sum(rate, tpp);
    if (shinc) dshift = group_sum(dshift, tpp);
    if (shifting) {
#pragma unroll
        for (int k = 0; k < D; ++k) grad_c[k] = group_sum(grad_c[k], tpp);
    }
    if (FULL && kappa) {  // uniform over the warp (a scene-wide switch), so every lane takes part
#pragma unroll
        for (int k = 0; k < D; ++k) grad_cw[k] = group_sum(grad_cw[k], tpp);
    }
    float u2 = 0.0f, a2 = 0.0f;
    // a zero-length step (the steps of a graph left after the output time is reached) changes
    // nothing: the stored a, v, shift and density state stay; the maxima are those of the last
    // real step, so the next step is the same (the initial evaluation, step 0, writes)
    bool noop = zero_step(st);
    if (active && lane == 0 && noop) {
#pragma unroll
        for (int k = 0; k < D; ++k) {
            float a = acc[k][i];
            u2 += vi[k] * vi[k];
            a2 += a * a;
        }
    } else if (active && lane == 0) {
        unsigned pi = phase_of(phase, i);
        float inv_m = 1.0f / P.mass[pi];
        float dt = (float)st->dt;
        if (cont) {
            // the corrector sigma^{n+1} = sigma^n + dt rate (+ the applied shift's change; the
            // reorder's copy of sigma^n is `sigma`, which on a re-summation step already is the
            // summation at the new positions; the state array sig_out is not read by this pass)
            sig_out[i] = resummed(st) ? sigma[i] : sigma[i] + dt * rate + dshift;
            dsig_out[i] = rate;
        }
        if (shifting) {
            // particle shifting (Skillen 2013): dr = -A h |v| dt grad C, or with a transport
            // pressure (Adami, Hu & Adams 2013) dr = -(dt^2 / 2) (p_t / m_i) sum_j (V_i^2 + V_j^2)
            // grad W_ij; either capped at 0.1 h
            float scale;
            if (transport) {
                scale = 0.5f * P.shift_pt * dt * dt * inv_m;
            } else {
                float speed2 = 0.0f;
#pragma unroll
                for (int k = 0; k < D; ++k) speed2 += vi[k] * vi[k];
                scale = P.shift_a * P.h * dt * sqrtf(speed2);
            }
            float dr[D], m2 = 0.0f;
#pragma unroll
            for (int k = 0; k < D; ++k) {
                dr[k] = -scale * grad_c[k];
                m2 += dr[k] * dr[k];
            }
            float cap = 0.1f * P.h;
            float fcap = m2 > cap * cap ? cap / sqrtf(m2) : 1.0f;
#pragma unroll
            for (int k = 0; k < D; ++k) shift[k][i] = dr[k] * fcap;
        }
        // CSF (Adami, Hu & Adams 2010): a = -sigma kappa grad c / rho with grad c = sigma_i x the
        // sum and rho = m sigma_i, i.e. -sigma kappa sum / m
        float st_fac = csf ? -P.st_coef * kappa[i] * inv_m : 0.0f;
#pragma unroll
        for (int k = 0; k < D; ++k) {
            float a = ai[k] * inv_m + P.gravity[k];
            if (csf) a += st_fac * grad_cw[k];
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
        float *vo0, float *vo1, float *vo2, StepState *st, const StepLimits L, const unsigned *__restrict__ phase, \
        const float *__restrict__ sigma, const float *__restrict__ kappa, float *sh0, float *sh1, float *sh2,     \
        float *__restrict__ sig_out, float *__restrict__ dsig_out, const float *sa0, const float *sa1,           \
        const float *sa2, unsigned tpp

// Six bodies per dimension, chosen by the host from the scene: forces_* (everything),
// forces_box_* (no periodic axis), forces_plain_* (one phase, no CSF, no shifting),
// forces_plain_box_* (both), and forces_shift_* / forces_shift_box_* (one phase, no CSF, with
// shifting). Registers on sm_90 (ptxas 13.0.88, every cap lifted to 255) 2D / 3D: 86 / 92; box
// 76 / 84; plain 72 / 86; plain box 60 / 72; shift 80 / 93; shift box 67 / 83: the unused
// branches cost registers even when never taken.
// The plain box bodies made the paper case 0.2149 ms/step against 0.2658 with the full ones
// (H100, same call; docs/performance.md).
// The full 2D bodies are capped at FORCES_2D_MAXNREG = 64 registers (forces_2d: 40 B of spill
// stores): faster than 72 at every N from 4096 to 262,144 on an H200 and than the unbounded
// kernel (H100 paper case, previous version: 0.2660 against 0.2839 ms/step); docs/performance.md.
#ifndef FORCES_2D_MAXNREG
#define FORCES_2D_MAXNREG 64
#endif
#define FORCE_ENTRY(DIM, FULLB, SHIFTB, PER)                                                      \
    {                                                                                             \
        const float* x[3] = {x0, x1, x2};                                                         \
        const float* v[3] = {v0, v1, v2};                                                         \
        float* a[3] = {a0, a1, a2};                                                               \
        float* vo[3] = {vo0, vo1, vo2};                                                           \
        float* sh[3] = {sh0, sh1, sh2};                                                           \
        const float* sa[3] = {sa0, sa1, sa2};                                                     \
        forces<DIM, FULLB, SHIFTB, PER>(P, x, v, cell_start, pterm, a, vo, st, L, phase, sigma, kappa, sh, sig_out, \
                                        dsig_out, sa, tpp);                                       \
    }
extern "C" __global__ void __maxnreg__(FORCES_2D_MAXNREG) forces_2d(FORCE_ARGS) FORCE_ENTRY(2, true, false, true)
extern "C" __global__ void __maxnreg__(FORCES_2D_MAXNREG) forces_box_2d(FORCE_ARGS) FORCE_ENTRY(2, true, false, false)
// experiment switch: -DFORCES_PLAIN_BOX_2D_MAXNREG=N caps the single-phase box body in 2D
#ifdef FORCES_PLAIN_BOX_2D_MAXNREG
#define PLAIN_BOX_2D_BOUNDS __maxnreg__(FORCES_PLAIN_BOX_2D_MAXNREG)
#else
#define PLAIN_BOX_2D_BOUNDS
#endif
extern "C" __global__ void forces_plain_2d(FORCE_ARGS) FORCE_ENTRY(2, false, false, true)
extern "C" __global__ void PLAIN_BOX_2D_BOUNDS forces_plain_box_2d(FORCE_ARGS) FORCE_ENTRY(2, false, false, false)
extern "C" __global__ void forces_3d(FORCE_ARGS) FORCE_ENTRY(3, true, false, true)
extern "C" __global__ void forces_box_3d(FORCE_ARGS) FORCE_ENTRY(3, true, false, false)
// The single-phase box body in 3D is capped at FORCES_PLAIN_BOX_3D_MAXNREG = 64 registers (70
// unbounded, no spills at 64): 16.8M particles, h/dr 2 / 1.3: 283 / 703 M particle-steps/s
// against 276 / 680 unbounded (H100, same call, scripts/gpu_session13.sh).
#ifndef FORCES_PLAIN_BOX_3D_MAXNREG
#define FORCES_PLAIN_BOX_3D_MAXNREG 64
#endif
extern "C" __global__ void forces_plain_3d(FORCE_ARGS) FORCE_ENTRY(3, false, false, true)
extern "C" __global__ void __maxnreg__(FORCES_PLAIN_BOX_3D_MAXNREG) forces_plain_box_3d(FORCE_ARGS) FORCE_ENTRY(3, false, false, false)
// forces_shift_*: the single-phase body with particle shifting (the grad C sum and the shift
// write of the full body, without its phase ids and CSF)
extern "C" __global__ void forces_shift_2d(FORCE_ARGS) FORCE_ENTRY(2, false, true, true)
extern "C" __global__ void forces_shift_box_2d(FORCE_ARGS) FORCE_ENTRY(2, false, true, false)
extern "C" __global__ void forces_shift_3d(FORCE_ARGS) FORCE_ENTRY(3, false, true, true)
extern "C" __global__ void forces_shift_box_3d(FORCE_ARGS) FORCE_ENTRY(3, false, true, false)
