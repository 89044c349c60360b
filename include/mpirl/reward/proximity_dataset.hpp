// mpirl/reward/proximity_dataset.hpp
// The proximity dataset D_prox of MPIRL (paper section 4.2, Eq. 2-3): whole
// trajectories with a pseudo-label in [-1, 0] and an "expert" flag per state,
// and the backward relabelling that turns P's predictions into labels.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::reward {

/// Where a trajectory of the proximity dataset came from.
enum class ProximitySource : std::uint8_t {
    Target = 0,     ///< a demo of the target task: every state expert, label 0, never relabelled
    MultiTask = 1,  ///< a demo of another task: initial label -1, relabelled
    Policy = 2,     ///< a policy rollout segment: kept in a bounded FIFO, relabelled
};

/// How a backward pass combines a new label with the one already stored.
enum class RelabelMode : std::uint8_t {
    Overwrite = 0,  ///< the paper: the new label replaces the old one
    KeepMax = 1,    ///< keep the larger (closer to expert) of old and new
};

/// The label a policy segment's states start with when stored.
enum class PolicyLabel : std::uint8_t {
    Prediction = 0,  ///< the paper: P's current prediction
    Minimum = 1,     ///< -1, as goal proximity labels every agent state (ours for MPIRL)
};

/// Options of the proximity dataset and its relabelling. Defaults follow
/// docs/algorithms.md; `gamma` is per step and must be set from the horizon.
struct ProximityOptions {
    /// Per-step decrement of the proximity label (paper's gamma). The default
    /// 1/H with H = 1500 (Maze2D) makes the label reach -1 at one horizon.
    double gamma = 1.0 / 1500.0;
    /// Trajectories drawn per relabelling pass (paper's B).
    Index relabel_batch = 64;
    RelabelMode mode = RelabelMode::Overwrite;
    /// When the backward pass meets a state already flagged expert, restart
    /// the count from it (label 0 there, -gamma one step earlier, ...). The
    /// paper is silent; restarting keeps labels equal to "steps to the
    /// nearest expert state", which is what P is meant to predict.
    bool restart_at_expert = true;
    /// Bound on the number of policy states kept (oldest segments dropped).
    Index policy_capacity = 200000;
    /// Fraction of each training batch drawn from target-demo states (label 0);
    /// the rest is uniform over the other states. Negative: uniform over all.
    double target_fraction = 0.1;
    /// Initial label of stored policy states: P's prediction (the paper) or
    /// the minimum -1 (ours), which relabelling then raises only from an
    /// anchor D flags expert or P ranks higher.
    PolicyLabel policy_label = PolicyLabel::Prediction;
    /// Ours as an option: an anchor already flagged expert is tested again
    /// by D each time it is drawn, and loses its flag (and its label 0, for
    /// P's prediction) when D no longer calls it expert. Off: flags are for
    /// good, as the paper's relabelling reads.
    bool retest_flags = false;
};

template <class Scalar = float>
class ProximityDataset {
public:
    struct Trajectory {
        Matrix<Scalar> states;         // obs_dim x T
        Matrix<Scalar> actions;        // act_dim x T
        Vector<Scalar> labels;         // T, in [-1, 0]
        std::vector<std::uint8_t> expert;  // T flags
        ProximitySource source = ProximitySource::MultiTask;
        Index length() const { return states.cols(); }
    };

    ProximityDataset(Index obs_dim, Index act_dim, ProximityOptions options = {})
        : obs_dim_(obs_dim), act_dim_(act_dim), opt_(options) {
        if (obs_dim <= 0 || act_dim <= 0) throw InvalidArgument("ProximityDataset: dims must be positive");
        if (!(opt_.gamma > 0.0) || !(opt_.gamma <= 1.0))
            throw InvalidArgument("ProximityDataset: gamma must lie in (0, 1], got " + std::to_string(opt_.gamma));
        if (opt_.relabel_batch <= 0) throw InvalidArgument("ProximityDataset: relabel_batch must be positive");
        if (opt_.policy_capacity <= 0) throw InvalidArgument("ProximityDataset: policy_capacity must be positive");
        if (opt_.target_fraction > 1.0)
            throw InvalidArgument("ProximityDataset: target_fraction must be <= 1");
    }

