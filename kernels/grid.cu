// Neighbour grid: a stable counting sort of (cell hash, particle index) pairs by cell (counts,
// scan, bucket scatter, rank within the cell), then the paper's cell-range kernel and the reorder
// of the particle arrays into cell order.
#include "common.cuh"

// Cell counts -> bucket offsets. The counts come from kick_drift (one warp-aggregated atomic per
// run of equal keys in a warp); for small grids its last block already scanned them.
// Per-tile sums of the m counts (tiles of CELL_TILE cells, 1024 threads a block).
extern "C" __global__ void cell_tile_sums(const unsigned* count, unsigned m, unsigned* tile_sums) {
    __shared__ unsigned warp_sums[32];
    unsigned lo = blockIdx.x * CELL_TILE, hi = min(lo + CELL_TILE, m);
    unsigned s = 0;
    for (unsigned c = lo + threadIdx.x; c < hi; c += blockDim.x) s += count[c];
    unsigned total;
    block_scan_excl(s, warp_sums, &total);
    if (threadIdx.x == 0) tile_sums[blockIdx.x] = total;
}

// Exclusive scan of each tile, offset by the sum of the tiles before it (every block reduces the
// tile sums itself: no third launch); the counts are zeroed for the next step.
extern "C" __global__ void cell_scan_apply(unsigned* count, unsigned m, const unsigned* tile_sums,
                                           unsigned* offsets) {
    __shared__ unsigned warp_sums[32];
    unsigned s = 0;
    for (unsigned t = threadIdx.x; t < blockIdx.x; t += blockDim.x) s += tile_sums[t];
    unsigned prefix;
    block_scan_excl(s, warp_sums, &prefix);
    unsigned lo = blockIdx.x * CELL_TILE, hi = min(lo + CELL_TILE, m);
    scan_range(count, lo, hi, offsets, prefix, warp_sums);
}

// Bucket scatter: particle i goes to offsets[key] + its slot (slot order within a cell depends
// on atomic timing; cell_rank makes the result deterministic).
extern "C" __global__ void cell_scatter(const unsigned* keys, const unsigned* slots, unsigned n,
                                        const unsigned* offsets, unsigned* bucket) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i < n) bucket[offsets[keys[i]] + slots[i]] = i;
}

// Stable order within each cell: particle i's rank among the indices in its bucket is the count
// of smaller ones (cells hold ~5-60 particles). The result equals a stable sort by (cell, index):
// sorted[k] = key, perm[k] = index, whatever order the atomics ran in.
__device__ __forceinline__ unsigned rank_in_cell(unsigned i, unsigned key, const unsigned* offsets,
                                                 const unsigned* bucket) {
    unsigned b = offsets[key], e = offsets[key + 1];
    unsigned r = 0;
    for (unsigned q = b; q < e; ++q) r += bucket[q] < i;
    return b + r;
}

extern "C" __global__ void cell_rank(const unsigned* keys, unsigned n, const unsigned* offsets,
                                     const unsigned* bucket, unsigned* sorted, unsigned* perm) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    unsigned key = keys[i];
    unsigned dst = rank_in_cell(i, key, offsets, bucket);
    sorted[dst] = key;
    perm[dst] = i;
}

// Continuity density (density = "continuity"; null pointers otherwise): the reorder also carries
// sigma into the new order (the force pass corrects it there) and writes the pressure of the
// predicted sigma* = sigma + dt dsig, which the force pass reads (no density pass). With
// shifting it also carries the shift the drift just applied (sh_in, old order) into sh_out (new
// order), whose density change the force pass adds; sh_in[0] is null otherwise.
struct Continuity {
    const float* sg_in;
    const float* ds_in;
    float* sg_out;
    float* pres;
    float2* pterm;
    const StepState* st;
    const float* sh_in[3];
    float* sh_out[3];
};

template <int D>
__device__ __forceinline__ void continuity_reorder(const Params& P, const Continuity& C, unsigned src, unsigned dst) {
    float sg = C.sg_in[src], ds = C.ds_in[src];
    C.sg_out[dst] = sg;
    write_pressure(P, 0u, sg + (float)C.st->dt * ds, dst, C.pres, C.pterm);
    if (C.sh_in[0]) {
#pragma unroll
        for (int k = 0; k < D; ++k) C.sh_out[k][dst] = C.sh_in[k][src];
    }
}

// Compensated drift (particles.position_carry; null pointers otherwise): the position remainders
// into the new order with the positions.
struct Carry {
    const float* in[3];
    float* out[3];
};

template <int D>
__device__ __forceinline__ void carry_reorder(const Carry& R, unsigned src, unsigned dst) {
    if (R.in[0]) {
#pragma unroll
        for (int k = 0; k < D; ++k) R.out[k][dst] = R.in[k][src];
    }
}

