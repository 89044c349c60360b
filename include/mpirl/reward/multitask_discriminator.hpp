// mpirl/reward/multitask_discriminator.hpp
// MPIRL's multi-task discriminator D(tau, s, a) (paper section 4.1, Eq. 1;
// appendix C.4), also the offline reward of DVD (Chen et al. 2021): a 2-layer
// LSTM encodes the demo tau = [s_t, a_t]_t, an MLP head scores [e(tau), s, a].
// Label 1 = expert behaviour for the task demonstrated by tau.
#pragma once

#include <algorithm>
#include <cmath>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/nn/adam.hpp"
#include "mpirl/nn/clip.hpp"
#include "mpirl/nn/loss.hpp"
#include "mpirl/nn/gradient_penalty.hpp"
#include "mpirl/nn/lstm.hpp"
#include "mpirl/nn/math.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/nn/normalizer.hpp"
#include "mpirl/reward/discriminator.hpp"

namespace mpirl::reward {

struct MultiTaskDiscriminatorOptions {
    Index lstm_hidden = 128;                           ///< paper C.4
    Index lstm_layers = 2;                             ///< paper C.4
    std::vector<Index> head_hidden = {256, 256};       ///< paper C.4: as P's network
    nn::Activation activation = nn::Activation::Tanh;  ///< paper C.4
    double lr = 1e-3;                                  ///< paper C.4: reward-model lr
    double max_grad_norm = 1.0;                        ///< global clip over LSTM + head; 0 = none
    /// Demo subsampling: every `demo_stride`-th step is encoded; if that is
    /// still more than `demo_max_length` steps, the stride grows so that the
    /// whole demo fits in demo_max_length steps (a 1500-step Maze2D demo
    /// becomes 150 steps at the defaults).
    Index demo_stride = 10;
    Index demo_max_length = 200;
    /// Positives drawn per task per update (and as many negatives).
    Index positives_per_task = 64;
    /// Share of the negatives that come from the policy buffer when one is
    /// given (the rest are other tasks' demo pairs). Paper: both kinds.
    double policy_negative_fraction = 0.5;
    /// The head's input beside the demo embedding: (s, a), the paper's, or
    /// s alone (ours; false holds the action inputs at 0 after scaling, so
    /// D(tau, s) cannot tell pairs apart by the action). The demo encoder
    /// reads (s, a) either way.
    bool head_sees_action = true;
    /// Ours, off by default (0): the weight of a gradient penalty on the
    /// head's logit with respect to its (s, a) inputs (s alone without
    /// head_sees_action), at interpolates of each group's positives and
    /// negatives under the group's demo embedding; it reaches the encoder
    /// through the embedding's part of the head's input (nn/gradient_penalty.hpp).
    double grad_penalty = 0.0;
    double grad_penalty_target = 1.0;  ///< 1 two-sided (WGAN-GP), 0 zero-centred
    /// Ours, off by default: BCE targets 1 - eps and eps, eps in [0, 0.5).
    double label_smoothing = 0.0;
    /// Ours, off by default: the standard deviation of Gaussian noise added
    /// to the head's standardised (s, a) training inputs (s alone without
    /// head_sees_action; not to the demo embedding, nor when scoring).
    double instance_noise = 0.0;
};

/// One group of a training batch: pairs scored against one encoded demo.
template <class S>
struct DiscriminatorGroup {
    Index sequence = 0;      ///< which of the encoded sequences conditions this group
    Matrix<S> obs, act;      ///< obs_dim x n, act_dim x n (raw, unscaled)
    Vector<S> labels;        ///< n, 1 = expert of that demo's task, 0 = not
};

struct MultiTaskDiscriminatorStats {
    double loss = 0.0;
    double expert_accuracy = 0.0;  ///< positives with D > 0.5
    double other_accuracy = 0.0;   ///< negatives with D < 0.5
    Index samples = 0;
    bool penalised = false;        ///< a gradient penalty was part of the step
    double gradient_penalty = 0.0; ///< its value (weighted), when penalised
};

template <class Scalar = float>
class MultiTaskDiscriminator {
public:
    MultiTaskDiscriminator(Index obs_dim, Index act_dim, MultiTaskDiscriminatorOptions options, Rng& rng)
        : opt_(std::move(options)),
          obs_dim_(obs_dim),
          act_dim_(act_dim),
          encoder_(checked_dim(obs_dim, act_dim), opt_.lstm_hidden, opt_.lstm_layers, rng),
          head_(opt_.lstm_hidden + obs_dim + act_dim, opt_.head_hidden, 1, opt_.activation, nn::Activation::Identity,
                rng),
          enc_adam_(nn::AdamOptions{opt_.lr}),
          head_adam_(nn::AdamOptions{opt_.lr}),
          scaler_(obs_dim + act_dim) {
        if (opt_.demo_stride <= 0 || opt_.demo_max_length <= 0)
            throw InvalidArgument("MultiTaskDiscriminatorOptions: demo_stride and demo_max_length must be positive");
        if (opt_.positives_per_task <= 0)
            throw InvalidArgument("MultiTaskDiscriminatorOptions: positives_per_task must be positive");
        if (!(opt_.policy_negative_fraction >= 0.0 && opt_.policy_negative_fraction <= 1.0))
            throw InvalidArgument("MultiTaskDiscriminatorOptions: policy_negative_fraction must lie in [0, 1]");
        if (opt_.max_grad_norm < 0.0) throw InvalidArgument("MultiTaskDiscriminatorOptions: max_grad_norm must be >= 0");
        detail::check_regularisers(opt_, "MultiTaskDiscriminatorOptions");
        scaler_.freeze();
    }

