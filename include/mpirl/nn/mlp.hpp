// mpirl/nn/mlp.hpp
// Multi-layer perceptron with runtime widths and per-layer activations, all
// parameters in one contiguous buffer: the policy, value, discriminator and
// proximity networks of MPIRL (paper appendix C.4) are all Mlps.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <initializer_list>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/network.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/checks.hpp"
#include "mpirl/nn/activation.hpp"
#include "mpirl/nn/detail/gemm.hpp"
#include "mpirl/nn/init.hpp"
#include "mpirl/nn/linear.hpp"

namespace mpirl::nn {

/// A stack of dense layers  x -> act_0(W_0 x + b_0) -> ... -> act_{L-1}(W_{L-1} . + b_{L-1}).
///
/// Storage: parameters() is one buffer [W_0, b_0, W_1, b_1, ...], each W_l
/// out x in and column-major, and gradients() mirrors it, so one Adam runs
/// over the whole net and soft updates are one axpy. weight(l), bias(l) are
/// Eigen::Map views into it (recomputed on each call, so copies of an Mlp
/// own independent buffers and the default copy is correct).
///
/// forward(x) copies x and keeps every layer's output for backward(dy),
/// which returns dL/dx and *adds* dL/dtheta to gradients() (call zero_grad()
/// between optimiser steps). All work buffers keep their storage while the
/// batch size stays the same: forward at batch 1, what an acting policy pays
/// per environment step, does no heap allocation after the first call, and
/// neither does a training step (forward, backward, Adam) at a batch size
/// seen before (tests/nn/test_no_alloc.cpp). Alternating two batch sizes
/// reallocates the caches at each switch; keep one Mlp copy per size.
/// backward must follow the forward whose activations it differentiates;
/// calling forward again (e.g. to act) invalidates them.
///
/// Not thread-safe: forward mutates the caches. Use one copy per thread.
template <class S = float>
class Mlp {
    static_assert(std::is_floating_point_v<S>, "Mlp<S>: S must be float or double");

public:
    using Scalar = S;

    /// An empty network (no layers); assign or load into it.
    Mlp() = default;

    /// widths = {in, h_1, ..., out} (L+1 entries), activations one per layer
    /// (L entries). Initialised as torch.nn.Linear does (init_default).
    Mlp(std::vector<Index> widths, std::vector<Activation> activations, Rng& rng)
        : widths_(std::move(widths)), acts_(std::move(activations)) {
        if (widths_.size() < 2) throw InvalidArgument("Mlp: need at least two widths (input and output)");
        if (acts_.size() != widths_.size() - 1)
            throw InvalidArgument("Mlp: " + std::to_string(widths_.size() - 1) + " layers but " +
                                  std::to_string(acts_.size()) + " activations");
        for (std::size_t i = 0; i < widths_.size(); ++i)
            if (widths_[i] <= 0)
                throw InvalidArgument("Mlp: width " + std::to_string(i) + " must be positive, got " +
                                      std::to_string(widths_[i]));
        layout();
        init_default(rng);
    }

    /// in -> hidden... -> out with one activation for every hidden layer and
    /// one for the output layer, e.g. Mlp(30, {256, 256}, 4, Relu, Identity, rng).
    Mlp(Index in, const std::vector<Index>& hidden, Index out, Activation hidden_activation,
        Activation output_activation, Rng& rng)
        : Mlp(make_widths(in, hidden, out), make_acts(hidden.size(), hidden_activation, output_activation), rng) {}

    // ---- architecture ----
    Index in_dim() const { return widths_.empty() ? 0 : widths_.front(); }
    Index out_dim() const { return widths_.empty() ? 0 : widths_.back(); }
    Index num_layers() const { return static_cast<Index>(acts_.size()); }
    const std::vector<Index>& widths() const { return widths_; }
    const std::vector<Activation>& activations() const { return acts_; }
    Activation activation(Index l) const { return acts_.at(static_cast<std::size_t>(l)); }
    Index parameter_count() const { return params_.size(); }
    bool same_architecture(const Mlp& o) const { return widths_ == o.widths_ && acts_ == o.acts_; }