// The paper's cell-range kernel, with CSR offsets: each thread stages its sorted hash in shared
// memory, thread 0 also the previous block's last hash; thread i then writes cell_start[c] = i
// for every cell c in (hash[i-1], hash[i]] (empty cells included, so no clearing pass), and the
// last thread closes the table. Fused with the gather of the particle arrays into cell order.
template <int D>
__device__ void cell_ranges_reorder(const Params P, const unsigned* hash, const unsigned* perm, unsigned* cell_start,
                                    const float* const* xin, float* const* xout, const float* const* vin,
                                    float* const* vout, const unsigned* id_in, unsigned* id_out,
                                    const unsigned* ph_in, unsigned* ph_out, const Continuity& C, const Carry& R) {
    extern __shared__ unsigned sh_hash[];  // blockDim.x + 1 entries
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned n = P.n;
    if (i < n) {
        sh_hash[threadIdx.x + 1] = hash[i];
        if (threadIdx.x == 0) sh_hash[0] = i > 0 ? hash[i - 1] : 0u;
    }
    __syncthreads();
    if (i >= n) return;
    unsigned cur = sh_hash[threadIdx.x + 1];
    unsigned first = i == 0 ? 0u : sh_hash[threadIdx.x] + 1u;
    for (unsigned c = first; c <= cur; ++c) cell_start[c] = i;
    if (i == n - 1)
        for (unsigned c = cur + 1; c <= P.ncell_total; ++c) cell_start[c] = n;
    unsigned j = perm[i];
#pragma unroll
    for (int k = 0; k < D; ++k) {
        xout[k][i] = xin[k][j];
        vout[k][i] = vin[k][j];
    }
    id_out[i] = id_in[j];
    if (ph_in) ph_out[i] = ph_in[j];  // multiphase scenes only
    if (C.sg_in) continuity_reorder<D>(P, C, j, i);
    carry_reorder<D>(R, j, i);
}

// The alternative to the paper's kernel: the scan's offsets already are the cell table, so each
// particle ranks itself in its cell (as cell_rank) and scatters its own fields to that slot (the
// old order is nearly the new one, so the writes stay close to coalesced). One launch fewer.
template <int D>
__device__ void cell_rank_reorder(const Params P, const unsigned* keys, const unsigned* offsets,
                                  const unsigned* bucket, const float* const* xin, float* const* xout,
                                  const float* const* vin, float* const* vout, const unsigned* id_in,
                                  unsigned* id_out, const unsigned* ph_in, unsigned* ph_out, const Continuity& C,
                                  const Carry& R) {
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= P.n) return;
    unsigned dst = rank_in_cell(i, keys[i], offsets, bucket);
#pragma unroll
    for (int k = 0; k < D; ++k) {
        xout[k][dst] = xin[k][i];
        vout[k][dst] = vin[k][i];
    }
    id_out[dst] = id_in[i];
    if (ph_in) ph_out[dst] = ph_in[i];
    if (C.sg_in) continuity_reorder<D>(P, C, i, dst);
    carry_reorder<D>(R, i, dst);
}

// The continuity density's arrays (all null with the summation density; the shifts also without
// shifting).
#define CONT_ARGS                                                                                          \
    const float *sg_in, const float *ds_in, float *sg_out, float *pres, float2 *pterm, const StepState *st, \
        const float *shi0, const float *shi1, const float *shi2, float *sho0, float *sho1, float *sho2,     \
        const float *ci0, const float *ci1, const float *ci2, float *co0, float *co1, float *co2

// The component pointers of a reorder's arguments as arrays (the _2d/_3d entry points).
#define REORDER_ARRAYS                                    \
    const float* xi[3] = {xi0, xi1, xi2};                 \
    float* xo[3] = {xo0, xo1, xo2};                       \
    const float* vi[3] = {vi0, vi1, vi2};                 \
    float* vo[3] = {vo0, vo1, vo2};                       \
    Continuity C = {sg_in, ds_in, sg_out, pres, pterm, st, {shi0, shi1, shi2}, {sho0, sho1, sho2}}; \
    Carry R = {{ci0, ci1, ci2}, {co0, co1, co2}};

#define CRO_ARGS                                                                                                   \
    const Params P, const unsigned *keys, const unsigned *offsets, const unsigned *bucket, const float *xi0,       \
        const float *xi1, const float *xi2, float *xo0, float *xo1, float *xo2, const float *vi0, const float *vi1, \
        const float *vi2, float *vo0, float *vo1, float *vo2, const unsigned *id_in, unsigned *id_out,           \
        const unsigned *ph_in, unsigned *ph_out, CONT_ARGS

extern "C" __global__ void cell_rank_reorder_2d(CRO_ARGS) {
    REORDER_ARRAYS
    cell_rank_reorder<2>(P, keys, offsets, bucket, xi, xo, vi, vo, id_in, id_out, ph_in, ph_out, C, R);
}
extern "C" __global__ void cell_rank_reorder_3d(CRO_ARGS) {
    REORDER_ARRAYS
    cell_rank_reorder<3>(P, keys, offsets, bucket, xi, xo, vi, vo, id_in, id_out, ph_in, ph_out, C, R);
}

#define CRR_ARGS                                                                                                   \
    const Params P, const unsigned *hash, const unsigned *perm, unsigned *cell_start, const float *xi0,              \
        const float *xi1, const float *xi2, float *xo0, float *xo1, float *xo2, const float *vi0, const float *vi1, \
        const float *vi2, float *vo0, float *vo1, float *vo2, const unsigned *id_in, unsigned *id_out, \
        const unsigned *ph_in, unsigned *ph_out, CONT_ARGS

extern "C" __global__ void cell_ranges_reorder_2d(CRR_ARGS) {
    REORDER_ARRAYS
    cell_ranges_reorder<2>(P, hash, perm, cell_start, xi, xo, vi, vo, id_in, id_out, ph_in, ph_out, C, R);
}
extern "C" __global__ void cell_ranges_reorder_3d(CRR_ARGS) {
    REORDER_ARRAYS
    cell_ranges_reorder<3>(P, hash, perm, cell_start, xi, xo, vi, vo, id_in, id_out, ph_in, ph_out, C, R);
}
