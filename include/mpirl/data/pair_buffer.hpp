// mpirl/data/pair_buffer.hpp
// A bounded FIFO of (s, a) pairs, the discriminators' store of recent policy
// pairs, with sampling and checkpoints.
#pragma once

#include <algorithm>
#include <string>
#include <string_view>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::data {

/// A bounded FIFO of the most recent policy (s, a) pairs: the negatives of
/// the discriminators.
template <class S>
class PairBuffer {
public:
    PairBuffer(Index obs_dim, Index act_dim, Index capacity) : obs_(obs_dim, capacity), act_(act_dim, capacity) {
        if (capacity < 1) throw InvalidArgument("PairBuffer: capacity must be >= 1");
    }
    Index size() const { return size_; }
    Index capacity() const { return obs_.cols(); }

    void add(const Eigen::Ref<const Matrix<S>>& obs, const Eigen::Ref<const Matrix<S>>& act) {
        check_shape(obs, obs_.rows(), -1, "PairBuffer observations");
        check_shape(act, act_.rows(), obs.cols(), "PairBuffer actions");
        for (Index j = 0; j < obs.cols(); ++j) {
            obs_.col(next_) = obs.col(j);
            act_.col(next_) = act.col(j);
            next_ = (next_ + 1) % capacity();
            size_ = std::min(size_ + 1, capacity());
        }
    }
    /// Drops every stored pair and keeps exactly these (the current rollout
    /// only, as robot-learning's GAIL trains on); the capacity grows if they
    /// do not fit.
    void replace(const Eigen::Ref<const Matrix<S>>& obs, const Eigen::Ref<const Matrix<S>>& act) {
        check_shape(obs, obs_.rows(), -1, "PairBuffer observations");
        check_shape(act, act_.rows(), obs.cols(), "PairBuffer actions");
        if (obs.cols() > capacity()) {
            obs_.resize(Eigen::NoChange, obs.cols());
            act_.resize(Eigen::NoChange, obs.cols());
        }
        size_ = next_ = 0;
        add(obs, act);
    }
    /// The stored pairs (obs_dim x size, act_dim x size), in storage order.
    Matrix<S> observations() const { return obs_.leftCols(size_); }
    Matrix<S> actions() const { return act_.leftCols(size_); }

    void sample(Index n, Rng& rng, Matrix<S>& obs, Matrix<S>& act) const {
        if (size_ == 0) throw StateError("PairBuffer::sample: the buffer is empty");
        obs.resize(obs_.rows(), n);
        act.resize(act_.rows(), n);
        for (Index k = 0; k < n; ++k) {
            const Index j = rng.index(size_);
            obs.col(k) = obs_.col(j);
            act.col(k) = act_.col(j);
        }
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        w.write_i64(p + ".size", size_);
        w.write_i64(p + ".next", next_);
        w.write_array(p + ".obs", Matrix<S>(obs_.leftCols(size_)));
        w.write_array(p + ".act", Matrix<S>(act_.leftCols(size_)));
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        const Index size = r.read_i64(p + ".size"), next = r.read_i64(p + ".next");
        // A buffer that replace() grew beyond its capacity was saved full (next 0).
        const bool grown = size > capacity() && next == 0;
        if (size < 0 || (size > capacity() && !grown) || next < 0 || next >= std::max<Index>(capacity(), 1))
            r.fail(p + ".size", "does not fit a buffer of capacity " + std::to_string(capacity()));
        if (grown) {
            obs_.resize(Eigen::NoChange, size);
            act_.resize(Eigen::NoChange, size);
        }
        const Matrix<S> o = r.read_array<S>(p + ".obs", obs_.rows(), size);
        const Matrix<S> a = r.read_array<S>(p + ".act", act_.rows(), size);
        obs_.leftCols(size) = o;
        act_.leftCols(size) = a;
        size_ = size;
        next_ = next;
    }

private:
    Matrix<S> obs_, act_;
    Index size_ = 0, next_ = 0;
};

}  // namespace mpirl::data
