// mpirl/rl/replay_buffer.hpp
// A FIFO replay buffer of transitions for off-policy RL, and the mixture
// sampler that draws one batch from several buffers in fixed proportions (SQIL).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/dataset.hpp"

namespace mpirl::rl {

/// A sampled batch: the transitions plus, per column, 1 where s' is a true
/// terminal state (no bootstrap) and 0 otherwise (truncation bootstraps).
template <class S>
struct ReplaySample {
    TransitionBatch<S> batch;
    Vector<S> terminal;
    Vector<S> reward;  ///< the labelled rewards (sample_mixed fills them; empty after a plain sample)
    Index size() const { return batch.size(); }
};

/// Stores up to `capacity` transitions (s, a, s', true reward, terminal),
/// overwriting the oldest when full. Storage grows on demand, so a large
/// capacity costs memory only once it is used. Observations are stored raw.
template <class S = float>
class ReplayBuffer {
public:
    ReplayBuffer() = default;
    ReplayBuffer(Index obs_dim, Index act_dim, Index capacity)
        : obs_dim_(obs_dim), act_dim_(act_dim), capacity_(capacity) {
        if (obs_dim < 1 || act_dim < 1) throw InvalidArgument("ReplayBuffer: obs_dim and act_dim must be >= 1");
        if (capacity < 1) throw InvalidArgument("ReplayBuffer: capacity must be >= 1");
        obs_.resize(obs_dim, 0);
        act_.resize(act_dim, 0);
        next_obs_.resize(obs_dim, 0);
    }

    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }
    Index capacity() const { return capacity_; }
    Index size() const { return size_; }
    bool empty() const { return size_ == 0; }
    /// Transitions ever added (including overwritten ones).
    std::int64_t total_added() const { return added_; }

    /// Adds n transitions, one per column. `terminal` holds 0/1 per column.
    template <class D1, class D2, class D3, class D4>
    void add(const Eigen::MatrixBase<D1>& obs, const Eigen::MatrixBase<D2>& act, const Eigen::MatrixBase<D3>& next_obs,
             const Eigen::MatrixBase<D4>& env_reward, std::span<const std::uint8_t> terminal) {
        const Index n = obs.cols();
        check_shape(obs, obs_dim_, -1, "ReplayBuffer::add: obs");
        check_shape(act, act_dim_, n, "ReplayBuffer::add: act");
        check_shape(next_obs, obs_dim_, n, "ReplayBuffer::add: next_obs");
        if (env_reward.size() != n) throw ShapeError("ReplayBuffer::add: env_reward needs one entry per column");
        if (static_cast<Index>(terminal.size()) != n)
            throw ShapeError("ReplayBuffer::add: terminal needs one flag per column");
        check_finite(obs, "ReplayBuffer::add: obs");
        check_finite(act, "ReplayBuffer::add: act");
        check_finite(next_obs, "ReplayBuffer::add: next_obs");
        check_finite(env_reward, "ReplayBuffer::add: env_reward");
        for (Index j = 0; j < n; ++j) {
            reserve_for(pos_ + 1);
            obs_.col(pos_) = obs.col(j);
            act_.col(pos_) = act.col(j);
            next_obs_.col(pos_) = next_obs.col(j);
            rew_(pos_) = env_reward(j);
            term_(pos_) = terminal[static_cast<std::size_t>(j)] ? S(1) : S(0);
            pos_ = (pos_ + 1) % capacity_;
            size_ = std::min(size_ + 1, capacity_);
            ++added_;
        }
    }

    /// Adds a TransitionBatch (e.g. demonstrations) with its terminal flags.
    void add(const TransitionBatch<S>& b, std::span<const std::uint8_t> terminal) {
        add(b.obs, b.act, b.next_obs, b.env_reward, terminal);
    }

    /// Appends `n` transitions drawn uniformly with replacement to `out`
    /// starting at column `offset` (out must already have room).
    void sample_into(Index n, Rng& rng, ReplaySample<S>& out, Index offset) const {
        if (size_ == 0) throw StateError("ReplayBuffer::sample: the buffer is empty");
        for (Index j = 0; j < n; ++j) {
            const Index i = rng.index(size_);
            out.batch.obs.col(offset + j) = obs_.col(i);
            out.batch.act.col(offset + j) = act_.col(i);
            out.batch.next_obs.col(offset + j) = next_obs_.col(i);
            out.batch.env_reward(offset + j) = rew_(i);
            out.terminal(offset + j) = term_(i);
        }
    }

    /// n transitions drawn uniformly with replacement.
    ReplaySample<S> sample(Index n, Rng& rng) const {
        if (n < 1) throw InvalidArgument("ReplayBuffer::sample: n must be >= 1");
        ReplaySample<S> out = make_sample<S>(obs_dim_, act_dim_, n);
        sample_into(n, rng, out, 0);
        return out;
    }

