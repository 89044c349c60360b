// mpirl/nn/detail/sgemm.hpp
// Single-precision matrix products with AVX-512 and AVX2+FMA kernels chosen
// at run time, so the default -O3 build (x86-64 baseline: SSE2) still uses
// the vector units the machine has; Eigen is the fallback everywhere else.
//
// C (m x n) = op(A) op(B)  or  C += op(A) op(B), column-major, with
//   op(A)(i, p) = ta ? A[p + i*lda] : A[i + p*lda]
//   op(B)(p, j) = tb ? B[j + p*ldb] : B[p + j*ldb].
// Every C entry is accumulated in one fixed order, c = fma(a_p, b_p, c) for
// p = 0..k-1, starting from 0 (or from C when accumulating), in every kernel
// and for every blocking (one exception: products with n < 4 and m <= 8 use
// four interleaved partial sums, see gemv_small), so the AVX-512 and AVX2
// paths give bit-identical results and a run is reproducible on any x86-64
// CPU with FMA. (The Eigen
// fallback, used on CPUs without AVX2+FMA or with MPIRL_NN_NO_SIMD_DISPATCH
// or EIGEN_USE_BLAS defined, rounds differently.)
//
// Structure (after the BLIS design of Van Zee & van de Geijn, 2015; the code
// is our own): op(A) is packed into MR x KC panels (zero-padded rows, so
// power-of-two leading dimensions cannot thrash L1 sets); B is read in place
// by broadcasts; a register tile of MR x NR accumulators runs over the
// panel. Narrow products (n < 4, e.g. acting at batch 1) skip packing and run
// a matrix-vector kernel with 8 vector accumulators per column.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <utility>

#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/simd.hpp"

// With EIGEN_USE_BLAS (CMake option MPIRL_USE_BLAS) products go to the BLAS
// through Eigen instead, so that build measures the BLAS.
#if defined(MPIRL_NN_SIMD_DISPATCH) && !defined(EIGEN_USE_BLAS)
#define MPIRL_NN_SGEMM_KERNELS 1
#endif

