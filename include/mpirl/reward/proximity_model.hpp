// mpirl/reward/proximity_model.hpp
// The proximity reward P(s) in [-1, 0] of MPIRL (paper section 4.2, Eq. 2):
// an MLP squashed by -sigmoid, regressed (MSE) onto the pseudo-labels of a
// ProximityDataset. 0 at expert states, -1 where no expert state is reachable.
// Optionally an ensemble of such networks, whose disagreement lowers the
// reward's proximity (ours; goal_prox_il's uncertainty penalty).
#pragma once

#include <cmath>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/reward_model.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/nn/adam.hpp"
#include "mpirl/nn/clip.hpp"
#include "mpirl/nn/math.hpp"
#include "mpirl/nn/mlp.hpp"
#include "mpirl/nn/normalizer.hpp"
#include "mpirl/reward/proximity_dataset.hpp"

namespace mpirl::reward {

struct ProximityModelOptions {
    std::vector<Index> hidden = {256, 256};            ///< paper C.4: 2 x 256
    nn::Activation activation = nn::Activation::Tanh;  ///< paper C.4: tanh
    double lr = 1e-3;                                  ///< paper C.4: reward-model lr
    Index batch_size = 256;                            ///< states per gradient step
    double max_grad_norm = 0.0;                        ///< global clip; 0 = none
    /// Ours as an option (goal_prox_il's): networks in the ensemble, each with
    /// its own initial weights and batches; P is their mean.
    Index ensemble = 1;
    /// Ours as an option: the reward's proximity is the ensemble's mean minus
    /// this times the members' standard deviation (score()), so that states
    /// the members disagree on are worth less; 0 with one member.
    double disagreement_penalty = 0.0;
};

template <class Scalar = float>
class ProximityModel {
public:
    ProximityModel(Index obs_dim, ProximityModelOptions options, Rng& rng)
        : opt_(std::move(options)),
          net_(obs_dim, opt_.hidden, 1, opt_.activation, nn::Activation::Identity, rng),
          adam_(nn::AdamOptions{opt_.lr}),
          scaler_(obs_dim) {
        if (opt_.batch_size <= 0) throw InvalidArgument("ProximityModelOptions: batch_size must be positive");
        if (opt_.max_grad_norm < 0.0) throw InvalidArgument("ProximityModelOptions: max_grad_norm must be >= 0");
        if (opt_.ensemble < 1 || opt_.ensemble > 64)
            throw InvalidArgument("ProximityModelOptions: ensemble must lie in [1, 64], got " +
                                  std::to_string(opt_.ensemble));
        if (!(opt_.disagreement_penalty >= 0.0) || !std::isfinite(opt_.disagreement_penalty))
            throw InvalidArgument("ProximityModelOptions: disagreement_penalty must be finite and >= 0");
        for (Index k = 1; k < opt_.ensemble; ++k)
            extra_.push_back({nn::Mlp<Scalar>(obs_dim, opt_.hidden, 1, opt_.activation, nn::Activation::Identity, rng),
                              nn::Adam<Scalar>(nn::AdamOptions{opt_.lr})});
        scaler_.freeze();
    }

    Index obs_dim() const { return net_.in_dim(); }
    const ProximityModelOptions& options() const { return opt_; }
    /// The first member's network (the only one by default).
    nn::Mlp<Scalar>& network() { return net_; }
    Index ensemble_size() const { return 1 + static_cast<Index>(extra_.size()); }

    /// Fixes the input standardisation from representative states (e.g. all
    /// demo states); call once before training. Without it inputs are raw.
    void fit_input_scaler(const Eigen::Ref<const Matrix<Scalar>>& states) {
        check_shape(states, obs_dim(), -1, "ProximityModel::fit_input_scaler states");
        scaler_ = nn::ObservationNormalizer<Scalar>(obs_dim());
        scaler_.force_update(states);
        scaler_.freeze();
    }

    /// P(s) for a batch of states (obs_dim x n), each in [-1, 0]: the
    /// ensemble's mean (the one network's value by default).
    Vector<Scalar> predict(const Eigen::Ref<const Matrix<Scalar>>& states) {
        check_shape(states, obs_dim(), -1, "ProximityModel::predict states");
        if (extra_.empty()) return member_predict(net_, states);
        const Matrix<Scalar> m = members(states);
        return m.rowwise().mean();
    }

    /// Each member's P(s): n x ensemble_size().
    Matrix<Scalar> members(const Eigen::Ref<const Matrix<Scalar>>& states) {
        check_shape(states, obs_dim(), -1, "ProximityModel::members states");
        Matrix<Scalar> m(states.cols(), ensemble_size());
        m.col(0) = member_predict(net_, states);
        for (std::size_t k = 0; k < extra_.size(); ++k)
            m.col(static_cast<Index>(k) + 1) = member_predict(extra_[k].net, states);
        return m;
    }

    /// The proximity the reward uses: predict() minus disagreement_penalty
    /// times the members' standard deviation (predict() with one member).
    Vector<Scalar> score(const Eigen::Ref<const Matrix<Scalar>>& states) {
        if (extra_.empty()) return predict(states);
        const Matrix<Scalar> m = members(states);
        const Vector<Scalar> mean = m.rowwise().mean();
        const Vector<Scalar> sd = ((m.colwise() - mean).array().square().rowwise().mean()).sqrt().matrix();
        return mean - static_cast<Scalar>(opt_.disagreement_penalty) * sd;
    }