    Index obs_dim() const { return obs_dim_; }
    Index act_dim() const { return act_dim_; }
    const MultiTaskDiscriminatorOptions& options() const { return opt_; }
    nn::Lstm<Scalar>& encoder() { return encoder_; }
    nn::Mlp<Scalar>& head() { return head_; }

    /// Fixes the standardisation of [s, a] (used for the demo sequences and
    /// the scored pairs alike) from representative data; clears cached sequences.
    void fit_input_scaler(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act) {
        scaler_ = nn::ObservationNormalizer<Scalar>(obs_dim_ + act_dim_);
        scaler_.force_update(stack(obs, act, "MultiTaskDiscriminator::fit_input_scaler"));
        scaler_.freeze();
        cache_.clear();
    }

    /// The encoder input of a demo: scaled [s_t; a_t] at the strided steps.
    Matrix<Scalar> make_sequence(const Eigen::Ref<const Matrix<Scalar>>& obs,
                                 const Eigen::Ref<const Matrix<Scalar>>& act) const {
        const Index T = act.cols();
        if (T == 0) throw InvalidArgument("MultiTaskDiscriminator::make_sequence: empty demo");
        if (obs.cols() < T)
            throw ShapeError("MultiTaskDiscriminator::make_sequence: " + std::to_string(obs.cols()) +
                             " observations for " + std::to_string(T) + " actions");
        Index stride = opt_.demo_stride;
        if ((T + stride - 1) / stride > opt_.demo_max_length) stride = (T + opt_.demo_max_length - 1) / opt_.demo_max_length;
        const Index L = (T + stride - 1) / stride;
        Matrix<Scalar> x(obs_dim_ + act_dim_, L);
        for (Index k = 0; k < L; ++k) {
            x.col(k).head(obs_dim_) = obs.col(k * stride);
            x.col(k).tail(act_dim_) = act.col(k * stride);
        }
        return scaler_.normalize(x);
    }