namespace mpirl::nn::detail {

struct SgemmArgs {
    bool ta = false, tb = false;
    Index m = 0, n = 0, k = 0;
    const float* a = nullptr;
    Index lda = 0;
    const float* b = nullptr;
    Index ldb = 0;
    float* c = nullptr;
    Index ldc = 0;
    bool accumulate = false;
};

/// Reference path through Eigen (also the fallback).
inline void sgemm_eigen(const SgemmArgs& g) {
    using Stride = Eigen::OuterStride<>;
    using CMap = Eigen::Map<const MatrixF, 0, Stride>;
    Eigen::Map<MatrixF, 0, Stride> c(g.c, g.m, g.n, Stride(g.ldc));
    if (g.k == 0) {
        if (!g.accumulate) c.setZero();
        return;
    }
    const CMap a(g.a, g.ta ? g.k : g.m, g.ta ? g.m : g.k, Stride(g.lda));
    const CMap b(g.b, g.tb ? g.n : g.k, g.tb ? g.k : g.n, Stride(g.ldb));
    auto run = [&](const auto& pa, const auto& pb) {
        if (g.accumulate)
            c.noalias() += pa * pb;
        else
            c.noalias() = pa * pb;
    };
    if (g.ta && g.tb) run(a.transpose(), b.transpose());
    else if (g.ta) run(a.transpose(), b);
    else if (g.tb) run(a, b.transpose());
    else run(a, b);
}

#ifdef MPIRL_NN_SGEMM_KERNELS

// Blocking: a packed MR x KC panel of A (16 KB at MR = 32) and the KC x NR
// strip of B it meets stay in L1; a KC x NC block of B (256 KB) in L2.
inline constexpr Index kSgemmKC = 128;
inline constexpr Index kSgemmNC = 512;
inline constexpr Index kSgemmSmallN = 4;  // below: matrix-vector path, no packing

#define MPIRL_NN_TARGET_AVX2 __attribute__((target("avx2,fma")))

/// Packs rows [i0, i0 + rows) and depth [p0, p0 + kc) of op(A) = A^T into
/// `dst` as kc groups of MR contiguous values, zero-padding rows..MR.
/// Shared by both families: 8 x 8 blocks
/// go through registers (rows of op(A) are contiguous in memory, the panel
/// wants them interleaved), the ragged edges element by element.
template <int MR>
MPIRL_NN_TARGET_AVX2 inline void sgemm_pack_a_transposed(float* dst, const SgemmArgs& g, Index i0, Index p0,
                                                         Index rows, Index kc) {
    const Index rows8 = rows - rows % 8, kc8 = kc - kc % 8;
    for (Index i = 0; i < rows8; i += 8) {
        const float* src = g.a + p0 + (i0 + i) * g.lda;
        for (Index p = 0; p < kc8; p += 8) {
            __m256 r[8];
            for (int q = 0; q < 8; ++q) r[q] = _mm256_loadu_ps(src + q * g.lda + p);
            const __m256 t0 = _mm256_unpacklo_ps(r[0], r[1]), t1 = _mm256_unpackhi_ps(r[0], r[1]);
            const __m256 t2 = _mm256_unpacklo_ps(r[2], r[3]), t3 = _mm256_unpackhi_ps(r[2], r[3]);
            const __m256 t4 = _mm256_unpacklo_ps(r[4], r[5]), t5 = _mm256_unpackhi_ps(r[4], r[5]);
            const __m256 t6 = _mm256_unpacklo_ps(r[6], r[7]), t7 = _mm256_unpackhi_ps(r[6], r[7]);
            const __m256 u0 = _mm256_shuffle_ps(t0, t2, 0x44), u1 = _mm256_shuffle_ps(t0, t2, 0xEE);
            const __m256 u2 = _mm256_shuffle_ps(t1, t3, 0x44), u3 = _mm256_shuffle_ps(t1, t3, 0xEE);
            const __m256 u4 = _mm256_shuffle_ps(t4, t6, 0x44), u5 = _mm256_shuffle_ps(t4, t6, 0xEE);
            const __m256 u6 = _mm256_shuffle_ps(t5, t7, 0x44), u7 = _mm256_shuffle_ps(t5, t7, 0xEE);
            float* d = dst + p * MR + i;
            _mm256_storeu_ps(d + 0 * MR, _mm256_permute2f128_ps(u0, u4, 0x20));
            _mm256_storeu_ps(d + 1 * MR, _mm256_permute2f128_ps(u1, u5, 0x20));
            _mm256_storeu_ps(d + 2 * MR, _mm256_permute2f128_ps(u2, u6, 0x20));
            _mm256_storeu_ps(d + 3 * MR, _mm256_permute2f128_ps(u3, u7, 0x20));
            _mm256_storeu_ps(d + 4 * MR, _mm256_permute2f128_ps(u0, u4, 0x31));
            _mm256_storeu_ps(d + 5 * MR, _mm256_permute2f128_ps(u1, u5, 0x31));
            _mm256_storeu_ps(d + 6 * MR, _mm256_permute2f128_ps(u2, u6, 0x31));
            _mm256_storeu_ps(d + 7 * MR, _mm256_permute2f128_ps(u3, u7, 0x31));
        }
        for (Index q = 0; q < 8; ++q)
            for (Index p = kc8; p < kc; ++p) dst[p * MR + i + q] = src[q * g.lda + p];
    }
    for (Index i = rows8; i < rows; ++i) {
        const float* src = g.a + p0 + (i0 + i) * g.lda;
        for (Index p = 0; p < kc; ++p) dst[p * MR + i] = src[p];
    }
    for (Index p = 0; p < kc; ++p)
        for (Index i = rows; i < MR; ++i) dst[p * MR + i] = 0.0f;
}

// ---------------------------------------------------------------- AVX-512
#define MPIRL_NN_TARGET_AVX512 __attribute__((target("avx512f,fma")))

struct SgemmAvx512 {
    static constexpr int MR = 32;  // two zmm registers of 16 floats
    static constexpr int NR = 12;  // 24 accumulators + 2 A + 1 B of 32 registers

    MPIRL_NN_TARGET_AVX512 static __mmask16 mask(Index valid) {
        return valid >= 16 ? static_cast<__mmask16>(0xFFFF)
                           : static_cast<__mmask16>((1u << static_cast<unsigned>(std::max<Index>(valid, 0))) - 1u);
    }

    MPIRL_NN_TARGET_AVX512 static void pack_a(float* dst, const SgemmArgs& g, Index i0, Index p0, Index rows,
                                              Index kc) {
        if (g.ta) return sgemm_pack_a_transposed<MR>(dst, g, i0, p0, rows, kc);
        const __mmask16 m0 = mask(rows), m1 = mask(rows - 16);
        for (Index p = 0; p < kc; ++p) {
            const float* src = g.a + i0 + (p0 + p) * g.lda;
            _mm512_store_ps(dst + p * MR, _mm512_maskz_loadu_ps(m0, src));
            _mm512_store_ps(dst + p * MR + 16, _mm512_maskz_loadu_ps(m1, src + 16));
        }
    }

