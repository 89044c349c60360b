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
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/optimizer.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"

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
        Eigen::Map<Eigen::Array<Scalar, Eigen::Dynamic, 1>> p(params.data(), n);
        Eigen::Map<const Eigen::Array<Scalar, Eigen::Dynamic, 1>> g(grads.data(), n);
        if (!g.allFinite()) throw NumericError("Adam::step: gradient contains a non-finite value (NaN or inf)");

        ++steps_;
        const double t = static_cast<double>(steps_);
        const double bc1 = 1.0 - std::pow(opt_.beta1, t);
        const double bc2 = 1.0 - std::pow(opt_.beta2, t);
        const auto b1 = static_cast<Scalar>(opt_.beta1), b2 = static_cast<Scalar>(opt_.beta2);
        const auto c1 = static_cast<Scalar>(1.0 - opt_.beta1), c2 = static_cast<Scalar>(1.0 - opt_.beta2);
        const auto step_size = static_cast<Scalar>(opt_.lr / bc1);
        const auto inv_sqrt_bc2 = static_cast<Scalar>(1.0 / std::sqrt(bc2));
        const auto eps = static_cast<Scalar>(opt_.eps);
        auto m = m_.array();
        auto v = v_.array();
        if (opt_.weight_decay != 0.0 && !opt_.decoupled_weight_decay) {
            const auto wd = static_cast<Scalar>(opt_.weight_decay);
            m = b1 * m + c1 * (g + wd * p);
            v = b2 * v + c2 * (g + wd * p).square();
        } else {
            if (opt_.weight_decay != 0.0) p *= static_cast<Scalar>(1.0 - opt_.lr * opt_.weight_decay);
            m = b1 * m + c1 * g;
            v = b2 * v + c2 * g.square();
        }
        p -= step_size * m / (v.sqrt() * inv_sqrt_bc2 + eps);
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

static_assert(Optimizer<Adam<float>, float>);
static_assert(Optimizer<Adam<double>, double>);

}  // namespace mpirl::nn
