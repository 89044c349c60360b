// mpirl/nn/adam.hpp
// Adam (Kingma & Ba 2015) with PyTorch's update rule, optional L2 or
// decoupled (AdamW, Loshchilov & Hutter 2019) weight decay, and checkpointing.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <concepts>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/simd.hpp"

namespace mpirl::nn {

/// Adam hyperparameters. Defaults are PyTorch's.
struct AdamOptions {
    double lr = 1e-3;            ///< step size (units of the parameters per step), > 0
    double beta1 = 0.9;          ///< decay of the first-moment average, in [0, 1)
    double beta2 = 0.999;        ///< decay of the second-moment average, in [0, 1)
    double eps = 1e-8;           ///< added to sqrt(v_hat) in the denominator, >= 0
    double weight_decay = 0.0;   ///< L2 coefficient, >= 0 (0 = off)
    bool decoupled_weight_decay = false;  ///< false: g += wd*p (torch.optim.Adam); true: p *= 1 - lr*wd (AdamW)
};

namespace detail {

inline void validate_adam_options(const AdamOptions& o) {
    auto bad = [](const std::string& what) { throw InvalidArgument("AdamOptions: " + what); };
    if (!(std::isfinite(o.lr) && o.lr > 0.0)) bad("lr must be finite and > 0, got " + std::to_string(o.lr));
    if (!(o.beta1 >= 0.0 && o.beta1 < 1.0)) bad("beta1 must lie in [0, 1), got " + std::to_string(o.beta1));
    if (!(o.beta2 >= 0.0 && o.beta2 < 1.0)) bad("beta2 must lie in [0, 1), got " + std::to_string(o.beta2));
    if (!(std::isfinite(o.eps) && o.eps >= 0.0)) bad("eps must be finite and >= 0, got " + std::to_string(o.eps));
    if (!(std::isfinite(o.weight_decay) && o.weight_decay >= 0.0))
        bad("weight_decay must be finite and >= 0, got " + std::to_string(o.weight_decay));
}

/// Per-step constants of the update, already in the parameters' scalar type.
template <class S>
struct AdamStepCoeffs {
    S b1, c1, b2, c2;  // beta1, 1 - beta1, beta2, 1 - beta2
    S step;            // lr / (1 - beta1^t)
    S inv_sqrt_bc2;    // 1 / sqrt(1 - beta2^t)
    S eps;
    S l2;              // L2 coefficient folded into the gradient (0 when off or decoupled)
};

/// The update element by element, with the roundings every SIMD path
/// reproduces exactly: fused multiply-adds where written, correctly rounded
/// sqrt and division. Used for double (test builds) and as the reference.
template <class S>
void adam_update_reference(S* p, const S* g, S* m, S* v, Index n, const AdamStepCoeffs<S>& k) {
    for (Index i = 0; i < n; ++i) {
        const S gi = k.l2 != S(0) ? std::fma(k.l2, p[i], g[i]) : g[i];
        m[i] = std::fma(k.b1, m[i], k.c1 * gi);
        v[i] = std::fma(k.b2, v[i], k.c2 * (gi * gi));
        p[i] -= (k.step * m[i]) / std::fma(std::sqrt(v[i]), k.inv_sqrt_bc2, k.eps);
    }
}

/// The float update through Eigen's expressions, for CPUs without AVX2+FMA
/// (and non-x86 builds): vectorised with whatever the compiler targets, but
/// rounded differently (separate multiply and add; Eigen's fast sqrt).
inline void adam_update_eigen(float* p, const float* g, float* m, float* v, Index n, const AdamStepCoeffs<float>& k) {
    using A = Eigen::Array<float, Eigen::Dynamic, 1>;
    Eigen::Map<A> pa(p, n), ma(m, n), va(v, n);
    Eigen::Map<const A> ga(g, n);
    if (k.l2 != 0.0f) {
        const A gg = ga + k.l2 * pa;
        ma = k.b1 * ma + k.c1 * gg;
        va = k.b2 * va + k.c2 * (gg * gg);
    } else {
        ma = k.b1 * ma + k.c1 * ga;
        va = k.b2 * va + k.c2 * (ga * ga);
    }
    pa -= k.step * ma / (va.sqrt() * k.inv_sqrt_bc2 + k.eps);
}

#ifdef MPIRL_NN_SIMD_DISPATCH
// adam_update_reference 16 or 8 floats at a time. Every multiply that feeds
// an add is an explicit fma, so the compiler has nothing left to contract
// and both paths round exactly like the reference.
__attribute__((target("avx512f,fma"))) inline void adam_update_avx512(float* p, const float* g, float* m, float* v,
                                                                    Index n, const AdamStepCoeffs<float>& k) {
    const __m512 b1 = _mm512_set1_ps(k.b1), c1 = _mm512_set1_ps(k.c1), b2 = _mm512_set1_ps(k.b2),
                 c2 = _mm512_set1_ps(k.c2), step = _mm512_set1_ps(k.step), isb = _mm512_set1_ps(k.inv_sqrt_bc2),
                 eps = _mm512_set1_ps(k.eps), l2 = _mm512_set1_ps(k.l2);
    const bool use_l2 = k.l2 != 0.0f;
    for (Index i = 0; i < n; i += 16) {
        const Index left = n - i;
        const __mmask16 mk = left >= 16 ? static_cast<__mmask16>(0xFFFF)
                                        : static_cast<__mmask16>((1u << static_cast<unsigned>(left)) - 1u);
        const __m512 pv = _mm512_maskz_loadu_ps(mk, p + i);
        __m512 gv = _mm512_maskz_loadu_ps(mk, g + i);
        if (use_l2) gv = _mm512_fmadd_ps(l2, pv, gv);
        const __m512 mv = _mm512_fmadd_ps(b1, _mm512_maskz_loadu_ps(mk, m + i), _mm512_mul_ps(c1, gv));
        const __m512 vv = _mm512_fmadd_ps(b2, _mm512_maskz_loadu_ps(mk, v + i), _mm512_mul_ps(c2, _mm512_mul_ps(gv, gv)));
        // maskz_sqrt rather than sqrt: GCC 12 warns about the latter's undefined source operand.
        const __m512 den = _mm512_fmadd_ps(_mm512_maskz_sqrt_ps(static_cast<__mmask16>(0xFFFF), vv), isb, eps);
        _mm512_mask_storeu_ps(m + i, mk, mv);
        _mm512_mask_storeu_ps(v + i, mk, vv);
        _mm512_mask_storeu_ps(p + i, mk, _mm512_sub_ps(pv, _mm512_div_ps(_mm512_mul_ps(step, mv), den)));
    }
}

__attribute__((target("avx2,fma"))) inline void adam_update_avx2(float* p, const float* g, float* m, float* v,
                                                               Index n, const AdamStepCoeffs<float>& k) {
    const __m256 b1 = _mm256_set1_ps(k.b1), c1 = _mm256_set1_ps(k.c1), b2 = _mm256_set1_ps(k.b2),
                 c2 = _mm256_set1_ps(k.c2), step = _mm256_set1_ps(k.step), isb = _mm256_set1_ps(k.inv_sqrt_bc2),
                 eps = _mm256_set1_ps(k.eps), l2 = _mm256_set1_ps(k.l2);
    const bool use_l2 = k.l2 != 0.0f;
    const Index n8 = n - n % 8;
    for (Index i = 0; i < n8; i += 8) {
        const __m256 pv = _mm256_loadu_ps(p + i);
        __m256 gv = _mm256_loadu_ps(g + i);
        if (use_l2) gv = _mm256_fmadd_ps(l2, pv, gv);
        const __m256 mv = _mm256_fmadd_ps(b1, _mm256_loadu_ps(m + i), _mm256_mul_ps(c1, gv));
        const __m256 vv = _mm256_fmadd_ps(b2, _mm256_loadu_ps(v + i), _mm256_mul_ps(c2, _mm256_mul_ps(gv, gv)));
        const __m256 den = _mm256_fmadd_ps(_mm256_sqrt_ps(vv), isb, eps);
        _mm256_storeu_ps(m + i, mv);
        _mm256_storeu_ps(v + i, vv);
        _mm256_storeu_ps(p + i, _mm256_sub_ps(pv, _mm256_div_ps(_mm256_mul_ps(step, mv), den)));
    }
    // The tail in scalar code compiled for FMA, so std::fma is one instruction.
    for (Index i = n8; i < n; ++i) {
        const float gi = use_l2 ? std::fma(k.l2, p[i], g[i]) : g[i];
        m[i] = std::fma(k.b1, m[i], k.c1 * gi);
        v[i] = std::fma(k.b2, v[i], k.c2 * (gi * gi));
        p[i] -= (k.step * m[i]) / std::fma(std::sqrt(v[i]), k.inv_sqrt_bc2, k.eps);
    }
}

/// True unless some g[i] is NaN or infinite (x - x is NaN exactly then).
__attribute__((target("avx512f"))) inline bool all_finite_avx512(const float* g, Index n) {
    __mmask16 bad = 0;
    for (Index i = 0; i < n; i += 16) {
        const Index left = n - i;
        const __mmask16 mk = left >= 16 ? static_cast<__mmask16>(0xFFFF)
                                        : static_cast<__mmask16>((1u << static_cast<unsigned>(left)) - 1u);
        const __m512 x = _mm512_maskz_loadu_ps(mk, g + i);
        const __m512 d = _mm512_sub_ps(x, x);
        bad = static_cast<__mmask16>(bad | _mm512_cmp_ps_mask(d, d, _CMP_UNORD_Q));
    }
    return bad == 0;
}
#endif

/// Dispatch: SIMD for float where the CPU has it (bit-identical to the
/// reference), Eigen for float otherwise, the reference for double.
template <class S>
void adam_update(S* p, const S* g, S* m, S* v, Index n, const AdamStepCoeffs<S>& k) {
    if constexpr (std::is_same_v<S, float>) {
#ifdef MPIRL_NN_SIMD_DISPATCH
        switch (cpu_simd_level()) {
            case SimdLevel::Avx512: adam_update_avx512(p, g, m, v, n, k); return;
            case SimdLevel::Avx2: adam_update_avx2(p, g, m, v, n, k); return;
            case SimdLevel::Baseline: break;
        }
#endif
        adam_update_eigen(p, g, m, v, n, k);
    } else {
        adam_update_reference(p, g, m, v, n, k);
    }
}

template <class S>
bool gradients_finite(const S* g, Index n) {
#ifdef MPIRL_NN_SIMD_DISPATCH
    if constexpr (std::is_same_v<S, float>)
        if (cpu_simd_level() == SimdLevel::Avx512) return all_finite_avx512(g, n);
#endif
    return Eigen::Map<const Vector<S>>(g, n).allFinite();
}

}  // namespace detail

/// Adam over one flat parameter buffer. Update at step t (PyTorch's form):
///   g <- g + wd*p                (L2 mode)      p <- p*(1 - lr*wd)   (decoupled mode)
///   m <- b1*m + (1-b1)*g ;  v <- b2*v + (1-b2)*g^2
///   p <- p - lr/(1-b1^t) * m / (sqrt(v)/sqrt(1-b2^t) + eps)
/// The moments are sized on the first step; afterwards a buffer of another
/// size is a ShapeError (one Adam object serves one network). A non-finite
/// gradient is a NumericError thrown before any state changes, so a bad batch
/// never poisons the moments.
template <class Scalar = float>
class Adam {
    static_assert(std::floating_point<Scalar>, "Adam<Scalar>: Scalar must be float or double");

public:
    using scalar_type = Scalar;