    /// C[0:rows, 0:NC] (+)= Apanel (MR x kc) * op(B)[p0:p0+kc, 0:NC].
    template <int NC, bool TB>
    MPIRL_NN_TARGET_AVX512 static void tile(Index kc, const float* ap, const float* b, Index ldb, float* c, Index ldc,
                                           Index rows, bool acc) {
        const __mmask16 m0 = mask(rows), m1 = mask(rows - 16);
        __m512 c0[NC], c1[NC];
#pragma GCC unroll 12
        for (int j = 0; j < NC; ++j) {
            if (acc) {
                c0[j] = _mm512_maskz_loadu_ps(m0, c + j * ldc);
                c1[j] = _mm512_maskz_loadu_ps(m1, c + j * ldc + 16);
            } else {
                c0[j] = _mm512_setzero_ps();
                c1[j] = _mm512_setzero_ps();
            }
        }
        for (Index p = 0; p < kc; ++p) {
            const __m512 a0 = _mm512_load_ps(ap + p * MR);
            const __m512 a1 = _mm512_load_ps(ap + p * MR + 16);
#pragma GCC unroll 12
            for (int j = 0; j < NC; ++j) {
                const __m512 bj = _mm512_set1_ps(TB ? b[p * ldb + j] : b[p + j * ldb]);
                c0[j] = _mm512_fmadd_ps(a0, bj, c0[j]);
                c1[j] = _mm512_fmadd_ps(a1, bj, c1[j]);
            }
        }
#pragma GCC unroll 12
        for (int j = 0; j < NC; ++j) {
            _mm512_mask_storeu_ps(c + j * ldc, m0, c0[j]);
            _mm512_mask_storeu_ps(c + j * ldc + 16, m1, c1[j]);
        }
    }

    /// Accumulator vectors per row in small_m: M * NJV <= 24 registers.
    static constexpr int small_m_vectors(int m) { return m <= 6 ? 4 : 3; }

    /// C[0:M, j0:j0+cols] (+)= op(A)[0:M, :] op(B)[:, j0:j0+cols] for M <= 8
    /// rows (an output layer), vectorised along j instead of i, which the
    /// MR = 32 tile would fill to a quarter at best. Same fma order per entry.
    template <int M>
    MPIRL_NN_TARGET_AVX512 static void small_m(const SgemmArgs& g, Index j0, Index cols) {
        constexpr int NJV = small_m_vectors(M), JB = 16 * NJV;
        __mmask16 mk[NJV];
        #pragma GCC unroll 8
        for (int v = 0; v < NJV; ++v) mk[v] = mask(cols - 16 * v);
        alignas(64) float tmp[M * JB];
        __m512 s[M][NJV];
        if (g.accumulate)
            #pragma GCC unroll 8
            for (int i = 0; i < M; ++i)
                for (Index jj = 0; jj < cols; ++jj) tmp[i * JB + jj] = g.c[i + (j0 + jj) * g.ldc];
        #pragma GCC unroll 8
        for (int i = 0; i < M; ++i)
            #pragma GCC unroll 8
            for (int v = 0; v < NJV; ++v)
                s[i][v] = g.accumulate ? _mm512_maskz_loadu_ps(mk[v], tmp + i * JB + 16 * v) : _mm512_setzero_ps();
        // (Two copies of the inner loop rather than a lambda: a lambda that
        // captures s by reference keeps the accumulators in memory.)
        if (g.tb) {
            for (Index p = 0; p < g.k; ++p) {
                __m512 bv[NJV];
                #pragma GCC unroll 8
                for (int v = 0; v < NJV; ++v) bv[v] = _mm512_maskz_loadu_ps(mk[v], g.b + j0 + p * g.ldb + 16 * v);
                #pragma GCC unroll 8
                for (int i = 0; i < M; ++i) {
                    const __m512 ai = _mm512_set1_ps(g.a[i + p * g.lda]);
                    #pragma GCC unroll 8
                    for (int v = 0; v < NJV; ++v) s[i][v] = _mm512_fmadd_ps(ai, bv[v], s[i][v]);
                }
            }
        } else {
            // op(B) columns are contiguous in p: transpose kc x cols blocks first.
            alignas(64) float bt[kSgemmKC * JB];
            SgemmArgs src = g;
            src.a = g.b;
            src.lda = g.ldb;
            for (Index pc = 0; pc < g.k; pc += kSgemmKC) {
                const Index kc = std::min(kSgemmKC, g.k - pc);
                sgemm_pack_a_transposed<JB>(bt, src, j0, pc, cols, kc);
                for (Index q = 0; q < kc; ++q) {
                    __m512 bv[NJV];
                    #pragma GCC unroll 8
                    for (int v = 0; v < NJV; ++v) bv[v] = _mm512_load_ps(bt + q * JB + 16 * v);
                    #pragma GCC unroll 8
                    for (int i = 0; i < M; ++i) {
                        const __m512 ai = _mm512_set1_ps(g.a[i + (pc + q) * g.lda]);
                        #pragma GCC unroll 8
                        for (int v = 0; v < NJV; ++v) s[i][v] = _mm512_fmadd_ps(ai, bv[v], s[i][v]);
                    }
                }
            }
        }
        #pragma GCC unroll 8
        for (int i = 0; i < M; ++i)
            #pragma GCC unroll 8
            for (int v = 0; v < NJV; ++v) _mm512_store_ps(tmp + i * JB + 16 * v, s[i][v]);
        #pragma GCC unroll 8
        for (int i = 0; i < M; ++i)
            for (Index jj = 0; jj < cols; ++jj) g.c[i + (j0 + jj) * g.ldc] = tmp[i * JB + jj];
    }