    // ---- parameters ----
    Eigen::Map<Matrix<S>> weight(Index l) { check_layer(l); return {params_.data() + w_off(l), rows(l), cols(l)}; }
    Eigen::Map<const Matrix<S>> weight(Index l) const { check_layer(l); return {params_.data() + w_off(l), rows(l), cols(l)}; }
    Eigen::Map<Vector<S>> bias(Index l) { check_layer(l); return {params_.data() + b_off(l), rows(l)}; }
    Eigen::Map<const Vector<S>> bias(Index l) const { check_layer(l); return {params_.data() + b_off(l), rows(l)}; }
    Eigen::Map<Matrix<S>> weight_grad(Index l) { check_layer(l); return {grads_.data() + w_off(l), rows(l), cols(l)}; }
    Eigen::Map<const Matrix<S>> weight_grad(Index l) const { check_layer(l); return {grads_.data() + w_off(l), rows(l), cols(l)}; }
    Eigen::Map<Vector<S>> bias_grad(Index l) { check_layer(l); return {grads_.data() + b_off(l), rows(l)}; }
    Eigen::Map<const Vector<S>> bias_grad(Index l) const { check_layer(l); return {grads_.data() + b_off(l), rows(l)}; }

    std::span<S> parameters() { return {params_.data(), static_cast<std::size_t>(params_.size())}; }
    std::span<const S> parameters() const { return {params_.data(), static_cast<std::size_t>(params_.size())}; }
    std::span<S> gradients() { return {grads_.data(), static_cast<std::size_t>(grads_.size())}; }
    std::span<const S> gradients() const { return {grads_.data(), static_cast<std::size_t>(grads_.size())}; }
    void zero_grad() { grads_.setZero(); }

    /// PyTorch's nn.Linear default for every layer: W, b ~ U(+-1/sqrt(fan_in)),
    /// drawn layer by layer, weight before bias.
    void init_default(Rng& rng) {
        for (Index l = 0; l < num_layers(); ++l) init_linear_default(weight(l), bias(l), rng);
    }

    /// Orthogonal weights with one gain per layer and zero biases (the PPO
    /// recipe: sqrt(2) for hidden layers, 0.01 for a policy head, 1 for a
    /// value head). InvalidArgument unless gains.size() == num_layers().
    void init_orthogonal(std::span<const double> gains, Rng& rng) {
        if (static_cast<Index>(gains.size()) != num_layers())
            throw InvalidArgument("Mlp::init_orthogonal: " + std::to_string(gains.size()) + " gains for " +
                                  std::to_string(num_layers()) + " layers");
        for (Index l = 0; l < num_layers(); ++l) {
            nn::init_orthogonal(weight(l), gains[static_cast<std::size_t>(l)], rng);
            bias(l).setZero();
        }
    }
    void init_orthogonal(std::initializer_list<double> gains, Rng& rng) {
        init_orthogonal(std::span<const double>(gains.begin(), gains.size()), rng);
    }
    /// Same gain for every hidden layer, another for the output layer.
    void init_orthogonal(double hidden_gain, double output_gain, Rng& rng) {
        std::vector<double> g(static_cast<std::size_t>(num_layers()), hidden_gain);
        if (!g.empty()) g.back() = output_gain;
        init_orthogonal(std::span<const double>(g), rng);
    }

    /// Copies the parameters of a network of the same architecture (a hard
    /// target-network update). InvalidArgument if the architectures differ.
    void copy_parameters_from(const Mlp& o) {
        require_same(o, "Mlp::copy_parameters_from");
        params_ = o.params_;
    }

    // ---- computation ----
    /// Y = net(X) for X in_dim x n; the result lives in the network until the
    /// next forward. ShapeError for the wrong row count, NumericError for a
    /// non-finite input.
    const Matrix<S>& forward(const detail::ConstRef<S>& x) {
        if (num_layers() == 0) throw StateError("Mlp::forward: the network has no layers");
        detail::expect_shape(x, in_dim(), -1, "Mlp::forward input");
        detail::expect_finite(x, "Mlp::forward input");
        assign_reusing(a_[0], x);
        for (Index l = 0; l < num_layers(); ++l) {
            const auto i = static_cast<std::size_t>(l);
            detail::dense_forward<S>(weight(l), bias(l), a_[i], a_[i + 1], acts_[i]);
        }
        cached_ = true;
        return a_.back();
    }

    /// dL/dX for dL/dY = dy (out_dim x n, n the batch of the last forward);
    /// adds dL/dtheta to gradients(). The result lives in the network.
    const Matrix<S>& backward(const detail::ConstRef<S>& dy) {
        backward_impl(dy, true);
        return dx_;
    }