    /// The cached encoder input of demo `index` of task `task` in `data`
    /// (datasets are immutable while training, so the cache is keyed by position).
    const Matrix<Scalar>& sequence(const data::MultiTaskDataset<Scalar>& data, Index task, Index index) {
        const auto key = std::make_pair(task, index);
        auto it = cache_.find(key);
        if (it == cache_.end()) {
            const auto& d = data.task(task).demo(index);
            it = cache_.emplace(key, make_sequence(d.observations(), d.actions())).first;
        }
        return it->second;
    }

    /// Embeddings (lstm_hidden x k) of encoder inputs.
    Matrix<Scalar> embed(std::span<const Matrix<Scalar>> seqs) { return encoder_.forward(seqs); }

    /// Logits of pairs conditioned on one demo's embedding `e` (lstm_hidden).
    Vector<Scalar> logits_given(const Eigen::Ref<const Vector<Scalar>>& e, const Eigen::Ref<const Matrix<Scalar>>& obs,
                                const Eigen::Ref<const Matrix<Scalar>>& act) {
        check_shape(e, opt_.lstm_hidden, 1, "MultiTaskDiscriminator::logits_given embedding");
        const Matrix<Scalar> sa = head_pairs(obs, act, "MultiTaskDiscriminator::logits_given");
        head_in_.resize(head_.in_dim(), sa.cols());
        head_in_.topRows(opt_.lstm_hidden) = e.replicate(1, sa.cols());
        head_in_.bottomRows(obs_dim_ + act_dim_) = sa;
        return head_.forward(head_in_).row(0).transpose();
    }

    /// D's logit z(tau, s, a) for one encoder input tau and a batch of pairs.
    Vector<Scalar> logits(const Matrix<Scalar>& seq, const Eigen::Ref<const Matrix<Scalar>>& obs,
                          const Eigen::Ref<const Matrix<Scalar>>& act) {
        const Matrix<Scalar> e = embed(std::span<const Matrix<Scalar>>(&seq, 1));
        return logits_given(e.col(0), obs, act);
    }

    /// D(tau, s, a) = sigmoid(z) for one encoder input tau and a batch of pairs.
    Vector<Scalar> probability(const Matrix<Scalar>& seq, const Eigen::Ref<const Matrix<Scalar>>& obs,
                               const Eigen::Ref<const Matrix<Scalar>>& act) {
        Vector<Scalar> z = logits(seq, obs, act);
        for (Index i = 0; i < z.size(); ++i) z(i) = nn::sigmoid(z(i));
        return z;
    }