    static constexpr Index small_m_block(Index m) { return 16 * small_m_vectors(static_cast<int>(m)); }

    /// Rows per matrix-vector block: 16 registers cover a 256-row column, so
    /// A streams through memory in order (the prefetcher's best case).
    static constexpr int kGemvVectors = 16;

    /// c[0:rows] (+)= A[0:rows, 0:k] x for unpacked column-major A (rows <= 16 * NV),
    /// x[p] = xb[p * xs]; NV independent accumulators hide the FMA latency.
    template <int NV>
    MPIRL_NN_TARGET_AVX512 static void gemv_block(Index k, const float* a, Index lda, const float* xb, Index xs,
                                                 float* c, Index rows, bool acc) {
        // Only the last vector can be partial: one mask, so none spills
        // (there are 8 mask registers).
        const __mmask16 last = mask(rows - 16 * (NV - 1));
        __m512 s[NV];
#pragma GCC unroll 16
        for (int v = 0; v < NV - 1; ++v) s[v] = acc ? _mm512_loadu_ps(c + 16 * v) : _mm512_setzero_ps();
        s[NV - 1] = acc ? _mm512_maskz_loadu_ps(last, c + 16 * (NV - 1)) : _mm512_setzero_ps();
        for (Index p = 0; p < k; ++p) {
            const __m512 x = _mm512_set1_ps(xb[p * xs]);
            const float* col = a + p * lda;
#pragma GCC unroll 16
            for (int v = 0; v < NV - 1; ++v) s[v] = _mm512_fmadd_ps(_mm512_loadu_ps(col + 16 * v), x, s[v]);
            s[NV - 1] = _mm512_fmadd_ps(_mm512_maskz_loadu_ps(last, col + 16 * (NV - 1)), x, s[NV - 1]);
        }
#pragma GCC unroll 16
        for (int v = 0; v < NV - 1; ++v) _mm512_storeu_ps(c + 16 * v, s[v]);
        _mm512_mask_storeu_ps(c + 16 * (NV - 1), last, s[NV - 1]);
    }
};

// ---------------------------------------------------------------- AVX2 + FMA

struct SgemmAvx2 {
    static constexpr int MR = 16;  // two ymm registers of 8 floats
    static constexpr int NR = 6;   // 12 accumulators + 2 A + 1 B of 16 registers

    MPIRL_NN_TARGET_AVX2 static __m256i mask(Index valid) {
        const int v = static_cast<int>(std::clamp<Index>(valid, 0, 8));
        const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        return _mm256_cmpgt_epi32(_mm256_set1_epi32(v), lane);
    }

    MPIRL_NN_TARGET_AVX2 static void pack_a(float* dst, const SgemmArgs& g, Index i0, Index p0, Index rows,
                                            Index kc) {
        if (g.ta) return sgemm_pack_a_transposed<MR>(dst, g, i0, p0, rows, kc);
        const __m256i m0 = mask(rows), m1 = mask(rows - 8);
        for (Index p = 0; p < kc; ++p) {
            const float* src = g.a + i0 + (p0 + p) * g.lda;
            _mm256_store_ps(dst + p * MR, _mm256_maskload_ps(src, m0));
            _mm256_store_ps(dst + p * MR + 8, _mm256_maskload_ps(src + 8, m1));
        }
    }