    /// One Adam step of MSE(P(s), label) for every member on the same batch;
    /// returns the members' mean loss.
    double train_step(const Eigen::Ref<const Matrix<Scalar>>& states, const Eigen::Ref<const Vector<Scalar>>& labels) {
        double loss = member_step(net_, adam_, states, labels);
        for (auto& m : extra_) loss += member_step(m.net, m.adam, states, labels);
        return loss / static_cast<double>(ensemble_size());
    }

    /// `iterations` steps on batches drawn from `data` (one batch per member
    /// and step); returns the mean loss.
    double train(const ProximityDataset<Scalar>& data, Index iterations, Rng& rng) {
        if (iterations <= 0) throw InvalidArgument("ProximityModel::train: iterations must be positive");
        double sum = 0.0;
        for (Index i = 0; i < iterations; ++i) {
            data.sample(opt_.batch_size, rng, batch_states_, batch_labels_);
            double loss = member_step(net_, adam_, batch_states_, batch_labels_);
            for (auto& m : extra_) {
                data.sample(opt_.batch_size, rng, batch_states_, batch_labels_);
                loss += member_step(m.net, m.adam, batch_states_, batch_labels_);
            }
            sum += loss / static_cast<double>(ensemble_size());
        }
        return sum / static_cast<double>(iterations);
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        net_.save(w, p + ".net");
        adam_.save(w, p + ".adam");
        scaler_.save(w, p + ".scaler");
        for (std::size_t k = 0; k < extra_.size(); ++k) {
            extra_[k].net.save(w, p + ".net" + std::to_string(k + 1));
            extra_[k].adam.save(w, p + ".adam" + std::to_string(k + 1));
        }
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        net_.load(r, p + ".net");
        adam_.load(r, p + ".adam");
        scaler_.load(r, p + ".scaler");
        for (std::size_t k = 0; k < extra_.size(); ++k) {
            extra_[k].net.load(r, p + ".net" + std::to_string(k + 1));
            extra_[k].adam.load(r, p + ".adam" + std::to_string(k + 1));
        }
    }

private:
    struct Member {
        nn::Mlp<Scalar> net;
        nn::Adam<Scalar> adam;
    };

    Vector<Scalar> member_predict(nn::Mlp<Scalar>& net, const Eigen::Ref<const Matrix<Scalar>>& states) {
        const Matrix<Scalar>& z = net.forward(scaler_.normalize(states));
        return -sigmoid(z.row(0).transpose());
    }

    double member_step(nn::Mlp<Scalar>& net, nn::Adam<Scalar>& adam, const Eigen::Ref<const Matrix<Scalar>>& states,
                       const Eigen::Ref<const Vector<Scalar>>& labels) {
        check_shape(states, obs_dim(), -1, "ProximityModel::train_step states");
        check_shape(labels, states.cols(), 1, "ProximityModel::train_step labels");
        check_finite(labels, "ProximityModel::train_step labels");
        const Index n = states.cols();
        if (n == 0) throw InvalidArgument("ProximityModel::train_step: empty batch");
        const Matrix<Scalar>& z = net.forward(scaler_.normalize(states));
        const Vector<Scalar> sig = sigmoid(z.row(0).transpose());
        const Vector<Scalar> err = -sig - labels;  // P - y
        const double loss = static_cast<double>(err.squaredNorm()) / static_cast<double>(n);
        if (!std::isfinite(loss)) throw NumericError("ProximityModel::train_step: non-finite loss");
        // dL/dz = 2 (P - y)/n * dP/dz, dP/dz = -sig (1 - sig)
        Matrix<Scalar> dz(1, n);
        dz.row(0) = (Scalar(2) / static_cast<Scalar>(n) * err.array() * -(sig.array() * (Scalar(1) - sig.array())))
                        .matrix()
                        .transpose();
        net.zero_grad();
        net.accumulate_gradients(dz);
        if (opt_.max_grad_norm > 0.0) nn::clip_grad_norm(net.gradients(), static_cast<Scalar>(opt_.max_grad_norm));
        adam.step(net.parameters(), net.gradients());
        return loss;
    }

    static Vector<Scalar> sigmoid(const Vector<Scalar>& z) { return z.unaryExpr([](Scalar v) { return nn::sigmoid(v); }); }

    ProximityModelOptions opt_;
    nn::Mlp<Scalar> net_;
    nn::Adam<Scalar> adam_;
    nn::ObservationNormalizer<Scalar> scaler_;
    std::vector<Member> extra_;  // members 2..ensemble
    Matrix<Scalar> batch_states_;
    Vector<Scalar> batch_labels_;
};

/// The goal-proximity reward P(s') - P(s) (GoalPro's, the gain in proximity
/// of each step) as a RewardModel. Holds a pointer: the model must outlive it.
template <class S>
struct GoalProximityReward {
    ProximityModel<S>* prox = nullptr;

    Vector<S> label(const TransitionBatch<S>& batch, Rng&) const {
        const Vector<S> before = prox->score(batch.obs);
        return prox->score(batch.next_obs) - before;
    }
};

}  // namespace mpirl::reward