    /// One Adam step of BCE over groups of pairs, each scored against one of
    /// `seqs`; each distinct sequence is encoded once, all together. Positives
    /// and negatives weigh half of the loss each. With grad_penalty > 0 the
    /// step also descends the penalty at interpolates of the k-th positive
    /// and the k-th negative of each group (as many as the smaller side has),
    /// drawn from `rng`; instance noise draws from it too (StateError without
    /// one when either is on).
    MultiTaskDiscriminatorStats update(std::span<const Matrix<Scalar>> seqs,
                                       const std::vector<DiscriminatorGroup<Scalar>>& groups, Rng* rng = nullptr) {
        if (seqs.empty() || groups.empty()) throw InvalidArgument("MultiTaskDiscriminator::update: empty batch");
        if ((opt_.grad_penalty > 0.0 || opt_.instance_noise > 0.0) && !rng)
            throw StateError("MultiTaskDiscriminator::update: a gradient penalty or instance noise needs an Rng");
        Index n = 0, npos = 0;
        for (const auto& g : groups) {
            if (g.sequence < 0 || g.sequence >= static_cast<Index>(seqs.size()))
                throw InvalidArgument("MultiTaskDiscriminator::update: group refers to sequence " +
                                      std::to_string(g.sequence) + " of " + std::to_string(seqs.size()));
            check_shape(g.labels, g.obs.cols(), 1, "MultiTaskDiscriminator::update labels");
            n += g.obs.cols();
            npos += static_cast<Index>((g.labels.array() > Scalar(0.5)).count());
        }
        const Index nneg = n - npos;
        if (npos == 0 || nneg == 0)
            throw InvalidArgument("MultiTaskDiscriminator::update: need both expert and non-expert pairs");
        const Matrix<Scalar>& E = encoder_.forward(seqs);
        head_in_.resize(head_.in_dim(), n);
        Matrix<Scalar> y(1, n), w(1, n);
        const auto wp = static_cast<Scalar>(0.5 * double(n) / double(npos));
        const auto wn = static_cast<Scalar>(0.5 * double(n) / double(nneg));
        Index c = 0;
        for (const auto& g : groups) {
            const Index m = g.obs.cols();
            head_in_.block(0, c, opt_.lstm_hidden, m) = E.col(g.sequence).replicate(1, m);
            head_in_.block(opt_.lstm_hidden, c, obs_dim_ + act_dim_, m) =
                head_pairs(g.obs, g.act, "MultiTaskDiscriminator::update");
            const auto eps = static_cast<Scalar>(opt_.label_smoothing);
            for (Index j = 0; j < m; ++j) {
                y(0, c + j) = g.labels(j) * (Scalar(1) - Scalar(2) * eps) + eps;
                w(0, c + j) = g.labels(j) > Scalar(0.5) ? wp : wn;
            }
            c += m;
        }
        if (opt_.instance_noise > 0.0)  // on the (s, a) rows (s alone for the state-only head), not the embedding
            detail::add_instance_noise<Scalar>(
                head_in_.middleRows(opt_.lstm_hidden, obs_dim_ + (opt_.head_sees_action ? act_dim_ : 0)).leftCols(n),
                opt_.instance_noise, *rng);
        const Matrix<Scalar>& z = head_.forward(head_in_);
        MultiTaskDiscriminatorStats st;
        st.samples = n;
        st.loss = static_cast<double>(nn::bce_with_logits(z, y, w, grad_));
        Index right_pos = 0, right_neg = 0;
        for (Index j = 0; j < n; ++j) {
            if (y(0, j) > Scalar(0.5)) right_pos += z(0, j) > Scalar(0);
            else right_neg += z(0, j) < Scalar(0);
        }
        st.expert_accuracy = double(right_pos) / double(npos);
        st.other_accuracy = double(right_neg) / double(nneg);
        head_.zero_grad();
        encoder_.zero_grad();
        const Matrix<Scalar>& dx = head_.backward(grad_);
        Matrix<Scalar> dE = Matrix<Scalar>::Zero(opt_.lstm_hidden, static_cast<Index>(seqs.size()));
        c = 0;
        for (const auto& g : groups) {
            const Index m = g.obs.cols();
            dE.col(g.sequence) += dx.block(0, c, opt_.lstm_hidden, m).rowwise().sum();
            c += m;
        }
        if (opt_.grad_penalty > 0.0) {
            st.gradient_penalty = penalty_step(E, groups, *rng, dE);
            st.penalised = true;
        }
        encoder_.backward(dE);
        if (opt_.max_grad_norm > 0.0) clip_all(static_cast<Scalar>(opt_.max_grad_norm));
        enc_adam_.step(encoder_.parameters(), encoder_.gradients());
        head_adam_.step(head_.parameters(), head_.gradients());
        return st;
    }

    /// The gradient penalty of `update` alone at these groups, with no step:
    /// zeroes the head's and the encoder's gradients, adds the penalty's to
    /// them and returns it (0 when grad_penalty is 0). For checks and probes.
    double penalty_gradient(std::span<const Matrix<Scalar>> seqs, const std::vector<DiscriminatorGroup<Scalar>>& groups,
                            Rng& rng) {
        for (const auto& g : groups)
            if (g.sequence < 0 || g.sequence >= static_cast<Index>(seqs.size()))
                throw InvalidArgument("MultiTaskDiscriminator::penalty_gradient: group refers to sequence " +
                                      std::to_string(g.sequence) + " of " + std::to_string(seqs.size()));
        head_.zero_grad();
        encoder_.zero_grad();
        if (opt_.grad_penalty == 0.0) return 0.0;
        const Matrix<Scalar> E = encoder_.forward(seqs);
        Matrix<Scalar> dE = Matrix<Scalar>::Zero(opt_.lstm_hidden, static_cast<Index>(seqs.size()));
        const double pen = penalty_step(E, groups, rng, dE);
        encoder_.backward(dE);
        return pen;
    }