    /// backward without dL/dX: adds dL/dtheta only and skips the first
    /// layer's input product (the usual training step).
    void accumulate_gradients(const detail::ConstRef<S>& dy) { backward_impl(dy, false); }

    /// The output of the last forward (empty before any).
    const Matrix<S>& output() const { return a_.back(); }

    // ---- serialisation ----
    /// Writes the architecture (widths, activations) and the parameters
    /// under `prefix`. Gradients and caches are not saved.
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string p = std::string(prefix) + ".mlp.";
        w.write_u64(p + "layers", static_cast<std::uint64_t>(num_layers()));
        for (std::size_t i = 0; i < widths_.size(); ++i)
            w.write_u64(p + "width" + std::to_string(i), static_cast<std::uint64_t>(widths_[i]));
        for (std::size_t i = 0; i < acts_.size(); ++i)
            w.write_string(p + "activation" + std::to_string(i), activation_name(acts_[i]));
        w.write_span(p + "parameters", params_.data(), static_cast<std::size_t>(params_.size()));
    }

    /// Reads what save wrote into this network, which must have the same
    /// architecture: FormatError naming the first mismatching field, wrong
    /// scalar type, truncation or non-finite value. The network is unchanged
    /// unless everything is valid.
    void load(ArchiveReader& r, std::string_view prefix) {
        Mlp in = read_architecture(r, prefix, this);
        r.read_span(std::string(prefix) + ".mlp.parameters", in.params_.data(),
                    static_cast<std::size_t>(in.params_.size()));
        params_ = std::move(in.params_);
    }

    /// Builds a network from what save wrote (architecture from the file).
    static Mlp restore(ArchiveReader& r, std::string_view prefix) {
        Mlp in = read_architecture(r, prefix, nullptr);
        r.read_span(std::string(prefix) + ".mlp.parameters", in.params_.data(),
                    static_cast<std::size_t>(in.params_.size()));
        return in;
    }

private:
    static std::vector<Index> make_widths(Index in, const std::vector<Index>& hidden, Index out) {
        std::vector<Index> w{in};
        w.insert(w.end(), hidden.begin(), hidden.end());
        w.push_back(out);
        return w;
    }
    static std::vector<Activation> make_acts(std::size_t hidden, Activation h, Activation o) {
        std::vector<Activation> a(hidden, h);
        a.push_back(o);
        return a;
    }

    void layout() {
        offsets_.clear();
        Index off = 0;
        for (std::size_t l = 0; l + 1 < widths_.size(); ++l) {
            offsets_.push_back(off);
            off += widths_[l + 1] * widths_[l] + widths_[l + 1];
        }
        params_ = Vector<S>::Zero(off);
        grads_ = Vector<S>::Zero(off);
        a_.assign(widths_.size(), Matrix<S>());
        dz_.assign(acts_.size(), Matrix<S>());
        cached_ = false;
    }

    Index rows(Index l) const { return widths_[static_cast<std::size_t>(l) + 1]; }
    Index cols(Index l) const { return widths_[static_cast<std::size_t>(l)]; }
    Index w_off(Index l) const { return offsets_[static_cast<std::size_t>(l)]; }
    Index b_off(Index l) const { return w_off(l) + rows(l) * cols(l); }
    void check_layer(Index l) const {
        if (l < 0 || l >= num_layers())
            throw InvalidArgument("Mlp: layer " + std::to_string(l) + " out of range (" +
                                  std::to_string(num_layers()) + " layers)");
    }
    void require_same(const Mlp& o, const char* who) const {
        if (!same_architecture(o)) throw InvalidArgument(std::string(who) + ": architectures differ");
    }

    // Resizing only on a shape change keeps the buffer (Eigen's operator=
    // already does this; spelled out because the no-allocation promise
    // depends on it).
    template <class D>
    static void assign_reusing(Matrix<S>& dst, const Eigen::MatrixBase<D>& src) {
        if (dst.rows() != src.rows() || dst.cols() != src.cols()) dst.resize(src.rows(), src.cols());
        dst = src;
    }

