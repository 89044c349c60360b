// mpirl/nn/detail/elementwise.hpp
// The element-wise passes of dense layers on float column-major blocks
// (bias + activation, activation derivative, bias-gradient column sums) with
// AVX-512 and AVX2+FMA versions chosen at run time, like sgemm.hpp: the
// baseline -O3 build would otherwise run them, and Eigen's tanh, on SSE2.
//
// tanh is our own: tanh|x| = e / (e + 2) with e = expm1(2|x|), |x| clamped
// to 9 (tanh 9 rounds to 1 in float); expm1 by range reduction
// y = n ln2 + r, |r| <= ln2/2, a degree-7 Taylor polynomial in r (truncation
// below 2e-8 relative) and expm1(y) = 2^n expm1(r) + (2^n - 1). No
// cancellation for small |x|, so relative error stays within a few ulp
// everywhere. Both vector versions run the same operations in the same
// order and agree bit for bit.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>

#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/simd.hpp"

namespace mpirl::nn::detail {

/// Activation codes of the kernels (mirror nn::Activation).
enum class EwAct { Identity, Tanh, Relu };

#ifdef MPIRL_NN_SIMD_DISPATCH

#define MPIRL_NN_TARGET_AVX512 __attribute__((target("avx512f,fma")))
#define MPIRL_NN_TARGET_AVX2 __attribute__((target("avx2,fma")))

namespace tanh_consts {
inline constexpr float kClamp = 9.0f;
inline constexpr float kInvLn2 = 1.44269504088896341f;
inline constexpr float kLn2Hi = 0.693359375f;  // ln 2 split so n * kLn2Hi is exact for n < 2^12
inline constexpr float kLn2Lo = -2.12194440e-4f;
// 1/k! for k = 7..2 (the Horner chain of expm1(r) = r (1 + r/2! + r^2/3! + ...)).
inline constexpr float kC7 = 1.0f / 5040.0f, kC6 = 1.0f / 720.0f, kC5 = 1.0f / 120.0f, kC4 = 1.0f / 24.0f,
                       kC3 = 1.0f / 6.0f, kC2 = 0.5f;
}  // namespace tanh_consts

// GCC 12 warns (-Wmaybe-uninitialized) about the undefined pass-through
// operand inside several unmasked AVX-512 intrinsics; their zero-masking
// forms with a full mask are the same instructions without the warning.
inline constexpr __mmask16 kAll16 = static_cast<__mmask16>(0xFFFF);

MPIRL_NN_TARGET_AVX512 inline __m512 tanh_avx512(__m512 x) {
    using namespace tanh_consts;
    const __m512 sign = _mm512_castsi512_ps(_mm512_set1_epi32(static_cast<int>(0x80000000u)));
    const __m512 ax = _mm512_castsi512_ps(_mm512_maskz_andnot_epi32(kAll16, _mm512_castps_si512(sign), _mm512_castps_si512(x)));
    const __m512 y = _mm512_mul_ps(_mm512_maskz_min_ps(kAll16, ax, _mm512_set1_ps(kClamp)), _mm512_set1_ps(2.0f));
    const __m512 n = _mm512_maskz_roundscale_ps(kAll16, _mm512_mul_ps(y, _mm512_set1_ps(kInvLn2)),
                                                _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(kLn2Hi), y);
    r = _mm512_fnmadd_ps(n, _mm512_set1_ps(kLn2Lo), r);
    __m512 q = _mm512_fmadd_ps(_mm512_set1_ps(kC7), r, _mm512_set1_ps(kC6));
    q = _mm512_fmadd_ps(q, r, _mm512_set1_ps(kC5));
    q = _mm512_fmadd_ps(q, r, _mm512_set1_ps(kC4));
    q = _mm512_fmadd_ps(q, r, _mm512_set1_ps(kC3));
    q = _mm512_fmadd_ps(q, r, _mm512_set1_ps(kC2));
    q = _mm512_fmadd_ps(q, r, _mm512_set1_ps(1.0f));
    const __m512 p = _mm512_mul_ps(q, r);  // expm1(r)
    const __m512i biased = _mm512_add_epi32(_mm512_maskz_cvtps_epi32(kAll16, n), _mm512_set1_epi32(127));
    const __m512 scale = _mm512_castsi512_ps(_mm512_maskz_slli_epi32(kAll16, biased, 23));
    const __m512 e = _mm512_fmadd_ps(scale, p, _mm512_sub_ps(scale, _mm512_set1_ps(1.0f)));
    const __m512 t = _mm512_div_ps(e, _mm512_add_ps(e, _mm512_set1_ps(2.0f)));
    const __m512i sx = _mm512_maskz_and_epi32(kAll16, _mm512_castps_si512(x), _mm512_castps_si512(sign));
    return _mm512_castsi512_ps(_mm512_maskz_or_epi32(kAll16, _mm512_castps_si512(t), sx));
}

MPIRL_NN_TARGET_AVX2 inline __m256 tanh_avx2(__m256 x) {
    using namespace tanh_consts;
    const __m256 sign = _mm256_set1_ps(-0.0f);
    const __m256 ax = _mm256_andnot_ps(sign, x);
    const __m256 y = _mm256_mul_ps(_mm256_min_ps(ax, _mm256_set1_ps(kClamp)), _mm256_set1_ps(2.0f));
    const __m256 n = _mm256_round_ps(_mm256_mul_ps(y, _mm256_set1_ps(kInvLn2)), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    __m256 r = _mm256_fnmadd_ps(n, _mm256_set1_ps(kLn2Hi), y);
    r = _mm256_fnmadd_ps(n, _mm256_set1_ps(kLn2Lo), r);
    __m256 q = _mm256_fmadd_ps(_mm256_set1_ps(kC7), r, _mm256_set1_ps(kC6));
    q = _mm256_fmadd_ps(q, r, _mm256_set1_ps(kC5));
    q = _mm256_fmadd_ps(q, r, _mm256_set1_ps(kC4));
    q = _mm256_fmadd_ps(q, r, _mm256_set1_ps(kC3));
    q = _mm256_fmadd_ps(q, r, _mm256_set1_ps(kC2));
    q = _mm256_fmadd_ps(q, r, _mm256_set1_ps(1.0f));
    const __m256 p = _mm256_mul_ps(q, r);
    const __m256 scale =
        _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23));
    const __m256 e = _mm256_fmadd_ps(scale, p, _mm256_sub_ps(scale, _mm256_set1_ps(1.0f)));
    const __m256 t = _mm256_div_ps(e, _mm256_add_ps(e, _mm256_set1_ps(2.0f)));
    return _mm256_or_ps(t, _mm256_and_ps(x, sign));
}