    /// One update drawn from demo data as docs/algorithms.md prescribes: for each
    /// task i of `demos`, a demo tau ~ D_i, positives (s, a) ~ D_i and as many
    /// negatives: from the policy pairs (a `policy_negative_fraction` share,
    /// when given; policy samples are negatives for every task) and from the
    /// other tasks' demos. Without policy pairs this is DVD's offline update.
    MultiTaskDiscriminatorStats update_from(const data::MultiTaskDataset<Scalar>& demos, const Matrix<Scalar>* policy_obs,
                                            const Matrix<Scalar>* policy_act, Rng& rng) {
        const std::vector<Index> tasks = demos.task_ids();
        if (tasks.empty()) throw StateError("MultiTaskDiscriminator::update_from: no demonstrations");
        const bool have_policy = policy_obs != nullptr && policy_act != nullptr && policy_obs->cols() > 0;
        if (have_policy) check_shape(*policy_act, act_dim_, policy_obs->cols(), "MultiTaskDiscriminator policy actions");
        if (!have_policy && tasks.size() < 2)
            throw StateError("MultiTaskDiscriminator::update_from: one task and no policy data leaves no negatives");
        const Index P = opt_.positives_per_task;
        std::vector<Matrix<Scalar>> seqs;
        std::vector<DiscriminatorGroup<Scalar>> groups;
        for (std::size_t ti = 0; ti < tasks.size(); ++ti) {
            const Index task = tasks[ti];
            const auto& td = demos.task(task);
            seqs.push_back(sequence(demos, task, td.sample_demo_index(rng)));
            DiscriminatorGroup<Scalar> g;
            g.sequence = static_cast<Index>(ti);
            Index n_policy = have_policy ? static_cast<Index>(std::lround(opt_.policy_negative_fraction * double(P))) : 0;
            if (tasks.size() < 2) n_policy = P;
            const Index n_other = P - n_policy;
            g.obs.resize(obs_dim_, 2 * P);
            g.act.resize(act_dim_, 2 * P);
            g.labels.resize(2 * P);
            const auto pos = td.sample_pairs(P, rng);
            g.obs.leftCols(P) = pos.obs;
            g.act.leftCols(P) = pos.act;
            g.labels.head(P).setOnes();
            g.labels.tail(P).setZero();
            for (Index k = 0; k < n_policy; ++k) {
                const Index j = rng.index(policy_obs->cols());
                g.obs.col(P + k) = policy_obs->col(j);
                g.act.col(P + k) = policy_act->col(j);
            }
            for (Index k = 0; k < n_other; ++k) {
                // uniform over the other tasks
                Index u = rng.index(static_cast<Index>(tasks.size()) - 1);
                if (u >= static_cast<Index>(ti)) ++u;
                const Index other = tasks[static_cast<std::size_t>(u)];
                const auto neg = demos.task(other).sample_pairs(1, rng);
                g.obs.col(P + n_policy + k) = neg.obs.col(0);
                g.act.col(P + n_policy + k) = neg.act.col(0);
            }
            groups.push_back(std::move(g));
        }
        return update(std::span<const Matrix<Scalar>>(seqs), groups, &rng);
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        encoder_.save(w, p + ".encoder");
        head_.save(w, p + ".head");
        enc_adam_.save(w, p + ".encoder_adam");
        head_adam_.save(w, p + ".head_adam");
        scaler_.save(w, p + ".scaler");
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        encoder_.load(r, p + ".encoder");
        head_.load(r, p + ".head");
        enc_adam_.load(r, p + ".encoder_adam");
        head_adam_.load(r, p + ".head_adam");
        scaler_.load(r, p + ".scaler");
        cache_.clear();
    }

private:
    static Index checked_dim(Index obs_dim, Index act_dim) {
        if (obs_dim <= 0 || act_dim <= 0) throw InvalidArgument("MultiTaskDiscriminator: dims must be positive");
        return obs_dim + act_dim;
    }

