// mpirl/nn/normalizer.hpp
// Running mean / variance of a stream of vectors (Chan et al.'s parallel
// update) and the clipped observation normaliser built on it (as SB3's
// VecNormalize): the input standardisation of the agents' networks and of
// the reward models alike.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <string>
#include <string_view>

#include "mpirl/core/error.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::nn {

/// Per-feature running mean and (population) variance. Statistics are kept
/// in double whatever the data's scalar, so long streams of float data do
/// not lose precision. The initial count is a tiny pseudo-count (SB3's 1e-4)
/// with mean 0 and variance 1, so the first batch dominates at once.
class RunningMeanStd {
public:
    explicit RunningMeanStd(Index dim = 0, double initial_count = 1e-4)
        : mean_(Eigen::VectorXd::Zero(dim)), var_(Eigen::VectorXd::Ones(dim)), count_(initial_count) {
        if (dim < 0) throw InvalidArgument("RunningMeanStd: dim must be >= 0");
        if (!(initial_count > 0.0 && std::isfinite(initial_count)))
            throw InvalidArgument("RunningMeanStd: initial_count must be finite and > 0");
    }

    Index dim() const { return mean_.size(); }
    const Eigen::VectorXd& mean() const { return mean_; }
    const Eigen::VectorXd& var() const { return var_; }
    double count() const { return count_; }

    /// Merges a batch (dim x n, one sample per column). ShapeError on a wrong
    /// row count, NumericError (state unchanged) on a non-finite value.
    template <class Derived>
    void update(const Eigen::MatrixBase<Derived>& batch) {
        check_shape(batch, dim(), -1, "RunningMeanStd::update: batch");
        if (batch.cols() == 0) return;
        if (!batch.allFinite()) throw NumericError("RunningMeanStd::update: batch contains a non-finite value");
        const Eigen::MatrixXd x = batch.template cast<double>();
        const double n = static_cast<double>(x.cols());
        const Eigen::VectorXd bmean = x.rowwise().mean();
        const Eigen::VectorXd bvar = (x.colwise() - bmean).array().square().rowwise().sum().matrix() / n;
        const double total = count_ + n;
        const Eigen::VectorXd delta = bmean - mean_;
        mean_ += delta * (n / total);
        const Eigen::VectorXd m2 =
            var_ * count_ + bvar * n + delta.array().square().matrix() * (count_ * n / total);
        var_ = m2 / total;
        count_ = total;
    }

    /// The statistics of a mixture that draws from `a` with probability
    /// `weight_a` and from `b` otherwise, whatever their counts (their
    /// counts add): mean w m_a + (1 - w) m_b, variance w v_a + (1 - w) v_b
    /// + w (1 - w) (m_a - m_b)^2. With the weights of the counts it is the
    /// statistics of both streams together.
    static RunningMeanStd mixture(const RunningMeanStd& a, const RunningMeanStd& b, double weight_a) {
        if (a.dim() != b.dim())
            throw ShapeError("RunningMeanStd::mixture: dimensions differ (" + std::to_string(a.dim()) + " and " +
                             std::to_string(b.dim()) + ")");
        if (!(weight_a >= 0.0 && weight_a <= 1.0))
            throw InvalidArgument("RunningMeanStd::mixture: weight_a must lie in [0, 1] (got " +
                                  std::to_string(weight_a) + ")");
        RunningMeanStd m(a.dim());
        const double wb = 1.0 - weight_a;
        const Eigen::VectorXd delta = a.mean_ - b.mean_;
        m.mean_ = weight_a * a.mean_ + wb * b.mean_;
        m.var_ = weight_a * a.var_ + wb * b.var_ + (weight_a * wb) * delta.array().square().matrix();
        m.count_ = a.count_ + b.count_;
        return m;
    }

    /// `base` with each feature's variance raised, where it is smaller, to
    /// the mean square of `other`'s stream about base's mean (other's
    /// variance plus its mean's squared offset): a normaliser with these
    /// statistics keeps base's centre and scales, but no feature of
    /// other's samples lies more than about one scale unit from the centre
    /// on average. The counts add.
    static RunningMeanStd widened_to_cover(const RunningMeanStd& base, const RunningMeanStd& other) {
        if (base.dim() != other.dim())
            throw ShapeError("RunningMeanStd::widened_to_cover: dimensions differ (" + std::to_string(base.dim()) +
                             " and " + std::to_string(other.dim()) + ")");
        RunningMeanStd m = base;
        const Eigen::VectorXd second = other.var_ + (other.mean_ - base.mean_).array().square().matrix();
        m.var_ = base.var_.cwiseMax(second);
        m.count_ = base.count_ + other.count_;
        return m;
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_array(b + ".mean", mean_);
        w.write_array(b + ".var", var_);
        w.write_f64(b + ".count", count_);
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        Eigen::VectorXd mean = r.read_array<double>(b + ".mean", dim(), 1);
        Eigen::VectorXd var = r.read_array<double>(b + ".var", dim(), 1);
        const double count = r.read_f64(b + ".count");
        if ((var.array() < 0.0).any()) r.fail(b + ".var", "holds a negative variance");
        if (!(count > 0.0)) r.fail(b + ".count", "must be > 0");
        mean_ = std::move(mean);
        var_ = std::move(var);
        count_ = count;
    }

private:
    Eigen::VectorXd mean_;
    Eigen::VectorXd var_;
    double count_;
};