// Per-ISA loops over the rows of each column; the tail of a column goes
// through a masked vector (AVX-512) or a masked load/store (AVX2), so every
// element sees the same arithmetic.
struct EwAvx512 {
    MPIRL_NN_TARGET_AVX512 static __mmask16 tail(Index left) {
        return left >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << static_cast<unsigned>(left)) - 1u);
    }
    MPIRL_NN_TARGET_AVX512 static __m512 act(__m512 z, EwAct a) {
        switch (a) {
            case EwAct::Tanh: return tanh_avx512(z);
            case EwAct::Relu: return _mm512_maskz_max_ps(kAll16, z, _mm512_setzero_ps());
            case EwAct::Identity: break;
        }
        return z;
    }
    MPIRL_NN_TARGET_AVX512 static void bias_act(float* y, Index rows, Index cols, Index ld, const float* b, EwAct a) {
        for (Index j = 0; j < cols; ++j) {
            float* c = y + j * ld;
            for (Index i = 0; i < rows; i += 16) {
                const __mmask16 m = tail(rows - i);
                const __m512 z = _mm512_add_ps(_mm512_maskz_loadu_ps(m, c + i), _mm512_maskz_loadu_ps(m, b + i));
                _mm512_mask_storeu_ps(c + i, m, act(z, a));
            }
        }
    }
    MPIRL_NN_TARGET_AVX512 static void act_backward(float* d, Index ldd, const float* y, Index ldy, Index rows,
                                                   Index cols, EwAct a) {
        if (a == EwAct::Identity) return;
        for (Index j = 0; j < cols; ++j) {
            float* dc = d + j * ldd;
            const float* yc = y + j * ldy;
            for (Index i = 0; i < rows; i += 16) {
                const __mmask16 m = tail(rows - i);
                const __m512 dv = _mm512_maskz_loadu_ps(m, dc + i), yv = _mm512_maskz_loadu_ps(m, yc + i);
                const __m512 out =
                    a == EwAct::Tanh
                        ? _mm512_mul_ps(dv, _mm512_fnmadd_ps(yv, yv, _mm512_set1_ps(1.0f)))
                        : _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(yv, _mm512_setzero_ps(), _CMP_GT_OQ), dv);
                _mm512_mask_storeu_ps(dc + i, m, out);
            }
        }
    }
    MPIRL_NN_TARGET_AVX512 static void col_sum_add(const float* d, Index rows, Index cols, Index ld, float* out) {
        for (Index i = 0; i < rows; i += 16) {
            const __mmask16 m = tail(rows - i);
            __m512 s = _mm512_maskz_loadu_ps(m, out + i);
            for (Index j = 0; j < cols; ++j) s = _mm512_add_ps(s, _mm512_maskz_loadu_ps(m, d + i + j * ld));
            _mm512_mask_storeu_ps(out + i, m, s);
        }
    }
};