    const ProximityOptions& options() const { return opt_; }
    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }

    /// A target-task demo: all states expert, label 0.
    void add_target(const Eigen::Ref<const Matrix<Scalar>>& states, const Eigen::Ref<const Matrix<Scalar>>& actions) {
        add(states, actions, ProximitySource::Target, Scalar(0));
    }
    /// A demo of another task: initial label -1 (unreachable until relabelled).
    void add_multitask(const Eigen::Ref<const Matrix<Scalar>>& states,
                       const Eigen::Ref<const Matrix<Scalar>>& actions) {
        add(states, actions, ProximitySource::MultiTask, Scalar(-1));
    }
    /// A policy segment with initial labels (the paper stores P's current
    /// prediction; with PolicyLabel::Minimum they are ignored and every label
    /// is -1); the oldest policy segments are dropped beyond capacity.
    void add_policy(const Eigen::Ref<const Matrix<Scalar>>& states, const Eigen::Ref<const Matrix<Scalar>>& actions,
                    const Eigen::Ref<const Vector<Scalar>>& initial_labels) {
        check_shape(initial_labels, states.cols(), 1, "ProximityDataset::add_policy labels");
        add(states, actions, ProximitySource::Policy, Scalar(-1));
        if (opt_.policy_label == PolicyLabel::Prediction)
            trajectories_.back().labels = initial_labels.cwiseMax(Scalar(-1)).cwiseMin(Scalar(0));
        policy_states_ += states.cols();
        while (policy_states_ > opt_.policy_capacity) drop_oldest_policy();
    }

    Index num_trajectories() const { return static_cast<Index>(trajectories_.size()); }
    Index num_states() const { return total_states_; }
    Index num_target_states() const { return target_states_; }
    Index num_policy_states() const { return policy_states_; }
    const Trajectory& trajectory(Index i) const { return trajectories_.at(static_cast<std::size_t>(i)); }

    /// Backward relabelling (paper Eq. 3), one pass. Draws `relabel_batch`
    /// non-target trajectories uniformly, one index t in each, evaluates the
    /// anchors in one batch: `is_expert(states, actions)` (e.g. D(s,a) >
    /// c_thresh; returns a vector of 0/1 flags) and `predict(states)` (P(s)).
    /// Anchor label y = 0 for expert states (which are then flagged and never
    /// relabelled again), else P(s_t); then label(s_{t-k}) = max(-1, y - gamma k).
    /// Returns the number of anchors newly flagged expert. With retest_flags
    /// a flagged anchor that D no longer calls expert is unflagged first.
    template <class Predict, class IsExpert>
    Index relabel(Predict&& predict, IsExpert&& is_expert, Rng& rng) {
        return relabel_impl(std::forward<Predict>(predict), std::forward<IsExpert>(is_expert), rng, opt_.retest_flags);
    }

private:
    template <class Predict, class IsExpert>
    Index relabel_impl(Predict&& predict, IsExpert&& is_expert, Rng& rng, bool retest) {
        std::vector<std::size_t> candidates;
        candidates.reserve(trajectories_.size());
        for (std::size_t i = 0; i < trajectories_.size(); ++i)
            if (trajectories_[i].source != ProximitySource::Target && trajectories_[i].length() > 0)
                candidates.push_back(i);
        if (candidates.empty()) return 0;
        const Index b = opt_.relabel_batch;
        std::vector<std::size_t> which(static_cast<std::size_t>(b));
        std::vector<Index> at(static_cast<std::size_t>(b));
        Matrix<Scalar> s(obs_dim_, b), a(act_dim_, b);
        for (Index j = 0; j < b; ++j) {
            const std::size_t tr = candidates[static_cast<std::size_t>(rng.index(static_cast<Index>(candidates.size())))];
            const Index t = rng.index(trajectories_[tr].length());
            which[static_cast<std::size_t>(j)] = tr;
            at[static_cast<std::size_t>(j)] = t;
            s.col(j) = trajectories_[tr].states.col(t);
            a.col(j) = trajectories_[tr].actions.col(t);
        }
        const Vector<Scalar> pred = predict(s);
        const auto flags = is_expert(s, a);
        check_shape(pred, b, 1, "ProximityDataset::relabel prediction");
        if (static_cast<Index>(flags.size()) != b)
            throw ShapeError("ProximityDataset::relabel: is_expert returned " + std::to_string(flags.size()) +
                             " flags for " + std::to_string(b) + " anchors");
        check_finite(pred, "ProximityDataset::relabel prediction");
        Index newly_expert = 0;
        for (Index j = 0; j < b; ++j) {
            const auto tr = static_cast<Index>(which[static_cast<std::size_t>(j)]);
            const Index t = at[static_cast<std::size_t>(j)];
            const bool was_expert = trajectories_[static_cast<std::size_t>(tr)].expert[static_cast<std::size_t>(t)];
            const bool flag = flags[static_cast<std::size_t>(j)] != 0;
            if (flag && !was_expert) ++newly_expert;
            relabel_from(tr, t, flag, static_cast<double>(pred(j)), retest);
        }
        return newly_expert;
    }

