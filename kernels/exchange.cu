// The slab exchange of a domain decomposition (sphgpu mpi-run; src/backend/slab.rs has the host
// side and the same rule): each particle is classified against the rank's slab, the classes are
// counted per block and scanned, and the particles that go (or their copies) are written as
// records in a stable order, as are those that stay; records are appended as particles. Only the
// records cross the bus.
#include "common.cuh"

#define HALO_BIT 0x80000000u
#define SLAB_KEEP 1u
#define SLAB_LEFT 2u
#define SLAB_RIGHT 4u
#define SLAB_CLASSES 3

// Mirrors SlabCut in src/backend/slab.rs (tests/params_layout.rs checks the size).
struct SlabCut {
    double b0, b1, width;  // this rank's slab [b0, b1) along axis; the halo width (m)
    unsigned axis, mode;   // mode 0: migrate (leavers go, the halo is dropped), 1: halo copies
    int rank, left, right; // neighbour ranks, -1 = none
    unsigned nbounds;      // slab bounds (ranks + 1)
};

// The rank owning coordinate x (slab::owner): bounds[1 .. nbounds - 1) at or below x.
__device__ __forceinline__ int slab_owner(const double* bounds, unsigned nbounds, double x) {
    int o = 0;
    for (unsigned k = 1; k + 1 < nbounds; ++k) o += bounds[k] <= x;
    return o;
}

// Where a particle goes (slab::classify): KEEP, LEFT, RIGHT bits; 0 = dropped.
__device__ __forceinline__ unsigned slab_class(const SlabCut& C, const double* bounds, unsigned id, float cf) {
    bool halo = (id & HALO_BIT) != 0u;
    double c = (double)cf;
    if (C.mode == 0u) {
        if (halo) return 0u;
        int o = slab_owner(bounds, C.nbounds, c);
        if (o == C.rank) return SLAB_KEEP;
        if (o == C.left || (o < C.rank && C.left >= 0 && o != C.right)) return SLAB_LEFT;
        return SLAB_RIGHT;
    }
    if (halo) return SLAB_KEEP;
    unsigned m = SLAB_KEEP;
    if (C.left >= 0 && c - C.b0 < C.width) m |= SLAB_LEFT;
    if (C.right >= 0 && C.b1 - c <= C.width) m |= SLAB_RIGHT;
    return m;
}

// Per block, the particles of each class: counts[k * nblocks + block].
extern "C" __global__ void slab_count(const SlabCut C, const double* bounds, const float* xa, const unsigned* id,
                                      unsigned n, unsigned* counts) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned m = i < n ? slab_class(C, bounds, id[i], xa[i]) : 0u;
#pragma unroll
    for (int k = 0; k < SLAB_CLASSES; ++k) {
        unsigned c = __syncthreads_count((m >> k) & 1u);
        if (threadIdx.x == 0) counts[k * gridDim.x + blockIdx.x] = c;
    }
}

// One block: exclusive scan of each class's block counts into offsets (the counts are zeroed);
// totals[k] = particles of class k.
extern "C" __global__ void slab_scan(unsigned* counts, unsigned nblocks, unsigned* offsets, unsigned* totals) {
    __shared__ unsigned warp_sums[32];
    for (int k = 0; k < SLAB_CLASSES; ++k) {
        unsigned t = scan_range(counts + k * nblocks, 0, nblocks, offsets + k * nblocks, 0u, warp_sums);
        if (threadIdx.x == 0) totals[k] = t;
    }
}

// Record of particle i: id, phase, position, velocity, acceleration, shift, position remainder
// (slab::record_len; the last two only where the scene has them).
template <int D>
__device__ __forceinline__ void put_record(unsigned* r, unsigned i, const float* const* x, const float* const* v,
                                           const float* const* a, const unsigned* id, const unsigned* phase,
                                           const float* const* shift, const float* const* carry) {
    r[0] = id[i];
    r[1] = phase ? phase[i] : 0u;
    unsigned co = 2 + (shift[0] ? 4 : 3) * D;
#pragma unroll
    for (int k = 0; k < D; ++k) {
        r[2 + k] = __float_as_uint(x[k][i]);
        r[2 + D + k] = __float_as_uint(v[k][i]);
        r[2 + 2 * D + k] = __float_as_uint(a[k][i]);
        if (shift[0]) r[2 + 3 * D + k] = __float_as_uint(shift[k][i]);
        if (carry[0]) r[co + k] = __float_as_uint(carry[k][i]);
    }
}

// Write the records of each class at its scanned offset plus the particle's rank within its block
// (stable): out[0] the kept particles (null: not written), out[1] / out[2] the left / right ones.
template <int D>
__device__ void slab_pack(const SlabCut& C, const double* bounds, unsigned n, const unsigned* offsets,
                          const float* const* x, const float* const* v, const float* const* a, const unsigned* id,
                          const unsigned* phase, const float* const* shift, const float* const* carry,
                          unsigned* const* out, unsigned rl) {
    __shared__ unsigned warp_sums[32];
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned m = i < n ? slab_class(C, bounds, id[i], x[C.axis][i]) : 0u;
#pragma unroll
    for (int k = 0; k < SLAB_CLASSES; ++k) {
        unsigned flag = (m >> k) & 1u, total;
        unsigned rank = block_scan_excl(flag, warp_sums, &total);
        if (flag && out[k]) {
            unsigned dst = offsets[k * gridDim.x + blockIdx.x] + rank;
            put_record<D>(out[k] + (size_t)dst * rl, i, x, v, a, id, phase, shift, carry);
        }
    }
}