    template <int NC, bool TB>
    MPIRL_NN_TARGET_AVX2 static void tile(Index kc, const float* ap, const float* b, Index ldb, float* c, Index ldc,
                                         Index rows, bool acc) {
        const __m256i m0 = mask(rows), m1 = mask(rows - 8);
        __m256 c0[NC], c1[NC];
#pragma GCC unroll 6
        for (int j = 0; j < NC; ++j) {
            if (acc) {
                c0[j] = _mm256_maskload_ps(c + j * ldc, m0);
                c1[j] = _mm256_maskload_ps(c + j * ldc + 8, m1);
            } else {
                c0[j] = _mm256_setzero_ps();
                c1[j] = _mm256_setzero_ps();
            }
        }
        for (Index p = 0; p < kc; ++p) {
            const __m256 a0 = _mm256_load_ps(ap + p * MR);
            const __m256 a1 = _mm256_load_ps(ap + p * MR + 8);
#pragma GCC unroll 6
            for (int j = 0; j < NC; ++j) {
                const __m256 bj = _mm256_broadcast_ss(TB ? b + p * ldb + j : b + p + j * ldb);
                c0[j] = _mm256_fmadd_ps(a0, bj, c0[j]);
                c1[j] = _mm256_fmadd_ps(a1, bj, c1[j]);
            }
        }
#pragma GCC unroll 6
        for (int j = 0; j < NC; ++j) {
            _mm256_maskstore_ps(c + j * ldc, m0, c0[j]);
            _mm256_maskstore_ps(c + j * ldc + 8, m1, c1[j]);
        }
    }

    /// Accumulator vectors per row in small_m: M * NJV <= 12 registers.
    static constexpr int small_m_vectors(int m) { return m <= 3 ? 4 : m <= 4 ? 3 : m <= 6 ? 2 : 1; }

    /// As SgemmAvx512::small_m with 8-float vectors.
    template <int M>
    MPIRL_NN_TARGET_AVX2 static void small_m(const SgemmArgs& g, Index j0, Index cols) {
        constexpr int NJV = small_m_vectors(M), JB = 8 * NJV;
        __m256i mk[NJV];
        #pragma GCC unroll 8
        for (int v = 0; v < NJV; ++v) mk[v] = mask(cols - 8 * v);
        alignas(32) float tmp[M * JB];
        __m256 s[M][NJV];
        if (g.accumulate)
            #pragma GCC unroll 8
            for (int i = 0; i < M; ++i)
                for (Index jj = 0; jj < cols; ++jj) tmp[i * JB + jj] = g.c[i + (j0 + jj) * g.ldc];
        #pragma GCC unroll 8
        for (int i = 0; i < M; ++i)
            #pragma GCC unroll 8
            for (int v = 0; v < NJV; ++v)
                s[i][v] = g.accumulate ? _mm256_load_ps(tmp + i * JB + 8 * v) : _mm256_setzero_ps();
        if (g.tb) {
            for (Index p = 0; p < g.k; ++p) {
                __m256 bv[NJV];
                #pragma GCC unroll 8
                for (int v = 0; v < NJV; ++v) bv[v] = _mm256_maskload_ps(g.b + j0 + p * g.ldb + 8 * v, mk[v]);
                #pragma GCC unroll 8
                for (int i = 0; i < M; ++i) {
                    const __m256 ai = _mm256_broadcast_ss(g.a + i + p * g.lda);
                    #pragma GCC unroll 8
                    for (int v = 0; v < NJV; ++v) s[i][v] = _mm256_fmadd_ps(ai, bv[v], s[i][v]);
                }
            }
        } else {
            alignas(32) float bt[kSgemmKC * JB];
            SgemmArgs src = g;
            src.a = g.b;
            src.lda = g.ldb;
            for (Index pc = 0; pc < g.k; pc += kSgemmKC) {
                const Index kc = std::min(kSgemmKC, g.k - pc);
                sgemm_pack_a_transposed<JB>(bt, src, j0, pc, cols, kc);
                for (Index q = 0; q < kc; ++q) {
                    __m256 bv[NJV];
                    #pragma GCC unroll 8
                    for (int v = 0; v < NJV; ++v) bv[v] = _mm256_load_ps(bt + q * JB + 8 * v);
                    #pragma GCC unroll 8
                    for (int i = 0; i < M; ++i) {
                        const __m256 ai = _mm256_broadcast_ss(g.a + i + (pc + q) * g.lda);
                        #pragma GCC unroll 8
                        for (int v = 0; v < NJV; ++v) s[i][v] = _mm256_fmadd_ps(ai, bv[v], s[i][v]);
                    }
                }
            }
        }
        #pragma GCC unroll 8
        for (int i = 0; i < M; ++i)
            #pragma GCC unroll 8
            for (int v = 0; v < NJV; ++v) _mm256_store_ps(tmp + i * JB + 8 * v, s[i][v]);
        #pragma GCC unroll 8
        for (int i = 0; i < M; ++i)
            for (Index jj = 0; jj < cols; ++jj) g.c[i + (j0 + jj) * g.ldc] = tmp[i * JB + jj];
    }