public:
    /// One backward relabelling from state t of trajectory `traj`. The anchor
    /// is y = 0 if the state is (or is now found to be) expert, in which case
    /// it is flagged (for good unless `retest`: then a flagged anchor that is
    /// not found expert now is unflagged); else y = clamp(prediction, -1, 0).
    /// Earlier states get max(-1, y - gamma k), combined with their old label
    /// by the relabel mode; flagged states keep 0 (and restart the count when
    /// `restart_at_expert`). Target trajectories are never changed.
    void relabel_from(Index traj, Index t, bool anchor_is_expert, double prediction, bool retest = false) {
        if (traj < 0 || traj >= num_trajectories())
            throw InvalidArgument("ProximityDataset::relabel_from: no trajectory " + std::to_string(traj));
        Trajectory& tr = trajectories_[static_cast<std::size_t>(traj)];
        if (t < 0 || t >= tr.length())
            throw InvalidArgument("ProximityDataset::relabel_from: index " + std::to_string(t) +
                                  " outside a trajectory of length " + std::to_string(tr.length()));
        if (tr.source == ProximitySource::Target) return;
        double y;
        const bool unflag = retest && !anchor_is_expert && tr.expert[static_cast<std::size_t>(t)];
        if (unflag) {
            if (!std::isfinite(prediction))
                throw NumericError("ProximityDataset::relabel_from: non-finite prediction");
            tr.expert[static_cast<std::size_t>(t)] = 0;
            y = std::clamp(prediction, -1.0, 0.0);
            tr.labels(t) = static_cast<Scalar>(y);
        } else if (tr.expert[static_cast<std::size_t>(t)]) {
            y = 0.0;
        } else if (anchor_is_expert) {
            tr.expert[static_cast<std::size_t>(t)] = 1;
            tr.labels(t) = Scalar(0);
            y = 0.0;
        } else {
            if (!std::isfinite(prediction))
                throw NumericError("ProximityDataset::relabel_from: non-finite prediction");
            y = std::clamp(prediction, -1.0, 0.0);
            tr.labels(t) = combine(tr.labels(t), y);
        }
        backward_pass(tr, t, y);
    }

    /// Relabelling without a discriminator (pretraining): only states already
    /// flagged expert anchor at 0 (and keep their flags).
    template <class Predict>
    Index relabel(Predict&& predict, Rng& rng) {
        return relabel_impl(std::forward<Predict>(predict),
                       [](const Matrix<Scalar>& s, const Matrix<Scalar>&) {
                           return std::vector<std::uint8_t>(static_cast<std::size_t>(s.cols()), 0);
                       },
                       rng, false);
    }

    /// A training batch for P: states (obs_dim x n) and their labels (n).
    /// `target_fraction` of it from target states (label 0), the rest
    /// uniform over the other states; uniform over all states when the
    /// fraction is negative or one of the two groups is empty.
    void sample(Index n, Rng& rng, Matrix<Scalar>& states, Vector<Scalar>& labels) const {
        if (n <= 0) throw InvalidArgument("ProximityDataset::sample: n must be positive");
        if (total_states_ == 0) throw StateError("ProximityDataset::sample: the dataset is empty");
        rebuild_index();
        states.resize(obs_dim_, n);
        labels.resize(n);
        const Index other = total_states_ - target_states_;
        const bool mixed = opt_.target_fraction >= 0.0 && target_states_ > 0 && other > 0;
        for (Index j = 0; j < n; ++j) {
            const std::vector<Group>* group = &all_;
            Index flat;
            if (mixed) {
                const bool from_target = rng.uniform() < opt_.target_fraction;
                group = from_target ? &target_ : &other_;
                flat = rng.index(from_target ? target_states_ : other);
            } else {
                flat = rng.index(total_states_);
            }
            const auto [tr, t] = locate(*group, flat);
            states.col(j) = tr->states.col(t);
            labels(j) = tr->labels(t);
        }
    }

    /// `n` policy states drawn uniformly (with their labels), for probes of
    /// P's drift from its labels; StateError if no policy state is stored.
    void sample_policy(Index n, Rng& rng, Matrix<Scalar>& states, Vector<Scalar>& labels) const {
        if (n <= 0) throw InvalidArgument("ProximityDataset::sample_policy: n must be positive");
        if (policy_states_ == 0) throw StateError("ProximityDataset::sample_policy: no policy states stored");
        std::vector<Group> policy;
        Index end = 0;
        for (std::size_t i = 0; i < trajectories_.size(); ++i)
            if (trajectories_[i].source == ProximitySource::Policy) policy.push_back({end += trajectories_[i].length(), i});
        states.resize(obs_dim_, n);
        labels.resize(n);
        for (Index j = 0; j < n; ++j) {
            const auto [tr, t] = locate(policy, rng.index(policy_states_));
            states.col(j) = tr->states.col(t);
            labels(j) = tr->labels(t);
        }
    }

    /// States of pool demos and policy segments flagged expert so far.
    Index num_flagged() const {
        Index n = 0;
        for (const auto& tr : trajectories_)
            if (tr.source != ProximitySource::Target)
                n += static_cast<Index>(std::count(tr.expert.begin(), tr.expert.end(), std::uint8_t{1}));
        return n;
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        w.write_u64(p + ".obs_dim", static_cast<std::uint64_t>(obs_dim_));
        w.write_u64(p + ".act_dim", static_cast<std::uint64_t>(act_dim_));
        w.write_u64(p + ".count", trajectories_.size());
        for (std::size_t i = 0; i < trajectories_.size(); ++i) {
            const auto& tr = trajectories_[i];
            const std::string q = p + ".traj" + std::to_string(i);
            w.write_u64(q + ".source", static_cast<std::uint64_t>(tr.source));
            w.write_array(q + ".states", tr.states);
            w.write_array(q + ".actions", tr.actions);
            w.write_array(q + ".labels", tr.labels);
            w.write_bytes(q + ".expert", tr.expert.data(), tr.expert.size());
        }
    }

    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        if (static_cast<Index>(r.read_u64(p + ".obs_dim")) != obs_dim_ ||
            static_cast<Index>(r.read_u64(p + ".act_dim")) != act_dim_)
            r.fail(p, "was saved with different observation/action dimensions");
        const std::size_t count = r.read_count(p + ".count", 5);  // 5 records per trajectory
        std::deque<Trajectory> loaded;
        for (std::size_t i = 0; i < count; ++i) {
            const std::string q = p + ".traj" + std::to_string(i);
            Trajectory tr;
            const auto src = r.read_u64(q + ".source");
            if (src > 2) r.fail(q + ".source", "is not a valid source");
            tr.source = static_cast<ProximitySource>(src);
            tr.states = r.read_array<Scalar>(q + ".states", obs_dim_, -1);
            tr.actions = r.read_array<Scalar>(q + ".actions", act_dim_, tr.states.cols());
            tr.labels = r.read_array<Scalar>(q + ".labels", tr.states.cols(), 1);
            tr.expert = r.read_bytes(q + ".expert");
            if (static_cast<Index>(tr.expert.size()) != tr.states.cols())
                r.fail(q + ".expert", "has the wrong length");
            if ((tr.labels.array() < Scalar(-1)).any() || (tr.labels.array() > Scalar(0)).any())
                r.fail(q + ".labels", "holds labels outside [-1, 0]");
            loaded.push_back(std::move(tr));
        }
        trajectories_ = std::move(loaded);
        recount();
    }