    Matrix<Scalar> stack(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act,
                         const char* what) const {
        return detail::stack_pairs<Scalar>(obs, act, obs_dim_, act_dim_, what);
    }

    /// The scaled (s, a) rows of the head's input; the action rows at 0
    /// unless the head sees the action.
    /// The gradient penalty's part of an update: interpolates of each group's
    /// k-th positive and k-th negative under its embedding (a column of E);
    /// adds the head's gradient and the embeddings' to dE. Returns the penalty.
    double penalty_step(const Matrix<Scalar>& E, const std::vector<DiscriminatorGroup<Scalar>>& groups, Rng& rng,
                        Matrix<Scalar>& dE) {
        const Index h = opt_.lstm_hidden, d = obs_dim_ + act_dim_;
        Index total = 0;
        std::vector<std::vector<Index>> pos(groups.size()), neg(groups.size());
        for (std::size_t gi = 0; gi < groups.size(); ++gi) {
            for (Index j = 0; j < groups[gi].labels.size(); ++j)
                (groups[gi].labels(j) > Scalar(0.5) ? pos[gi] : neg[gi]).push_back(j);
            total += static_cast<Index>(std::min(pos[gi].size(), neg[gi].size()));
        }
        if (total == 0) return 0.0;  // no group holds both kinds
        Matrix<Scalar> mix(h + d, total);
        std::vector<std::pair<Index, Index>> spans;  // (sequence, columns) per group, in order
        Index c = 0;
        for (std::size_t gi = 0; gi < groups.size(); ++gi) {
            const Index m = static_cast<Index>(std::min(pos[gi].size(), neg[gi].size()));
            if (m == 0) continue;
            const auto& g = groups[gi];
            const Matrix<Scalar> sa = head_pairs(g.obs, g.act, "MultiTaskDiscriminator::update");
            Matrix<Scalar> a(d, m), b(d, m);
            for (Index k = 0; k < m; ++k) {
                a.col(k) = sa.col(pos[gi][static_cast<std::size_t>(k)]);
                b.col(k) = sa.col(neg[gi][static_cast<std::size_t>(k)]);
            }
            mix.block(0, c, h, m) = E.col(g.sequence).replicate(1, m);
            mix.block(h, c, d, m) = nn::random_interpolates<Scalar>(a, b, rng);
            spans.emplace_back(g.sequence, m);
            c += m;
        }
        const Index rows = opt_.head_sees_action ? d : obs_dim_;
        Matrix<Scalar> dmix;
        const double pen = static_cast<double>(nn::input_gradient_penalty<Scalar>(
            head_, mix,
            {.coef = opt_.grad_penalty, .target = opt_.grad_penalty_target, .row_begin = h, .row_count = rows},
            &dmix, &gp_ws_));
        c = 0;
        for (const auto& [seq, m] : spans) {
            dE.col(seq) += dmix.block(0, c, h, m).rowwise().sum();
            c += m;
        }
        return pen;
    }

    Matrix<Scalar> head_pairs(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act,
                              const char* what) const {
        Matrix<Scalar> sa = scaler_.normalize(stack(obs, act, what));
        if (!opt_.head_sees_action) sa.bottomRows(act_dim_).setZero();
        return sa;
    }