    explicit Adam(AdamOptions opt = {}) : opt_(opt) { detail::validate_adam_options(opt_); }

    void step(std::span<Scalar> params, std::span<const Scalar> grads) {
        if (params.size() != grads.size())
            throw ShapeError("Adam::step: " + std::to_string(params.size()) + " parameters but " +
                             std::to_string(grads.size()) + " gradients");
        if (steps_ == 0 && m_.size() == 0) {
            m_ = Vector<Scalar>::Zero(static_cast<Index>(params.size()));
            v_ = Vector<Scalar>::Zero(static_cast<Index>(params.size()));
        } else if (static_cast<std::size_t>(m_.size()) != params.size()) {
            throw ShapeError("Adam::step: state was sized for " + std::to_string(m_.size()) +
                             " parameters, got " + std::to_string(params.size()));
        }
        const Index n = static_cast<Index>(params.size());
        if (!detail::gradients_finite(grads.data(), n))
            throw NumericError("Adam::step: gradient contains a non-finite value (NaN or inf)");

        ++steps_;
        const double t = static_cast<double>(steps_);
        const double bc1 = 1.0 - std::pow(opt_.beta1, t);
        const double bc2 = 1.0 - std::pow(opt_.beta2, t);
        const bool l2 = opt_.weight_decay != 0.0 && !opt_.decoupled_weight_decay;
        const detail::AdamStepCoeffs<Scalar> k{static_cast<Scalar>(opt_.beta1),
                                               static_cast<Scalar>(1.0 - opt_.beta1),
                                               static_cast<Scalar>(opt_.beta2),
                                               static_cast<Scalar>(1.0 - opt_.beta2),
                                               static_cast<Scalar>(opt_.lr / bc1),
                                               static_cast<Scalar>(1.0 / std::sqrt(bc2)),
                                               static_cast<Scalar>(opt_.eps),
                                               static_cast<Scalar>(l2 ? opt_.weight_decay : 0.0)};
        if (opt_.weight_decay != 0.0 && opt_.decoupled_weight_decay)
            Eigen::Map<Vector<Scalar>>(params.data(), n) *= static_cast<Scalar>(1.0 - opt_.lr * opt_.weight_decay);
        detail::adam_update(params.data(), grads.data(), m_.data(), v_.data(), n, k);
    }

