// mpirl/reward/proximity_model.hpp
// The proximity reward P(s) in [-1, 0] of MPIRL (paper section 4.2, Eq. 2):
// an MLP squashed by -sigmoid, regressed (MSE) onto the pseudo-labels of a
// ProximityDataset. 0 at expert states, -1 where no expert state is reachable.
#pragma once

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
        scaler_.freeze();
    }

    Index obs_dim() const { return net_.in_dim(); }
    const ProximityModelOptions& options() const { return opt_; }
    nn::Mlp<Scalar>& network() { return net_; }

    /// Fixes the input standardisation from representative states (e.g. all
    /// demo states); call once before training. Without it inputs are raw.
    void fit_input_scaler(const Eigen::Ref<const Matrix<Scalar>>& states) {
        check_shape(states, obs_dim(), -1, "ProximityModel::fit_input_scaler states");
        scaler_ = nn::ObservationNormalizer<Scalar>(obs_dim());
        scaler_.force_update(states);
        scaler_.freeze();
    }

    /// P(s) for a batch of states (obs_dim x n), each in [-1, 0].
    Vector<Scalar> predict(const Eigen::Ref<const Matrix<Scalar>>& states) {
        check_shape(states, obs_dim(), -1, "ProximityModel::predict states");
        const Matrix<Scalar>& z = net_.forward(scaler_.normalize(states));
        return -sigmoid(z.row(0).transpose());
    }

    /// One Adam step of MSE(P(s), label); returns the loss.
    double train_step(const Eigen::Ref<const Matrix<Scalar>>& states, const Eigen::Ref<const Vector<Scalar>>& labels) {
        check_shape(states, obs_dim(), -1, "ProximityModel::train_step states");
        check_shape(labels, states.cols(), 1, "ProximityModel::train_step labels");
        check_finite(labels, "ProximityModel::train_step labels");
        const Index n = states.cols();
        if (n == 0) throw InvalidArgument("ProximityModel::train_step: empty batch");
        const Matrix<Scalar>& z = net_.forward(scaler_.normalize(states));
        const Vector<Scalar> sig = sigmoid(z.row(0).transpose());
        const Vector<Scalar> err = -sig - labels;  // P - y
        const double loss = static_cast<double>(err.squaredNorm()) / static_cast<double>(n);
        if (!std::isfinite(loss)) throw NumericError("ProximityModel::train_step: non-finite loss");
        // dL/dz = 2 (P - y)/n * dP/dz, dP/dz = -sig (1 - sig)
        Matrix<Scalar> dz(1, n);
        dz.row(0) = (Scalar(2) / static_cast<Scalar>(n) * err.array() * -(sig.array() * (Scalar(1) - sig.array())))
                        .matrix()
                        .transpose();
        net_.zero_grad();
        net_.accumulate_gradients(dz);
        if (opt_.max_grad_norm > 0.0) nn::clip_grad_norm(net_.gradients(), static_cast<Scalar>(opt_.max_grad_norm));
        adam_.step(net_.parameters(), net_.gradients());
        return loss;
    }

    /// `iterations` steps on batches drawn from `data`; returns the mean loss.
    double train(const ProximityDataset<Scalar>& data, Index iterations, Rng& rng) {
        if (iterations <= 0) throw InvalidArgument("ProximityModel::train: iterations must be positive");
        double sum = 0.0;
        for (Index i = 0; i < iterations; ++i) {
            data.sample(opt_.batch_size, rng, batch_states_, batch_labels_);
            sum += train_step(batch_states_, batch_labels_);
        }
        return sum / static_cast<double>(iterations);
    }

    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p(prefix);
        net_.save(w, p + ".net");
        adam_.save(w, p + ".adam");
        scaler_.save(w, p + ".scaler");
    }
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string p(prefix);
        net_.load(r, p + ".net");
        adam_.load(r, p + ".adam");
        scaler_.load(r, p + ".scaler");
    }

private:
    static Vector<Scalar> sigmoid(const Vector<Scalar>& z) { return z.unaryExpr([](Scalar v) { return nn::sigmoid(v); }); }

    ProximityModelOptions opt_;
    nn::Mlp<Scalar> net_;
    nn::Adam<Scalar> adam_;
    nn::ObservationNormalizer<Scalar> scaler_;
    Matrix<Scalar> batch_states_;
    Vector<Scalar> batch_labels_;
};

/// The goal-proximity reward P(s') - P(s) (GoalPro's, the gain in proximity
/// of each step) as a RewardModel. Holds a pointer: the model must outlive it.
template <class S>
struct GoalProximityReward {
    ProximityModel<S>* prox = nullptr;

    Vector<S> label(const TransitionBatch<S>& batch, Rng&) const {
        const Vector<S> before = prox->predict(batch.obs);
        return prox->predict(batch.next_obs) - before;
    }
};

}  // namespace mpirl::reward