// Particles offset .. offset + count from records; with `halo` their ids get HALO_BIT.
template <int D>
__device__ void slab_unpack(const unsigned* rec, unsigned count, unsigned offset, unsigned halo, unsigned rl,
                            float* const* x, float* const* v, float* const* a, unsigned* id, unsigned* phase,
                            float* const* shift, float* const* carry) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= count) return;
    unsigned co = 2 + (shift[0] ? 4 : 3) * D;
    const unsigned* r = rec + (size_t)i * rl;
    unsigned j = offset + i;
    id[j] = halo ? (r[0] | HALO_BIT) : r[0];
    if (phase) phase[j] = r[1];
#pragma unroll
    for (int k = 0; k < D; ++k) {
        x[k][j] = __uint_as_float(r[2 + k]);
        v[k][j] = __uint_as_float(r[2 + D + k]);
        a[k][j] = __uint_as_float(r[2 + 2 * D + k]);
        if (shift[0]) shift[k][j] = __uint_as_float(r[2 + 3 * D + k]);
        if (carry[0]) carry[k][j] = __uint_as_float(r[co + k]);
    }
}

// Largest |v|^2 and |a|^2 of the particles that are not halo copies, as float bits in out[0..2]
// (zeroed by the host; non-negative floats order as their bits).
template <int D>
__device__ void own_maxima(unsigned n, const float* const* v, const float* const* a, const unsigned* id,
                           unsigned* out) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    float u2 = 0.0f, a2 = 0.0f;
    if (i < n && !(id[i] & HALO_BIT)) {
#pragma unroll
        for (int k = 0; k < D; ++k) {
            u2 += v[k][i] * v[k][i];
            a2 += a[k][i] * a[k][i];
        }
    }
#pragma unroll
    for (int off = 16; off > 0; off >>= 1) {
        u2 = fmaxf(u2, __shfl_xor_sync(SPH_FULL_MASK, u2, off));
        a2 = fmaxf(a2, __shfl_xor_sync(SPH_FULL_MASK, a2, off));
    }
    if ((threadIdx.x & 31u) == 0) {
        atomicMax(&out[0], __float_as_uint(u2));
        atomicMax(&out[1], __float_as_uint(a2));
    }
}

#define SLAB_FIELDS                                                                                             \
    float *x0, float *x1, float *x2, float *v0, float *v1, float *v2, float *a0, float *a1, float *a2,         \
        unsigned *id, unsigned *phase, float *s0, float *s1, float *s2, float *c0, float *c1, float *c2
#define SLAB_ARRAYS                        \
    float* x[3] = {x0, x1, x2};            \
    float* v[3] = {v0, v1, v2};            \
    float* a[3] = {a0, a1, a2};            \
    float* sh[3] = {s0, s1, s2};           \
    float* cr[3] = {c0, c1, c2};

#define SLAB_PACK_ARGS                                                                                 \
    const SlabCut C, const double *bounds, unsigned n, const unsigned *offsets, SLAB_FIELDS, unsigned *keep, \
        unsigned *left, unsigned *right, unsigned rl
#define SLAB_PACK(DIM)                                                          \
    {                                                                           \
        SLAB_ARRAYS                                                             \
        unsigned* out[3] = {keep, left, right};                                 \
        slab_pack<DIM>(C, bounds, n, offsets, x, v, a, id, phase, sh, cr, out, rl); \
    }
extern "C" __global__ void slab_pack_2d(SLAB_PACK_ARGS) SLAB_PACK(2)
extern "C" __global__ void slab_pack_3d(SLAB_PACK_ARGS) SLAB_PACK(3)

#define SLAB_UNPACK_ARGS const unsigned *rec, unsigned count, unsigned offset, unsigned halo, unsigned rl, SLAB_FIELDS
#define SLAB_UNPACK(DIM)                                                  \
    {                                                                     \
        SLAB_ARRAYS                                                       \
        slab_unpack<DIM>(rec, count, offset, halo, rl, x, v, a, id, phase, sh, cr); \
    }
extern "C" __global__ void slab_unpack_2d(SLAB_UNPACK_ARGS) SLAB_UNPACK(2)
extern "C" __global__ void slab_unpack_3d(SLAB_UNPACK_ARGS) SLAB_UNPACK(3)

#define OWN_MAXIMA_ARGS unsigned n, SLAB_FIELDS, unsigned *out
#define OWN_MAXIMA(DIM)                    \
    {                                      \
        float* v[3] = {v0, v1, v2};        \
        float* a[3] = {a0, a1, a2};        \
        own_maxima<DIM>(n, v, a, id, out); \
    }
extern "C" __global__ void own_maxima_2d(OWN_MAXIMA_ARGS) OWN_MAXIMA(2)
extern "C" __global__ void own_maxima_3d(OWN_MAXIMA_ARGS) OWN_MAXIMA(3)