    void set_lr(double lr) {
        AdamOptions o = opt_;
        o.lr = lr;
        detail::validate_adam_options(o);
        opt_ = o;
    }
    double lr() const { return opt_.lr; }
    std::int64_t steps() const { return steps_; }
    const AdamOptions& options() const { return opt_; }

    /// Forgets the moments and the step count (the next step re-sizes them).
    void reset() {
        steps_ = 0;
        m_.resize(0);
        v_.resize(0);
    }

    /// The first and second moment estimates (empty before the first step).
    const Vector<Scalar>& first_moment() const { return m_; }
    const Vector<Scalar>& second_moment() const { return v_; }

    /// Saves options, step count and moments under `prefix` + ".adam.*".
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b = std::string(prefix) + ".adam.";
        w.write_f64(b + "lr", opt_.lr);
        w.write_f64(b + "beta1", opt_.beta1);
        w.write_f64(b + "beta2", opt_.beta2);
        w.write_f64(b + "eps", opt_.eps);
        w.write_f64(b + "weight_decay", opt_.weight_decay);
        w.write_bool(b + "decoupled_weight_decay", opt_.decoupled_weight_decay);
        w.write_i64(b + "steps", steps_);
        w.write_span(b + "m", m_.data(), static_cast<std::size_t>(m_.size()));
        w.write_span(b + "v", v_.data(), static_cast<std::size_t>(v_.size()));
    }

