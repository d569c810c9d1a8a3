// Neighbour grid: a stable LSD radix sort of (cell hash, particle index) pairs, 4 bits a pass,
// then cell offsets and the reorder of the particle arrays into cell order.
#include "common.cuh"

// Tile histogram of one digit (see tile_rank in common.cuh); with fuse_scan the last tile also
// scans the table. The first pass's histogram comes from kick_drift.
extern "C" __global__ void radix_count(const unsigned* keys, unsigned n, unsigned shift, unsigned* hist, unsigned m,
                                       unsigned fuse_scan, unsigned* tiles_done) {
    __shared__ unsigned warp_cnt[MAX_WARPS][RADIX];
    __shared__ unsigned tile_count[RADIX];
    __shared__ unsigned part[1024];
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned digit = i < n ? (keys[i] >> shift) & (RADIX - 1) : RADIX;
    tile_rank(digit, warp_cnt, tile_count);
    tile_histogram_out(tile_count, hist, m, fuse_scan, tiles_done, part);
}

// Exclusive scan of the m counts by one block of up to 1024 threads (large tables).
extern "C" __global__ void radix_scan(unsigned* hist, unsigned m) {
    __shared__ unsigned part[1024];
    block_exclusive_scan(hist, m, part);
}

// Scatter each (key, value) to its stable position.
extern "C" __global__ void radix_scatter(const unsigned* keys, const unsigned* vals, unsigned n, unsigned shift,
                                         const unsigned* hist, unsigned* keys_out, unsigned* vals_out) {
    __shared__ unsigned warp_cnt[MAX_WARPS][RADIX];
    __shared__ unsigned tile_count[RADIX];
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    unsigned key = i < n ? keys[i] : 0u;
    unsigned digit = i < n ? (key >> shift) & (RADIX - 1) : RADIX;
    unsigned rank = tile_rank(digit, warp_cnt, tile_count);
    if (i < n) {
        unsigned dst = hist[digit * gridDim.x + blockIdx.x] + rank;
        keys_out[dst] = key;
        vals_out[dst] = vals[i];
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
                                    const unsigned* ph_in, unsigned* ph_out) {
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
}

#define CRR_ARGS                                                                                                   \
    const Params P, const unsigned *hash, const unsigned *perm, unsigned *cell_start, const float *xi0,              \
        const float *xi1, const float *xi2, float *xo0, float *xo1, float *xo2, const float *vi0, const float *vi1, \
        const float *vi2, float *vo0, float *vo1, float *vo2, const unsigned *id_in, unsigned *id_out, \
        const unsigned *ph_in, unsigned *ph_out

extern "C" __global__ void cell_ranges_reorder_2d(CRR_ARGS) {
    const float* xi[3] = {xi0, xi1, xi2};
    float* xo[3] = {xo0, xo1, xo2};
    const float* vi[3] = {vi0, vi1, vi2};
    float* vo[3] = {vo0, vo1, vo2};
    cell_ranges_reorder<2>(P, hash, perm, cell_start, xi, xo, vi, vo, id_in, id_out, ph_in, ph_out);
}
extern "C" __global__ void cell_ranges_reorder_3d(CRR_ARGS) {
    const float* xi[3] = {xi0, xi1, xi2};
    float* xo[3] = {xo0, xo1, xo2};
    const float* vi[3] = {vi0, vi1, vi2};
    float* vo[3] = {vo0, vo1, vo2};
    cell_ranges_reorder<3>(P, hash, perm, cell_start, xi, xo, vi, vo, id_in, id_out, ph_in, ph_out);
}
