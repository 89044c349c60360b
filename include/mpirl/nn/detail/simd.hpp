// mpirl/nn/detail/simd.hpp
// Run-time selection of the vector instruction set for nn's hot loops
// (products, Adam): the default -O3 build targets baseline x86-64 (SSE2),
// so AVX2+FMA or AVX-512 kernels are compiled with function target
// attributes and chosen by asking the CPU once.
#pragma once

#if !defined(MPIRL_NN_NO_SIMD_DISPATCH) && defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define MPIRL_NN_SIMD_DISPATCH 1
#include <immintrin.h>
#endif

namespace mpirl::nn::detail {

/// Vector instruction sets nn has kernels for. `Baseline` is whatever the
/// compiler flags allow, through Eigen or plain loops.
enum class SimdLevel { Baseline, Avx2, Avx512 };

inline const char* simd_level_name(SimdLevel s) {
    switch (s) {
        case SimdLevel::Baseline: return "baseline";
        case SimdLevel::Avx2: return "avx2+fma";
        case SimdLevel::Avx512: return "avx512f";
    }
    return "unknown";
}

/// The best level this CPU supports. Define MPIRL_NN_NO_SIMD_DISPATCH to
/// always get Baseline (e.g. to compare against Eigen's own kernels).
inline SimdLevel cpu_simd_level() {
#ifdef MPIRL_NN_SIMD_DISPATCH
    // A constant of the machine, computed once; not program state.
    static const SimdLevel level = [] {
        __builtin_cpu_init();
        if (__builtin_cpu_supports("avx512f")) return SimdLevel::Avx512;
        if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return SimdLevel::Avx2;
        return SimdLevel::Baseline;
    }();
    return level;
#else
    return SimdLevel::Baseline;
#endif
}

/// `wanted`, lowered to what the CPU supports.
inline SimdLevel usable_simd_level(SimdLevel wanted) {
    const SimdLevel have = cpu_simd_level();
    return static_cast<int>(wanted) <= static_cast<int>(have) ? wanted : have;
}

}  // namespace mpirl::nn::detail