    static constexpr Index small_m_block(Index m) { return 8 * small_m_vectors(static_cast<int>(m)); }

    /// c[0:rows] (+)= A[0:rows, 0:k] x for rows <= 8: one vector of rows
    /// would be a single chain of k dependent fmas, so p is split into four
    /// interleaved partial sums (p mod 4), combined as (s0 + s1) + (s2 + s3)
    /// and then added to c. Both families call this one, so they agree.
    MPIRL_NN_TARGET_AVX2 static void gemv_small(Index k, const float* a, Index lda, const float* xb, Index xs,
                                               float* c, Index rows, bool acc) {
        const __m256i mk = mask(rows);
        __m256 s0 = _mm256_setzero_ps(), s1 = s0, s2 = s0, s3 = s0;
        const Index k4 = k - k % 4;
        for (Index p = 0; p < k4; p += 4) {
            s0 = _mm256_fmadd_ps(_mm256_maskload_ps(a + p * lda, mk), _mm256_broadcast_ss(xb + p * xs), s0);
            s1 = _mm256_fmadd_ps(_mm256_maskload_ps(a + (p + 1) * lda, mk), _mm256_broadcast_ss(xb + (p + 1) * xs), s1);
            s2 = _mm256_fmadd_ps(_mm256_maskload_ps(a + (p + 2) * lda, mk), _mm256_broadcast_ss(xb + (p + 2) * xs), s2);
            s3 = _mm256_fmadd_ps(_mm256_maskload_ps(a + (p + 3) * lda, mk), _mm256_broadcast_ss(xb + (p + 3) * xs), s3);
        }
        for (Index p = k4; p < k; ++p)
            s0 = _mm256_fmadd_ps(_mm256_maskload_ps(a + p * lda, mk), _mm256_broadcast_ss(xb + p * xs), s0);
        __m256 sum = _mm256_add_ps(_mm256_add_ps(s0, s1), _mm256_add_ps(s2, s3));
        if (acc) sum = _mm256_add_ps(_mm256_maskload_ps(c, mk), sum);
        _mm256_maskstore_ps(c, mk, sum);
    }

    static constexpr int kGemvVectors = 8;  // of 16 registers