    void backward_impl(const detail::ConstRef<S>& dy, bool need_dx) {
        if (!cached_) throw StateError("Mlp::backward called before forward");
        detail::expect_shape(dy, out_dim(), a_.back().cols(), "Mlp::backward dy");
        detail::expect_finite(dy, "Mlp::backward dy");
        const Index L = num_layers();
        assign_reusing(dz_.back(), dy);
        for (Index l = L - 1; l >= 0; --l) {
            const auto i = static_cast<std::size_t>(l);
            auto gw = weight_grad(l);
            auto gb = bias_grad(l);
            Matrix<S>* dx = l > 0 ? &dz_[i - 1] : (need_dx ? &dx_ : nullptr);
            detail::dense_backward<S>(weight(l), a_[i], a_[i + 1], acts_[i], dz_[i], gw, gb, dx);
        }
    }

    static Mlp read_architecture(ArchiveReader& r, std::string_view prefix, const Mlp* expected) {
        const std::string p = std::string(prefix) + ".mlp.";
        const auto layers = r.read_u64(p + "layers");
        if (expected && layers != static_cast<std::uint64_t>(expected->num_layers()))
            r.fail(p + "layers", "is " + std::to_string(layers) + " in the file, but the network has " +
                                      std::to_string(expected->num_layers()) + " layers");
        if (layers == 0 || layers > 1024) r.fail(p + "layers", "is " + std::to_string(layers) + ", not a layer count");
        std::vector<Index> widths;
        for (std::uint64_t i = 0; i <= layers; ++i) {
            const std::string name = p + "width" + std::to_string(i);
            const auto wv = r.read_u64(name);
            if (wv == 0 || wv > (std::uint64_t{1} << 24)) r.fail(name, "is " + std::to_string(wv) + ", not a layer width");
            if (expected && static_cast<Index>(wv) != expected->widths_[i])
                r.fail(name, "is " + std::to_string(wv) + " in the file, but the network has " +
                                 std::to_string(expected->widths_[i]));
            widths.push_back(static_cast<Index>(wv));
        }
        std::vector<Activation> acts;
        for (std::uint64_t i = 0; i < layers; ++i) {
            const std::string name = p + "activation" + std::to_string(i);
            const std::string s = r.read_string(name);
            Activation a{};
            try {
                a = activation_from_name(s);
            } catch (const InvalidArgument& e) {
                r.fail(name, e.what());
            }
            if (expected && a != expected->acts_[i])
                r.fail(name, "is '" + s + "' in the file, but the network has '" +
                                 activation_name(expected->acts_[i]) + "'");
            acts.push_back(a);
        }
        Mlp out;
        out.widths_ = std::move(widths);
        out.acts_ = std::move(acts);
        out.layout();
        return out;
    }

    std::vector<Index> widths_;
    std::vector<Activation> acts_;
    std::vector<Index> offsets_;
    Vector<S> params_, grads_;
    std::vector<Matrix<S>> a_;   // a_[0] = input, a_[l+1] = output of layer l
    std::vector<Matrix<S>> dz_;  // per-layer dL/dz (dL/dy on the way in)
    Matrix<S> dx_;
    bool cached_ = false;
};

static_assert(Network<Mlp<float>>, "Mlp<float> must model mpirl::Network");
static_assert(Network<Mlp<double>>, "Mlp<double> must model mpirl::Network");

/// Polyak averaging target <- tau * source + (1 - tau) * target over the
/// flat parameter buffers (SAC's target networks, tau = 0.005 there).
/// tau in [0, 1]; InvalidArgument otherwise or when the buffers differ in size.
template <class S>
void soft_update(std::span<S> target, std::span<const S> source, double tau) {
    if (!(tau >= 0.0 && tau <= 1.0)) throw InvalidArgument("soft_update: tau must lie in [0, 1], got " + std::to_string(tau));
    if (target.size() != source.size())
        throw InvalidArgument("soft_update: target has " + std::to_string(target.size()) + " parameters, source " +
                              std::to_string(source.size()));
    Eigen::Map<Vector<S>> t(target.data(), static_cast<Index>(target.size()));
    Eigen::Map<const Vector<S>> s(source.data(), static_cast<Index>(source.size()));
    t = static_cast<S>(1.0 - tau) * t + static_cast<S>(tau) * s;
}

/// The same for two networks; they must have the same architecture.
template <class S>
void soft_update(Mlp<S>& target, const Mlp<S>& source, double tau) {
    if (!target.same_architecture(source)) throw InvalidArgument("soft_update: architectures differ");
    soft_update(target.parameters(), source.parameters(), tau);
}

}  // namespace mpirl::nn