    /// Stored transition i (0 = oldest still stored), for inspection.
    TransitionBatch<S> at(Index i) const {
        if (i < 0 || i >= size_) throw InvalidArgument("ReplayBuffer::at: index out of range");
        const Index k = size_ < capacity_ ? i : (pos_ + i) % capacity_;
        return {obs_.col(k), act_.col(k), next_obs_.col(k), Vector<S>::Constant(1, rew_(k))};
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b(prefix);
        w.write_i64(b + ".obs_dim", obs_dim_);
        w.write_i64(b + ".act_dim", act_dim_);
        w.write_i64(b + ".capacity", capacity_);
        w.write_i64(b + ".size", size_);
        w.write_i64(b + ".pos", pos_);
        w.write_i64(b + ".added", added_);
        w.write_array(b + ".obs", obs_.leftCols(size_));
        w.write_array(b + ".act", act_.leftCols(size_));
        w.write_array(b + ".next_obs", next_obs_.leftCols(size_));
        w.write_array(b + ".reward", rew_.head(size_));
        w.write_array(b + ".terminal", term_.head(size_));
    }

    /// Restores what save() wrote; the dimensions and capacity must match.
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b(prefix);
        auto expect = [&](const std::string& name, Index want) {
            const auto v = r.read_i64(name);
            if (v != want) r.fail(name, "is " + std::to_string(v) + ", this buffer has " + std::to_string(want));
        };
        expect(b + ".obs_dim", obs_dim_);
        expect(b + ".act_dim", act_dim_);
        expect(b + ".capacity", capacity_);
        const auto size = r.read_i64(b + ".size");
        const auto pos = r.read_i64(b + ".pos");
        const auto added = r.read_i64(b + ".added");
        if (size < 0 || size > capacity_) r.fail(b + ".size", "is outside [0, capacity]");
        if (pos < 0 || pos >= capacity_ || (size < capacity_ && pos != size)) r.fail(b + ".pos", "is inconsistent");
        if (added < size) r.fail(b + ".added", "is smaller than size");
        const auto n = static_cast<Index>(size);
        Matrix<S> obs = r.read_array<S>(b + ".obs", obs_dim_, n);
        Matrix<S> act = r.read_array<S>(b + ".act", act_dim_, n);
        Matrix<S> next_obs = r.read_array<S>(b + ".next_obs", obs_dim_, n);
        Vector<S> rew = r.read_array<S>(b + ".reward", n, 1);
        Vector<S> term = r.read_array<S>(b + ".terminal", n, 1);
        obs_ = std::move(obs);
        act_ = std::move(act);
        next_obs_ = std::move(next_obs);
        rew_ = std::move(rew);
        term_ = std::move(term);
        size_ = n;
        pos_ = static_cast<Index>(pos);
        added_ = added;
    }

    template <class T>
    static ReplaySample<T> make_sample(Index obs_dim, Index act_dim, Index n) {
        ReplaySample<T> s;
        s.batch.obs.resize(obs_dim, n);
        s.batch.act.resize(act_dim, n);
        s.batch.next_obs.resize(obs_dim, n);
        s.batch.env_reward.resize(n);
        s.terminal.resize(n);
        return s;
    }

private:
    void reserve_for(Index needed) {
        if (obs_.cols() >= needed) return;
        const Index cols = std::min(capacity_, std::max<Index>({needed, 2 * obs_.cols(), 1024}));
        obs_.conservativeResize(obs_dim_, cols);
        act_.conservativeResize(act_dim_, cols);
        next_obs_.conservativeResize(obs_dim_, cols);
        rew_.conservativeResize(cols);
        term_.conservativeResize(cols);
    }

    Index obs_dim_ = 0, act_dim_ = 0, capacity_ = 0;
    Index size_ = 0, pos_ = 0;
    std::int64_t added_ = 0;
    Matrix<S> obs_, act_, next_obs_;
    Vector<S> rew_, term_;
};

/// One source of a mixed batch: a buffer, its share of the batch, and how
/// its samples are rewarded: by the reward model (reward unset) or by a
/// constant (SQIL: 1 for demonstrations, 0 for everything else).
template <class S>
struct MixSource {
    const ReplayBuffer<S>* buffer = nullptr;
    double fraction = 1.0;        ///< share of each batch, > 0; fractions are normalised to sum to 1
    std::optional<S> reward;      ///< constant reward for this source; unset = the reward model labels it
};