    void clip_all(Scalar max_norm) {
        const auto ge = encoder_.gradients();
        const auto gh = head_.gradients();
        double sq = 0.0;
        for (Scalar v : ge) sq += double(v) * double(v);
        for (Scalar v : gh) sq += double(v) * double(v);
        const double norm = std::sqrt(sq);
        if (!std::isfinite(norm)) throw NumericError("MultiTaskDiscriminator: non-finite gradient norm");
        if (norm > double(max_norm)) {
            const auto f = static_cast<Scalar>(double(max_norm) / (norm + 1e-6));
            for (Scalar& v : ge) v *= f;
            for (Scalar& v : gh) v *= f;
        }
    }

    MultiTaskDiscriminatorOptions opt_;
    Index obs_dim_, act_dim_;
    nn::Lstm<Scalar> encoder_;
    nn::Mlp<Scalar> head_;
    nn::Adam<Scalar> enc_adam_, head_adam_;
    nn::ObservationNormalizer<Scalar> scaler_;
    std::map<std::pair<Index, Index>, Matrix<Scalar>> cache_;
    Matrix<Scalar> head_in_, grad_;
    nn::GradientPenaltyWorkspace<Scalar> gp_ws_;
};

/// How the target-task reward D(s, a) is conditioned on the target demos.
enum class DemoConditioning {
    SampleOne,  ///< one target demo drawn uniformly per labelled batch (the default, docs/algorithms.md)
    MeanOfAll,  ///< the mean of D over all target demos
};

/// The multi-task discriminator as a RewardModel for the target task:
/// D(s, a) := D(tau_T, s, a) with tau_T a target demo. Holds references:
/// the discriminator and the target demos must outlive it.
template <class Scalar = float>
class TargetDiscriminatorReward {
public:
    TargetDiscriminatorReward(MultiTaskDiscriminator<Scalar>& disc, const data::MultiTaskDataset<Scalar>& demos,
                              Index target_task, DemoConditioning conditioning = DemoConditioning::SampleOne)
        : disc_(&disc), demos_(&demos), target_(target_task), conditioning_(conditioning) {
        if (demos.task(target_task).size() == 0)
            throw StateError("TargetDiscriminatorReward: the target task has no demonstrations");
    }

    /// D(s, a) in (0, 1) for a batch of pairs.
    Vector<Scalar> probability(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act,
                               Rng& rng) {
        const auto& td = demos_->task(target_);
        if (conditioning_ == DemoConditioning::SampleOne)
            return disc_->probability(disc_->sequence(*demos_, target_, td.sample_demo_index(rng)), obs, act);
        Vector<Scalar> sum = Vector<Scalar>::Zero(obs.cols());
        for (Index i = 0; i < td.size(); ++i) sum += disc_->probability(disc_->sequence(*demos_, target_, i), obs, act);
        return sum / static_cast<Scalar>(td.size());
    }

    /// D's logit for a batch of pairs: exact under SampleOne (the same draw
    /// as probability()), the logit of the mean probability under MeanOfAll.
    Vector<Scalar> logits(const Eigen::Ref<const Matrix<Scalar>>& obs, const Eigen::Ref<const Matrix<Scalar>>& act,
                          Rng& rng) {
        const auto& td = demos_->task(target_);
        if (conditioning_ == DemoConditioning::SampleOne)
            return disc_->logits(disc_->sequence(*demos_, target_, td.sample_demo_index(rng)), obs, act);
        Vector<Scalar> z = probability(obs, act, rng);
        constexpr double eps = 1e-7;
        for (Index i = 0; i < z.size(); ++i) {
            const double p = std::clamp(static_cast<double>(z(i)), eps, 1.0 - eps);
            z(i) = static_cast<Scalar>(std::log(p) - std::log1p(-p));
        }
        return z;
    }

    Vector<Scalar> label(const TransitionBatch<Scalar>& batch, Rng& rng) { return probability(batch.obs, batch.act, rng); }

private:
    MultiTaskDiscriminator<Scalar>* disc_;
    const data::MultiTaskDataset<Scalar>* demos_;
    Index target_;
    DemoConditioning conditioning_;
};

}  // namespace mpirl::reward