struct EwAvx2 {
    MPIRL_NN_TARGET_AVX2 static __m256i tail(Index left) {
        const int v = static_cast<int>(std::clamp<Index>(left, 0, 8));
        return _mm256_cmpgt_epi32(_mm256_set1_epi32(v), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    }
    MPIRL_NN_TARGET_AVX2 static __m256 act(__m256 z, EwAct a) {
        switch (a) {
            case EwAct::Tanh: return tanh_avx2(z);
            case EwAct::Relu: return _mm256_max_ps(z, _mm256_setzero_ps());
            case EwAct::Identity: break;
        }
        return z;
    }
    MPIRL_NN_TARGET_AVX2 static void bias_act(float* y, Index rows, Index cols, Index ld, const float* b, EwAct a) {
        for (Index j = 0; j < cols; ++j) {
            float* c = y + j * ld;
            Index i = 0;
            for (; i + 8 <= rows; i += 8)
                _mm256_storeu_ps(c + i, act(_mm256_add_ps(_mm256_loadu_ps(c + i), _mm256_loadu_ps(b + i)), a));
            if (i < rows) {
                const __m256i m = tail(rows - i);
                const __m256 z = _mm256_add_ps(_mm256_maskload_ps(c + i, m), _mm256_maskload_ps(b + i, m));
                _mm256_maskstore_ps(c + i, m, act(z, a));
            }
        }
    }
    MPIRL_NN_TARGET_AVX2 static __m256 back(__m256 dv, __m256 yv, EwAct a) {
        return a == EwAct::Tanh ? _mm256_mul_ps(dv, _mm256_fnmadd_ps(yv, yv, _mm256_set1_ps(1.0f)))
                                : _mm256_and_ps(dv, _mm256_cmp_ps(yv, _mm256_setzero_ps(), _CMP_GT_OQ));
    }
    MPIRL_NN_TARGET_AVX2 static void act_backward(float* d, Index ldd, const float* y, Index ldy, Index rows,
                                                 Index cols, EwAct a) {
        if (a == EwAct::Identity) return;
        for (Index j = 0; j < cols; ++j) {
            float* dc = d + j * ldd;
            const float* yc = y + j * ldy;
            Index i = 0;
            for (; i + 8 <= rows; i += 8)
                _mm256_storeu_ps(dc + i, back(_mm256_loadu_ps(dc + i), _mm256_loadu_ps(yc + i), a));
            if (i < rows) {
                const __m256i m = tail(rows - i);
                _mm256_maskstore_ps(dc + i, m, back(_mm256_maskload_ps(dc + i, m), _mm256_maskload_ps(yc + i, m), a));
            }
        }
    }
    MPIRL_NN_TARGET_AVX2 static void col_sum_add(const float* d, Index rows, Index cols, Index ld, float* out) {
        for (Index i = 0; i < rows; i += 8) {
            const __m256i m = tail(rows - i);
            __m256 s = _mm256_maskload_ps(out + i, m);
            for (Index j = 0; j < cols; ++j) s = _mm256_add_ps(s, _mm256_maskload_ps(d + i + j * ld, m));
            _mm256_maskstore_ps(out + i, m, s);
        }
    }
};

#undef MPIRL_NN_TARGET_AVX512
#undef MPIRL_NN_TARGET_AVX2

#endif  // MPIRL_NN_SIMD_DISPATCH

/// True when the float kernels above run for `level` on this CPU.
inline bool ew_vectorised(SimdLevel level) { return usable_simd_level(level) != SimdLevel::Baseline; }

/// y[:, j] <- act(y[:, j] + b) for the rows x cols block at y (leading dimension ld).
inline void ew_bias_act(float* y, Index rows, Index cols, Index ld, const float* b, EwAct a,
                        SimdLevel level = cpu_simd_level()) {
#ifdef MPIRL_NN_SIMD_DISPATCH
    switch (usable_simd_level(level)) {
        case SimdLevel::Avx512: return EwAvx512::bias_act(y, rows, cols, ld, b, a);
        case SimdLevel::Avx2: return EwAvx2::bias_act(y, rows, cols, ld, b, a);
        case SimdLevel::Baseline: break;
    }
#else
    (void)level;
#endif
    Eigen::Map<Matrix<float>, 0, Eigen::OuterStride<>> ym(y, rows, cols, Eigen::OuterStride<>(ld));
    const Eigen::Map<const Vector<float>> bv(b, rows);
    for (Index j = 0; j < cols; ++j) {
        switch (a) {
            case EwAct::Identity: ym.col(j) += bv; break;
            case EwAct::Tanh: ym.col(j).array() = (ym.col(j).array() + bv.array()).tanh(); break;
            case EwAct::Relu: ym.col(j).array() = (ym.col(j).array() + bv.array()).max(0.0f); break;
        }
    }
}

/// d <- d * act'(z), act' from the cached outputs y (tanh: 1 - y^2, relu: [y > 0]).
inline void ew_act_backward(float* d, Index ldd, const float* y, Index ldy, Index rows, Index cols, EwAct a,
                            SimdLevel level = cpu_simd_level()) {
#ifdef MPIRL_NN_SIMD_DISPATCH
    switch (usable_simd_level(level)) {
        case SimdLevel::Avx512: return EwAvx512::act_backward(d, ldd, y, ldy, rows, cols, a);
        case SimdLevel::Avx2: return EwAvx2::act_backward(d, ldd, y, ldy, rows, cols, a);
        case SimdLevel::Baseline: break;
    }
#else
    (void)level;
#endif
    if (a == EwAct::Identity) return;
    for (Index j = 0; j < cols; ++j) {
        float* dc = d + j * ldd;
        const float* yc = y + j * ldy;
        if (a == EwAct::Tanh)
            for (Index i = 0; i < rows; ++i) dc[i] *= 1.0f - yc[i] * yc[i];
        else
            for (Index i = 0; i < rows; ++i) dc[i] = yc[i] > 0.0f ? dc[i] : 0.0f;
    }
}

/// out[i] += sum_j d[i + j*ld] (a bias gradient), summed in column order.
inline void ew_col_sum_add(const float* d, Index rows, Index cols, Index ld, float* out,
                           SimdLevel level = cpu_simd_level()) {
#ifdef MPIRL_NN_SIMD_DISPATCH
    switch (usable_simd_level(level)) {
        case SimdLevel::Avx512: return EwAvx512::col_sum_add(d, rows, cols, ld, out);
        case SimdLevel::Avx2: return EwAvx2::col_sum_add(d, rows, cols, ld, out);
        case SimdLevel::Baseline: break;
    }
#else
    (void)level;
#endif
    Eigen::Map<Vector<float>> o(out, rows);
    for (Index j = 0; j < cols; ++j) o += Eigen::Map<const Vector<float>>(d + j * ld, rows);
}

}  // namespace mpirl::nn::detail