/// Per-source sample counts for a batch of n: floor of each share, the
/// remainder handed out by largest fractional part (ties to the earlier
/// source), so 256 at 50/40/10 gives 128/102/26 every time.
template <class S>
std::vector<Index> mix_counts(std::span<const MixSource<S>> mix, Index n) {
    if (mix.empty()) throw InvalidArgument("mix_counts: no sources");
    double total = 0.0;
    for (std::size_t k = 0; k < mix.size(); ++k) {
        if (mix[k].buffer == nullptr) throw InvalidArgument("MixSource " + std::to_string(k) + ": buffer is null");
        if (!(mix[k].fraction > 0.0 && std::isfinite(mix[k].fraction)))
            throw InvalidArgument("MixSource " + std::to_string(k) + ": fraction must be finite and > 0");
        total += mix[k].fraction;
    }
    std::vector<Index> counts(mix.size());
    std::vector<double> rest(mix.size());
    Index used = 0;
    for (std::size_t k = 0; k < mix.size(); ++k) {
        const double share = mix[k].fraction / total * static_cast<double>(n);
        counts[k] = static_cast<Index>(std::floor(share));
        rest[k] = share - static_cast<double>(counts[k]);
        used += counts[k];
    }
    for (; used < n; ++used) {
        std::size_t best = 0;
        for (std::size_t k = 1; k < mix.size(); ++k)
            if (rest[k] > rest[best]) best = k;
        ++counts[best];
        rest[best] = -1.0;
    }
    return counts;
}

/// A batch of n drawn from several buffers in fixed proportions and
/// labelled into `reward`: samples from sources with a constant reward get
/// it, the rest are labelled together by `model` in one call (only the
/// model sees the Rng after sampling). Columns come in source order.
template <class S, class Model>
    requires RewardModel<Model, S>
ReplaySample<S> sample_mixed(std::span<const MixSource<S>> mix, Index n, Model& model, Rng& rng) {
    if (n < 1) throw InvalidArgument("sample_mixed: n must be >= 1");
    const std::vector<Index> counts = mix_counts(mix, n);
    const Index od = mix.front().buffer->obs_dim(), ad = mix.front().buffer->act_dim();
    for (std::size_t k = 0; k < mix.size(); ++k) {
        if (mix[k].buffer->obs_dim() != od || mix[k].buffer->act_dim() != ad)
            throw ShapeError("sample_mixed: source " + std::to_string(k) + " has different obs_dim/act_dim");
        if (counts[k] > 0 && mix[k].buffer->empty())
            throw StateError("sample_mixed: source " + std::to_string(k) + " is empty");
    }
    ReplaySample<S> out = ReplayBuffer<S>::template make_sample<S>(od, ad, n);
    Vector<S>& rewards = out.reward;
    rewards.resize(n);
    std::vector<Index> model_cols;
    Index offset = 0;
    for (std::size_t k = 0; k < mix.size(); ++k) {
        mix[k].buffer->sample_into(counts[k], rng, out, offset);
        for (Index j = offset; j < offset + counts[k]; ++j) {
            if (mix[k].reward)
                rewards(j) = *mix[k].reward;
            else
                model_cols.push_back(j);
        }
        offset += counts[k];
    }
    if (!model_cols.empty()) {
        const Index m = static_cast<Index>(model_cols.size());
        Vector<S> r;
        if (m == n) {
            r = model.label(out.batch, rng);
        } else {
            TransitionBatch<S> sub{Matrix<S>(od, m), Matrix<S>(ad, m), Matrix<S>(od, m), Vector<S>(m)};
            for (Index j = 0; j < m; ++j) {
                const Index c = model_cols[static_cast<std::size_t>(j)];
                sub.obs.col(j) = out.batch.obs.col(c);
                sub.act.col(j) = out.batch.act.col(c);
                sub.next_obs.col(j) = out.batch.next_obs.col(c);
                sub.env_reward(j) = out.batch.env_reward(c);
            }
            r = model.label(sub, rng);
        }
        check_shape(r, m, 1, "sample_mixed: rewards returned by the reward model");
        for (Index j = 0; j < m; ++j) rewards(model_cols[static_cast<std::size_t>(j)]) = r(j);
    }
    check_finite(rewards, "sample_mixed: rewards");
    return out;
}

/// A replay buffer holding every (s, a, s') of the given tasks' demos with
/// terminal = 0 (demos end by truncation; a terminal demo state would also
/// cut the value of expert behaviour short, the trap a fixed horizon avoids).
/// The demos' rewards are not stored (SQIL replaces them by constants).
template <class S>
ReplayBuffer<S> demo_replay_buffer(const data::MultiTaskDataset<S>& data, const std::vector<Index>& tasks) {
    Index n = 0;
    for (Index t : tasks) n += data.task(t).num_transitions();
    ReplayBuffer<S> buf(data.obs_dim(), data.act_dim(), std::max<Index>(n, 1));
    for (Index t : tasks) {
        TransitionBatch<S> tr = data.task(t).all_transitions();
        tr.env_reward.setZero();
        const std::vector<std::uint8_t> terminal(static_cast<std::size_t>(tr.size()), 0);
        buf.add(tr, std::span<const std::uint8_t>(terminal));
    }
    return buf;
}

}  // namespace mpirl::rl