/// Observation normaliser options.
struct NormalizerOptions {
    bool enabled = true;    ///< false: normalize() returns its input unchanged
    double clip = 10.0;     ///< normalised values are clipped to [-clip, clip] (> 0)
    double epsilon = 1e-8;  ///< added to the variance before the square root (> 0)
};

/// Normalises observations as (x - mean) / sqrt(var + eps), clipped. The
/// statistics are updated from what the agent collects (and may be seeded
/// from demonstrations); freeze() stops updates, e.g. for evaluation. They
/// are part of the model and saved with it.
template <class S = float>
class ObservationNormalizer {
public:
    ObservationNormalizer() = default;
    explicit ObservationNormalizer(Index dim, NormalizerOptions opt = {}) : opt_(opt), stats_(dim) {
        if (!(opt_.clip > 0.0 && std::isfinite(opt_.clip)))
            throw InvalidArgument("NormalizerOptions: clip must be finite and > 0");
        if (!(opt_.epsilon > 0.0 && std::isfinite(opt_.epsilon)))
            throw InvalidArgument("NormalizerOptions: epsilon must be finite and > 0");
        refresh();
    }

    Index dim() const { return stats_.dim(); }
    bool enabled() const { return opt_.enabled; }
    bool frozen() const { return frozen_; }
    void freeze() { frozen_ = true; }
    void unfreeze() { frozen_ = false; }
    const NormalizerOptions& options() const { return opt_; }
    const RunningMeanStd& stats() const { return stats_; }

    /// Adds a batch (dim x n) to the statistics unless disabled or frozen.
    template <class Derived>
    void update(const Eigen::MatrixBase<Derived>& raw) {
        if (!opt_.enabled || frozen_) return;
        stats_.update(raw);
        refresh();
    }

    /// Adds a batch even when frozen (seeding from demonstrations before
    /// training starts, for instance); still a no-op when disabled.
    template <class Derived>
    void force_update(const Eigen::MatrixBase<Derived>& raw) {
        if (!opt_.enabled) return;
        stats_.update(raw);
        refresh();
    }

    /// Replaces the statistics, even when frozen (a fit computed elsewhere,
    /// e.g. a weighted mixture of demo sets); a no-op when disabled.
    /// ShapeError on a wrong dimension.
    void force_set(const RunningMeanStd& stats) {
        if (!opt_.enabled) return;
        if (stats.dim() != dim())
            throw ShapeError("ObservationNormalizer::force_set: statistics of dimension " +
                             std::to_string(stats.dim()) + ", expected " + std::to_string(dim()));
        stats_ = stats;
        refresh();
    }

    /// The normalised copy of a batch (dim x n).
    template <class Derived>
    Matrix<S> normalize(const Eigen::MatrixBase<Derived>& raw) const {
        check_shape(raw, dim(), -1, "ObservationNormalizer::normalize: observations");
        if (!opt_.enabled) return raw.template cast<S>();
        const S c = static_cast<S>(opt_.clip);
        Matrix<S> out = ((raw.template cast<S>().colwise() - mean_).array().colwise() * inv_std_.array()).matrix();
        return out.cwiseMax(-c).cwiseMin(c);
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_bool(b + ".enabled", opt_.enabled);
        w.write_f64(b + ".clip", opt_.clip);
        w.write_f64(b + ".epsilon", opt_.epsilon);
        w.write_bool(b + ".frozen", frozen_);
        stats_.save(w, b + ".stats");
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        NormalizerOptions o;
        o.enabled = r.read_bool(b + ".enabled");
        o.clip = r.read_f64(b + ".clip");
        o.epsilon = r.read_f64(b + ".epsilon");
        if (!(o.clip > 0.0) || !(o.epsilon > 0.0)) r.fail(b + ".clip", "clip and epsilon must be > 0");
        const bool frozen = r.read_bool(b + ".frozen");
        RunningMeanStd stats(dim());
        stats.load(r, b + ".stats");
        opt_ = o;
        frozen_ = frozen;
        stats_ = std::move(stats);
        refresh();
    }

private:
    // The scalar copies keep normalize() a single pass in the data's type.
    void refresh() {
        mean_ = stats_.mean().cast<S>();
        inv_std_ = (stats_.var().array() + opt_.epsilon).rsqrt().matrix().cast<S>();
    }

    NormalizerOptions opt_;
    RunningMeanStd stats_;
    bool frozen_ = false;
    Vector<S> mean_, inv_std_;
};

}  // namespace mpirl::nn