private:
    struct Group {
        Index end;          // cumulative number of states up to and including this trajectory
        std::size_t index;  // position in trajectories_
    };

    /// The trajectory and step of the flat state index `flat` within `group`
    /// (the first trajectory whose cumulative end exceeds it).
    std::pair<const Trajectory*, Index> locate(const std::vector<Group>& group, Index flat) const {
        const auto it = std::upper_bound(group.begin(), group.end(), flat,
                                         [](Index f, const Group& g) { return f < g.end; });
        const Trajectory& tr = trajectories_[it->index];
        return {&tr, flat - (it->end - tr.length())};
    }

    void rebuild_index() const {
        if (!index_dirty_) return;
        all_.clear();
        target_.clear();
        other_.clear();
        Index ea = 0, et = 0, eo = 0;
        for (std::size_t i = 0; i < trajectories_.size(); ++i) {
            const Index len = trajectories_[i].length();
            all_.push_back({ea += len, i});
            if (trajectories_[i].source == ProximitySource::Target)
                target_.push_back({et += len, i});
            else
                other_.push_back({eo += len, i});
        }
        index_dirty_ = false;
    }

    void add(const Eigen::Ref<const Matrix<Scalar>>& states, const Eigen::Ref<const Matrix<Scalar>>& actions,
             ProximitySource source, Scalar initial) {
        check_shape(states, obs_dim_, -1, "ProximityDataset: trajectory states");
        check_shape(actions, act_dim_, states.cols(), "ProximityDataset: trajectory actions");
        if (states.cols() == 0) throw InvalidArgument("ProximityDataset: empty trajectory");
        check_finite(states, "ProximityDataset: trajectory states");
        check_finite(actions, "ProximityDataset: trajectory actions");
        Trajectory tr;
        tr.states = states;
        tr.actions = actions;
        tr.labels = Vector<Scalar>::Constant(states.cols(), initial);
        tr.expert.assign(static_cast<std::size_t>(states.cols()), source == ProximitySource::Target ? 1 : 0);
        tr.source = source;
        total_states_ += states.cols();
        if (source == ProximitySource::Target) target_states_ += states.cols();
        trajectories_.push_back(std::move(tr));
        index_dirty_ = true;
    }

    void drop_oldest_policy() {
        for (auto it = trajectories_.begin(); it != trajectories_.end(); ++it) {
            if (it->source == ProximitySource::Policy) {
                policy_states_ -= it->length();
                total_states_ -= it->length();
                trajectories_.erase(it);
                index_dirty_ = true;
                return;
            }
        }
    }

    void recount() {
        index_dirty_ = true;
        total_states_ = target_states_ = policy_states_ = 0;
        for (const auto& tr : trajectories_) {
            total_states_ += tr.length();
            if (tr.source == ProximitySource::Target) target_states_ += tr.length();
            if (tr.source == ProximitySource::Policy) policy_states_ += tr.length();
        }
    }

    Scalar combine(Scalar old_label, double fresh) const {
        const auto f = static_cast<Scalar>(fresh);
        return opt_.mode == RelabelMode::KeepMax ? std::max(old_label, f) : f;
    }

    void backward_pass(Trajectory& tr, Index t, double y) {
        Index k = 0;
        for (Index i = t - 1; i >= 0; --i) {
            ++k;
            if (tr.expert[static_cast<std::size_t>(i)]) {
                if (opt_.restart_at_expert) {
                    y = 0.0;
                    k = 0;
                }
                continue;  // expert states keep label 0
            }
            tr.labels(i) = combine(tr.labels(i), std::max(-1.0, y - opt_.gamma * static_cast<double>(k)));
        }
    }

    Index obs_dim_, act_dim_;
    ProximityOptions opt_;
    std::deque<Trajectory> trajectories_;
    Index total_states_ = 0, target_states_ = 0, policy_states_ = 0;
    mutable std::vector<Group> all_, target_, other_;
    mutable bool index_dirty_ = true;
};

}  // namespace mpirl::reward