    /// As SgemmAvx512::gemv_block with 8-float vectors (rows <= 8 * NV).
    template <int NV>
    MPIRL_NN_TARGET_AVX2 static void gemv_block(Index k, const float* a, Index lda, const float* xb, Index xs,
                                               float* c, Index rows, bool acc) {
        const __m256i last = mask(rows - 8 * (NV - 1));
        __m256 s[NV];
#pragma GCC unroll 8
        for (int v = 0; v < NV - 1; ++v) s[v] = acc ? _mm256_loadu_ps(c + 8 * v) : _mm256_setzero_ps();
        s[NV - 1] = acc ? _mm256_maskload_ps(c + 8 * (NV - 1), last) : _mm256_setzero_ps();
        for (Index p = 0; p < k; ++p) {
            const __m256 x = _mm256_broadcast_ss(xb + p * xs);
            const float* col = a + p * lda;
#pragma GCC unroll 8
            for (int v = 0; v < NV - 1; ++v) s[v] = _mm256_fmadd_ps(_mm256_loadu_ps(col + 8 * v), x, s[v]);
            s[NV - 1] = _mm256_fmadd_ps(_mm256_maskload_ps(col + 8 * (NV - 1), last), x, s[NV - 1]);
        }
#pragma GCC unroll 8
        for (int v = 0; v < NV - 1; ++v) _mm256_storeu_ps(c + 8 * v, s[v]);
        _mm256_maskstore_ps(c + 8 * (NV - 1), last, s[NV - 1]);
    }
};

#undef MPIRL_NN_TARGET_AVX512
#undef MPIRL_NN_TARGET_AVX2

template <class K, int NC>
inline void sgemm_tile_dispatch_fixed(bool tb, Index kc, const float* ap, const float* b, Index ldb, float* c,
                                      Index ldc, Index rows, bool acc) {
    if (tb)
        K::template tile<NC, true>(kc, ap, b, ldb, c, ldc, rows, acc);
    else
        K::template tile<NC, false>(kc, ap, b, ldb, c, ldc, rows, acc);
}

template <class K, int... NCs>
inline void sgemm_tile_dispatch(std::integer_sequence<int, NCs...>, Index cols, bool tb, Index kc, const float* ap,
                                const float* b, Index ldb, float* c, Index ldc, Index rows, bool acc) {
    // cols in [1, NR]: call tile<cols>.
    ((cols == NCs + 1 ? (sgemm_tile_dispatch_fixed<K, NCs + 1>(tb, kc, ap, b, ldb, c, ldc, rows, acc), 0) : 0), ...);
}

template <class K, int NV>
inline void sgemm_gemv_call(Index nv, Index k, const float* a, Index lda, const float* xb, Index xs, float* c,
                            Index rows, bool acc) {
    if constexpr (NV > 1) {
        if (nv < NV) return sgemm_gemv_call<K, NV - 1>(nv, k, a, lda, xb, xs, c, rows, acc);
    }
    K::template gemv_block<NV>(k, a, lda, xb, xs, c, rows, acc);
}

template <class K>
inline void sgemm_gemv(const SgemmArgs& g) {
    constexpr Index V = K::MR / 2;  // floats per vector register
    constexpr Index block = K::kGemvVectors * V;
    for (Index j = 0; j < g.n; ++j) {
        const float* xb = g.tb ? g.b + j : g.b + j * g.ldb;
        const Index xs = g.tb ? g.ldb : 1;
        float* c = g.c + j * g.ldc;
        if (g.m <= 8) {
            SgemmAvx2::gemv_small(g.k, g.a, g.lda, xb, xs, c, g.m, g.accumulate);
            continue;
        }
        for (Index i = 0; i < g.m; i += block) {
            const Index rows = std::min(block, g.m - i);
            sgemm_gemv_call<K, K::kGemvVectors>((rows + V - 1) / V, g.k, g.a + i, g.lda, xb, xs, c + i, rows,
                                                g.accumulate);
        }
    }
}

template <class K, int M>
inline void sgemm_small_m_call(const SgemmArgs& g) {
    if constexpr (M > 1) {
        if (g.m < M) return sgemm_small_m_call<K, M - 1>(g);
    }
    constexpr Index jb = K::small_m_block(M);
    for (Index j0 = 0; j0 < g.n; j0 += jb) K::template small_m<M>(g, j0, std::min(jb, g.n - j0));
}

// Large products (C larger than L2, deep k): the loop order of BLIS. An
// MC x KC block of op(A) is packed into a stack buffer that lives in L2, and
// each KC x NR strip of B stays in L1 while the MR-row panels of the block
// stream past it. Fewer, deeper k blocks mean fewer passes over C. The
// buffer (96 KB with AVX-512) stays under Eigen's own 128 KB limit for stack
// temporaries; a heap buffer would cost page faults on every call.
inline constexpr Index kSgemmLargeKC = 384;
inline constexpr Index kSgemmLargeMC = 64;
inline constexpr Index kSgemmLargeNC = 512;

inline bool sgemm_is_large(const SgemmArgs& g) {
    return g.k > kSgemmKC && g.m * g.n * Index(sizeof(float)) > (Index(1) << 19) && g.m >= kSgemmLargeMC;
}

template <class K>
inline void sgemm_blocked_large(const SgemmArgs& g) {
    constexpr Index panel = K::MR * kSgemmLargeKC;
    alignas(64) float block[panel * (kSgemmLargeMC / K::MR)];
    for (Index jc = 0; jc < g.n; jc += kSgemmLargeNC) {
        const Index nc = std::min(kSgemmLargeNC, g.n - jc);
        for (Index pc = 0; pc < g.k; pc += kSgemmLargeKC) {
            const Index kc = std::min(kSgemmLargeKC, g.k - pc);
            const bool acc = g.accumulate || pc > 0;
            for (Index ic = 0; ic < g.m; ic += kSgemmLargeMC) {
                const Index mc = std::min(kSgemmLargeMC, g.m - ic);
                for (Index ir = 0; ir < mc; ir += K::MR)
                    K::pack_a(block + (ir / K::MR) * panel, g, ic + ir, pc, std::min<Index>(K::MR, mc - ir), kc);
                for (Index jp = jc; jp < jc + nc; jp += K::NR) {
                    const Index cols = std::min<Index>(K::NR, jc + nc - jp);
                    const float* b = g.tb ? g.b + jp + pc * g.ldb : g.b + pc + jp * g.ldb;
                    for (Index ir = 0; ir < mc; ir += K::MR)
                        sgemm_tile_dispatch<K>(std::make_integer_sequence<int, K::NR>{}, cols, g.tb, kc,
                                               block + (ir / K::MR) * panel, b, g.ldb, g.c + ic + ir + jp * g.ldc,
                                               g.ldc, std::min<Index>(K::MR, mc - ir), acc);
                }
            }
        }
    }
}

template <class K>
void sgemm_blocked_regular(const SgemmArgs& g);

/// The blocked driver shared by both kernel families.
template <class K>
inline void sgemm_blocked(const SgemmArgs& g) {
    if (g.m == 0 || g.n == 0) return;
    if (g.k == 0) {
        if (!g.accumulate)
            for (Index j = 0; j < g.n; ++j) std::fill(g.c + j * g.ldc, g.c + j * g.ldc + g.m, 0.0f);
        return;
    }
    if (g.n < kSgemmSmallN && !g.ta) {
        sgemm_gemv<K>(g);
        return;
    }
    if (g.m <= 8 && !g.ta) {
        sgemm_small_m_call<K, 8>(g);
        return;
    }
    if (sgemm_is_large(g)) {
        sgemm_blocked_large<K>(g);
        return;
    }
    sgemm_blocked_regular<K>(g);
}

/// The default blocking: one packed MR x KC panel of op(A) on the stack,
/// reused from L1 across the whole width of B.
template <class K>
inline void sgemm_blocked_regular(const SgemmArgs& g) {
    alignas(64) float panel[K::MR * kSgemmKC];
    for (Index jc = 0; jc < g.n; jc += kSgemmNC) {
        const Index nc = std::min(kSgemmNC, g.n - jc);
        for (Index pc = 0; pc < g.k; pc += kSgemmKC) {
            const Index kc = std::min(kSgemmKC, g.k - pc);
            const bool acc = g.accumulate || pc > 0;
            for (Index ib = 0; ib < g.m; ib += K::MR) {
                const Index rows = std::min<Index>(K::MR, g.m - ib);
                K::pack_a(panel, g, ib, pc, rows, kc);
                for (Index jp = jc; jp < jc + nc; jp += K::NR) {
                    const Index cols = std::min<Index>(K::NR, jc + nc - jp);
                    const float* b = g.tb ? g.b + jp + pc * g.ldb : g.b + pc + jp * g.ldb;
                    sgemm_tile_dispatch<K>(std::make_integer_sequence<int, K::NR>{}, cols, g.tb, kc, panel, b, g.ldb,
                                           g.c + ib + jp * g.ldc, g.ldc, rows, acc);
                }
            }
        }
    }
}

inline void sgemm_avx512(const SgemmArgs& g) { sgemm_blocked<SgemmAvx512>(g); }
inline void sgemm_avx2(const SgemmArgs& g) { sgemm_blocked<SgemmAvx2>(g); }

#endif  // MPIRL_NN_SGEMM_KERNELS

/// The kernel family sgemm uses on this CPU in this build.
inline SimdLevel sgemm_level() {
#ifdef MPIRL_NN_SGEMM_KERNELS
    return cpu_simd_level();
#else
    return SimdLevel::Baseline;
#endif
}

/// Runs the product with the given kernel family (tests compare them),
/// lowered to what the CPU and build support; Baseline is Eigen.
inline void sgemm(const SgemmArgs& g, SimdLevel level) {
#ifdef MPIRL_NN_SGEMM_KERNELS
    switch (usable_simd_level(level)) {
        case SimdLevel::Avx512: sgemm_avx512(g); return;
        case SimdLevel::Avx2: sgemm_avx2(g); return;
        case SimdLevel::Baseline: break;
    }
#else
    (void)level;
#endif
    sgemm_eigen(g);
}

inline void sgemm(const SgemmArgs& g) { sgemm(g, sgemm_level()); }

}  // namespace mpirl::nn::detail