    /// Restores what save() wrote, options included (so a learning-rate
    /// schedule resumes where it was). FormatError on any inconsistency; the
    /// object is unchanged unless the whole record set is valid.
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b = std::string(prefix) + ".adam.";
        AdamOptions o;
        o.lr = r.read_f64(b + "lr");
        o.beta1 = r.read_f64(b + "beta1");
        o.beta2 = r.read_f64(b + "beta2");
        o.eps = r.read_f64(b + "eps");
        o.weight_decay = r.read_f64(b + "weight_decay");
        o.decoupled_weight_decay = r.read_bool(b + "decoupled_weight_decay");
        try {
            detail::validate_adam_options(o);
        } catch (const InvalidArgument& e) {
            r.fail(b + "*", std::string("holds invalid options: ") + e.what());
        }
        const std::int64_t steps = r.read_i64(b + "steps");
        if (steps < 0) r.fail(b + "steps", "is negative");
        Vector<Scalar> m = r.template read_array<Scalar>(b + "m", -1, 1);
        Vector<Scalar> v = r.template read_array<Scalar>(b + "v", m.size(), 1);
        if ((v.array() < Scalar(0)).any()) r.fail(b + "v", "holds a negative second moment");
        if (steps == 0 && m.size() != 0) r.fail(b + "m", "is non-empty although no step was taken");
        opt_ = o;
        steps_ = steps;
        m_ = std::move(m);
        v_ = std::move(v);
    }

private:
    AdamOptions opt_;
    std::int64_t steps_ = 0;
    Vector<Scalar> m_;
    Vector<Scalar> v_;
};


}  // namespace mpirl::nn
