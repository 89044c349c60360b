// mpirl/nn/lstm.hpp
// Multi-layer LSTM (Hochreiter & Schmidhuber 1997, forget gate of Gers et al.
// 2000; torch.nn.LSTM's equations) over batches of unequal-length sequences,
// with full backpropagation through time. MPIRL's demo encoder (paper, C.4).
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/nn/detail/gemm.hpp"
#include "mpirl/nn/init.hpp"

namespace mpirl::nn {

/// How the weights of an Lstm are initialised.
enum class LstmInit : std::uint8_t {
    /// torch.nn.LSTM's default: every weight and bias U(-k, k), k = 1/sqrt(hidden).
    Uniform = 0,
    /// Each gate's block of W_ih and W_hh (semi-)orthogonal times `gain`
    /// (as Keras' recurrent_initializer='orthogonal'); biases zero.
    Orthogonal = 1,
};

/// Construction options of an Lstm.
struct LstmOptions {
    LstmInit init = LstmInit::Uniform;
    /// Scale of the orthogonal blocks (LstmInit::Orthogonal only); finite, > 0.
    double gain = 1.0;
    /// Added to the forget-gate bias after initialisation. 1.0 (Jozefowicz et
    /// al. 2015) makes the cell remember by default, which speeds up learning
    /// of long dependencies; 0 keeps PyTorch's init exactly.
    double forget_bias = 0.0;
};

namespace detail {

/// Grows `m` to at least rows x cols (never shrinks, content undefined) so
/// that repeated calls with similar batches do not allocate.
template <class S>
void reserve_cols(Matrix<S>& m, Index rows, Index cols) {
    if (m.rows() != rows || m.cols() < cols) m.resize(rows, std::max(cols, m.cols()));
}

}  // namespace detail

/// A stack of `layers` LSTM layers mapping sequences of input_dim vectors to
/// hidden-size states; the output of layer l is the input of layer l + 1.
///
/// Per layer and step, with gates in PyTorch's order (i, f, g, o):
///   [i; f; g; o] = W_ih x_t + W_hh h_{t-1} + b        (4H rows)
///   i, f, o = sigmoid(.),  g = tanh(.)
///   c_t = f * c_{t-1} + i * g,   h_t = o * tanh(c_t),   h_{-1} = c_{-1} = 0.
/// One bias per layer: PyTorch's b_ih + b_hh is the same function (load their
/// sum to reproduce a torch model); the Uniform init draws it as U(-k, k)
/// rather than as a sum of two such draws.
///
/// Parameters live in one contiguous buffer, layer by layer, each layer as
/// W_ih (4H x in, column-major), W_hh (4H x H), b (4H); gradients mirror it.
///
/// A batch holds sequences of unequal lengths (each >= 1). A sequence that
/// has ended is frozen: the last hidden state of sequence j is the top
/// layer's h at step T_j - 1, and nothing past its end enters its result or
/// its gradient (so batching it with longer sequences changes nothing but
/// rounding). Internally the batch is packed time-major with the sequences
/// sorted by decreasing length, so that step t works on the first b_t
/// columns only, without padding.
///
/// forward() keeps what backward() needs (gates, cells, tanh(cells) and
/// hidden states of every layer: 7H values per layer and sequence step, e.g.
/// 3.6 MB per 500-step demo at H = 128 with two float layers); backward()
/// adds dL/dtheta to gradients(). Workspaces only grow, so repeated batches
/// of similar size do not allocate. Products go through nn/detail/gemm.hpp
/// (run-time-dispatched SIMD kernels for float), so float results are
/// reproducible for one binary on one CPU family. Not thread-safe: one
/// object serves one thread. Files: nn::save_network / nn::load_network.
template <class Scalar_ = float>
class Lstm {
    static_assert(std::is_same_v<Scalar_, float> || std::is_same_v<Scalar_, double>,
                  "Lstm<Scalar>: Scalar must be float or double");

public:
    using Scalar = Scalar_;
    using MatrixMap = Eigen::Map<Matrix<Scalar>>;
    using ConstMatrixMap = Eigen::Map<const Matrix<Scalar>>;
    using VectorMap = Eigen::Map<Vector<Scalar>>;
    using ConstVectorMap = Eigen::Map<const Vector<Scalar>>;

    /// InvalidArgument unless input_dim, hidden and layers are >= 1 and the
    /// options are finite (gain > 0).
    Lstm(Index input_dim, Index hidden, Index layers, Rng& rng, const LstmOptions& options = {})
        : Lstm(input_dim, hidden, layers) {
        initialize(rng, options);
    }

    /// Re-draws every parameter as the constructor does (gradients untouched).
    /// InvalidArgument (parameters untouched) for options that are not finite.
    void initialize(Rng& rng, const LstmOptions& options = {}) {
        if (!std::isfinite(options.forget_bias))
            throw InvalidArgument("LstmOptions: forget_bias must be finite");
        if (options.init == LstmInit::Orthogonal && !(std::isfinite(options.gain) && options.gain > 0.0))
            throw InvalidArgument("LstmOptions: gain must be finite and > 0, got " + std::to_string(options.gain));
        const double k = 1.0 / std::sqrt(static_cast<double>(hidden_));
        const Index H = hidden_;
        for (Index l = 0; l < layers_; ++l) {
            if (options.init == LstmInit::Uniform) {
                init_uniform(w_ih(l), k, rng);
                init_uniform(w_hh(l), k, rng);
                init_uniform(bias(l), k, rng);
            } else {
                for (Index gate = 0; gate < 4; ++gate) init_orthogonal(w_ih(l).middleRows(gate * H, H), options.gain, rng);
                for (Index gate = 0; gate < 4; ++gate) init_orthogonal(w_hh(l).middleRows(gate * H, H), options.gain, rng);
                bias(l).setZero();
            }
            bias(l).segment(H, H).array() += static_cast<Scalar>(options.forget_bias);
        }
        has_forward_ = false;
    }

    Index input_dim() const { return input_dim_; }
    Index hidden() const { return hidden_; }
    Index layers() const { return layers_; }
    /// Network-style names: a sequence of in_dim() vectors to one out_dim() vector.
    Index in_dim() const { return input_dim_; }
    Index out_dim() const { return hidden_; }
    Index num_parameters() const { return params_.size(); }

    std::span<Scalar> parameters() { return {params_.data(), static_cast<std::size_t>(params_.size())}; }
    std::span<const Scalar> parameters() const { return {params_.data(), static_cast<std::size_t>(params_.size())}; }
    std::span<Scalar> gradients() { return {grads_.data(), static_cast<std::size_t>(grads_.size())}; }
    std::span<const Scalar> gradients() const { return {grads_.data(), static_cast<std::size_t>(grads_.size())}; }
    void zero_grad() { grads_.setZero(); }

    /// Views of layer l's parameters (4H x in_l, 4H x H, 4H) and gradients.
    MatrixMap w_ih(Index l) { return {params_.data() + off_w_ih(l), 4 * hidden_, layer_input_dim(l)}; }
    MatrixMap w_hh(Index l) { return {params_.data() + off_w_hh(l), 4 * hidden_, hidden_}; }
    VectorMap bias(Index l) { return {params_.data() + off_bias(l), 4 * hidden_}; }
    ConstMatrixMap w_ih(Index l) const { return {params_.data() + off_w_ih(l), 4 * hidden_, layer_input_dim(l)}; }
    ConstMatrixMap w_hh(Index l) const { return {params_.data() + off_w_hh(l), 4 * hidden_, hidden_}; }
    ConstVectorMap bias(Index l) const { return {params_.data() + off_bias(l), 4 * hidden_}; }
    MatrixMap grad_w_ih(Index l) { return {grads_.data() + off_w_ih(l), 4 * hidden_, layer_input_dim(l)}; }
    MatrixMap grad_w_hh(Index l) { return {grads_.data() + off_w_hh(l), 4 * hidden_, hidden_}; }
    VectorMap grad_bias(Index l) { return {grads_.data() + off_bias(l), 4 * hidden_}; }
    ConstMatrixMap grad_w_ih(Index l) const { return {grads_.data() + off_w_ih(l), 4 * hidden_, layer_input_dim(l)}; }
    ConstMatrixMap grad_w_hh(Index l) const { return {grads_.data() + off_w_hh(l), 4 * hidden_, hidden_}; }
    ConstVectorMap grad_bias(Index l) const { return {grads_.data() + off_bias(l), 4 * hidden_}; }

    /// Runs the batch `seqs` (sequence j is input_dim x T_j, T_j >= 1) and
    /// returns the top layer's last hidden state, hidden x B (column j at
    /// sequence j's own last step). The reference stays valid until the next
    /// forward. InvalidArgument for an empty batch or an empty sequence,
    /// ShapeError for a wrong row count, NumericError for NaN/inf inputs or
    /// outputs.
    const Matrix<Scalar>& forward(std::span<const Matrix<Scalar>> seqs) {
        // Messages are built only on failure: a call on valid input allocates
        // nothing once the workspaces have grown to the batch.
        const auto name = [](std::size_t j) { return "Lstm::forward: sequence " + std::to_string(j); };
        if (seqs.empty()) throw InvalidArgument("Lstm::forward: the batch is empty (no sequences)");
        for (std::size_t j = 0; j < seqs.size(); ++j) {
            if (seqs[j].rows() != input_dim_) check_shape(seqs[j], input_dim_, -1, name(j));
            if (seqs[j].cols() == 0) throw InvalidArgument(name(j) + " has no steps (every sequence needs >= 1)");
            if (!seqs[j].allFinite()) check_finite(seqs[j], name(j));
        }
        invalidate();
        lengths_.resize(seqs.size());
        for (std::size_t j = 0; j < seqs.size(); ++j) lengths_[j] = seqs[j].cols();
        plan();
        for (Index t = 0; t < steps(); ++t)
            for (Index r = 0; r < batch_[t]; ++r)
                X_.col(off_[t] + r) = seqs[static_cast<std::size_t>(order_[r])].col(t);
        return run_forward();
    }
    const Matrix<Scalar>& forward(const std::vector<Matrix<Scalar>>& seqs) {
        return forward(std::span<const Matrix<Scalar>>(seqs));
    }

    /// The same from a padded time-major batch: `x` is input_dim x (T_max * B)
    /// with column t * B + j holding step t of sequence j, B = lengths.size(),
    /// T_max = max(lengths). Columns past a sequence's length are never read.
    const Matrix<Scalar>& forward_padded(const Eigen::Ref<const Matrix<Scalar>>& x, std::span<const Index> lengths) {
        const char* what = "Lstm::forward_padded";
        if (lengths.empty()) throw InvalidArgument(std::string(what) + ": the batch is empty (no lengths)");
        Index t_max = 0;
        for (std::size_t j = 0; j < lengths.size(); ++j) {
            if (lengths[j] < 1)
                throw InvalidArgument(std::string(what) + ": sequence " + std::to_string(j) + " has length " +
                                      std::to_string(lengths[j]) + " (every sequence needs >= 1)");
            t_max = std::max(t_max, lengths[j]);
        }
        const Index B = static_cast<Index>(lengths.size());
        if (x.rows() != input_dim_ || x.cols() != t_max * B)
            check_shape(x, input_dim_, t_max * B, std::string(what) + ": x (input_dim x T_max*B)");
        invalidate();
        lengths_.assign(lengths.begin(), lengths.end());
        plan();
        for (Index t = 0; t < steps(); ++t)
            for (Index r = 0; r < batch_[t]; ++r) X_.col(off_[t] + r) = x.col(t * B + order_[r]);
        if (!X_.leftCols(total_).allFinite()) check_finite(X_.leftCols(total_), std::string(what) + ": x (within the sequence lengths)");
        return run_forward();
    }

    /// The last hidden state of the latest forward (hidden x B).
    const Matrix<Scalar>& last_hidden() const {
        require_forward("Lstm::last_hidden");
        return last_;
    }
    /// Number of sequences and their lengths in the latest forward.
    Index batch_size() const { return static_cast<Index>(lengths_.size()); }
    std::span<const Index> lengths() const { return lengths_; }

    /// The top layer's hidden states of sequence j (hidden x T_j).
    Matrix<Scalar> hidden_states(Index j) const {
        require_forward("Lstm::hidden_states");
        check_sequence_index(j, "Lstm::hidden_states");
        const Matrix<Scalar>& Hs = Hs_.back();
        Matrix<Scalar> out(hidden_, len(j));
        for (Index t = 0; t < len(j); ++t) out.col(t) = Hs.col(off_[t] + rank_[j]);
        return out;
    }
    /// The top layer's hidden states of every sequence.
    std::vector<Matrix<Scalar>> hidden_states() const {
        std::vector<Matrix<Scalar>> out;
        for (Index j = 0; j < batch_size(); ++j) out.push_back(hidden_states(j));
        return out;
    }

    /// Backpropagates dL/d(last hidden) (hidden x B) through the latest
    /// forward and adds dL/dtheta to gradients(). May be called again on the
    /// same forward (gradients add up). StateError before any forward.
    void backward(const Eigen::Ref<const Matrix<Scalar>>& d_last) {
        backward(d_last, std::span<const Matrix<Scalar>>{});
    }

    /// The same plus dL/d(top-layer hidden state at every step): d_hidden is
    /// empty (none) or holds one hidden x T_j matrix per sequence.
    void backward(const Eigen::Ref<const Matrix<Scalar>>& d_last, std::span<const Matrix<Scalar>> d_hidden) {
        const std::string what = "Lstm::backward";  // short enough to need no allocation
        require_forward("Lstm::backward");
        if (d_last.rows() != hidden_ || d_last.cols() != batch_size())
            check_shape(d_last, hidden_, batch_size(), what + ": d_last (hidden x batch)");
        if (!d_last.allFinite()) check_finite(d_last, what + ": d_last");
        if (!d_hidden.empty()) {
            if (static_cast<Index>(d_hidden.size()) != batch_size())
                throw ShapeError(what + ": d_hidden has " + std::to_string(d_hidden.size()) +
                                 " matrices, expected one per sequence (" + std::to_string(batch_size()) + ")");
            for (Index j = 0; j < batch_size(); ++j) {
                const Matrix<Scalar>& dj = d_hidden[static_cast<std::size_t>(j)];
                const auto name = [&] { return what + ": d_hidden[" + std::to_string(j) + "]"; };
                if (dj.rows() != hidden_ || dj.cols() != len(j)) check_shape(dj, hidden_, len(j), name() + " (hidden x T_j)");
                if (!dj.allFinite()) check_finite(dj, name());
            }
        }
        run_backward(d_last, d_hidden);
    }
    void backward(const Eigen::Ref<const Matrix<Scalar>>& d_last, const std::vector<Matrix<Scalar>>& d_hidden) {
        backward(d_last, std::span<const Matrix<Scalar>>(d_hidden));
    }

    /// dL/d(inputs) of the latest backward: one input_dim x T_j matrix per
    /// sequence. Computed on request, so a backward that needs only parameter
    /// gradients does not pay for it. StateError unless a backward followed
    /// the latest forward.
    std::vector<Matrix<Scalar>> input_gradients() const {
        if (!has_backward_) throw StateError("Lstm::input_gradients: call backward after forward first");
        Matrix<Scalar> dX(input_dim_, total_);
        detail::matmul_tn<Scalar>(w_ih(0), dG_.leftCols(total_), dX, false);
        std::vector<Matrix<Scalar>> out;
        for (Index j = 0; j < batch_size(); ++j) {
            Matrix<Scalar> g(input_dim_, len(j));
            for (Index t = 0; t < len(j); ++t) g.col(t) = dX.col(off_[t] + rank_[j]);
            out.push_back(std::move(g));
        }
        return out;
    }

    /// Writes the architecture and parameters under `prefix` + ".lstm.*".
    void save(ArchiveWriter& w, std::string_view prefix) const {
        const std::string b = std::string(prefix) + ".lstm.";
        w.write_u64(b + "input_dim", static_cast<std::uint64_t>(input_dim_));
        w.write_u64(b + "hidden", static_cast<std::uint64_t>(hidden_));
        w.write_u64(b + "layers", static_cast<std::uint64_t>(layers_));
        w.write_span(b + "parameters", params_.data(), static_cast<std::size_t>(params_.size()));
    }

    /// Restores parameters written by save(). FormatError (naming the field)
    /// if the stored architecture differs from this object's or the scalar
    /// type differs; the parameters are unchanged unless everything is valid.
    void load(ArchiveReader& r, std::string_view prefix) {
        const std::string b = std::string(prefix) + ".lstm.";
        const auto expect = [&](const std::string& field, Index mine) {
            const std::uint64_t v = r.read_u64(b + field);
            if (v != static_cast<std::uint64_t>(mine))
                r.fail(b + field, "is " + std::to_string(v) + " but this Lstm has " + std::to_string(mine));
        };
        expect("input_dim", input_dim_);
        expect("hidden", hidden_);
        expect("layers", layers_);
        const Matrix<Scalar> p = r.template read_array<Scalar>(b + "parameters", params_.size(), 1);
        params_ = p;
        has_forward_ = false;
        has_backward_ = false;
    }

    /// Builds an Lstm from what save() wrote (architecture from the file).
    /// For whole files use nn::save_network / nn::load_network (nn/serialize.hpp).
    static Lstm restore(ArchiveReader& r, std::string_view prefix) {
        const std::string b = std::string(prefix) + ".lstm.";
        const auto dim = [&](const std::string& field) {
            const std::uint64_t v = r.read_u64(b + field);
            if (v < 1 || v > (std::uint64_t{1} << 24)) r.fail(b + field, "is " + std::to_string(v) + ", not a valid size");
            return static_cast<Index>(v);
        };
        const Index input_dim = dim("input_dim");
        const Index hidden = dim("hidden");
        const Index layers = dim("layers");
        Lstm lstm(input_dim, hidden, layers);
        const Matrix<Scalar> p = r.template read_array<Scalar>(b + "parameters", lstm.params_.size(), 1);
        lstm.params_ = p;
        return lstm;
    }

private:
    /// Sizes everything, parameters zero (the public constructor initialises them).
    Lstm(Index input_dim, Index hidden, Index layers) : input_dim_(input_dim), hidden_(hidden), layers_(layers) {
        if (input_dim < 1 || hidden < 1 || layers < 1)
            throw InvalidArgument("Lstm: input_dim, hidden and layers must be >= 1, got " + std::to_string(input_dim) +
                                  ", " + std::to_string(hidden) + ", " + std::to_string(layers));
        Index n = 0;
        for (Index l = 0; l < layers; ++l) {
            offsets_.push_back(n);
            n += 4 * hidden * (layer_input_dim(l) + hidden + 1);
        }
        params_ = Vector<Scalar>::Zero(n);
        grads_ = Vector<Scalar>::Zero(n);
        G_.resize(static_cast<std::size_t>(layers));
        C_.resize(static_cast<std::size_t>(layers));
        TC_.resize(static_cast<std::size_t>(layers));
        Hs_.resize(static_cast<std::size_t>(layers));
    }

    Index layer_input_dim(Index l) const { return l == 0 ? input_dim_ : hidden_; }
    Index off_w_ih(Index l) const {
        check_layer(l);
        return offsets_[static_cast<std::size_t>(l)];
    }
    Index off_w_hh(Index l) const { return off_w_ih(l) + 4 * hidden_ * layer_input_dim(l); }
    Index off_bias(Index l) const { return off_w_hh(l) + 4 * hidden_ * hidden_; }
    void check_layer(Index l) const {
        if (l < 0 || l >= layers_)
            throw InvalidArgument("Lstm: layer " + std::to_string(l) + " out of range [0, " + std::to_string(layers_) +
                                  ")");
    }
    void check_sequence_index(Index j, const std::string& what) const {
        if (j < 0 || j >= batch_size())
            throw InvalidArgument(what + ": sequence " + std::to_string(j) + " out of range [0, " +
                                  std::to_string(batch_size()) + ")");
    }
    void require_forward(const char* what) const {
        if (!has_forward_) throw StateError(std::string(what) + ": call forward first");
    }
    Index steps() const { return static_cast<Index>(batch_.size()); }
    Index len(Index j) const { return lengths_[static_cast<std::size_t>(j)]; }

    /// Packing plan: order_[r] is the sequence at rank r (stable sort by
    /// decreasing length), rank_ its inverse; step t occupies the packed
    /// columns [off_[t], off_[t] + batch_[t]).
    void invalidate() {
        has_forward_ = false;
        has_backward_ = false;
    }
    /// Builds the plan for lengths_ (all >= 1) and grows the workspaces.
    void plan() {
        const Index B = static_cast<Index>(lengths_.size());
        order_.resize(lengths_.size());
        std::iota(order_.begin(), order_.end(), Index{0});
        // Stable insertion sort by decreasing length: batches are small, and
        // unlike std::stable_sort it needs no temporary buffer.
        for (std::size_t i = 1; i < order_.size(); ++i) {
            const Index v = order_[i];
            std::size_t k = i;
            for (; k > 0 && len(order_[k - 1]) < len(v); --k) order_[k] = order_[k - 1];
            order_[k] = v;
        }
        rank_.resize(lengths_.size());
        for (Index r = 0; r < B; ++r) rank_[static_cast<std::size_t>(order_[static_cast<std::size_t>(r)])] = r;
        const Index T = len(order_[0]);
        batch_.assign(static_cast<std::size_t>(T), 0);
        off_.assign(static_cast<std::size_t>(T) + 1, 0);
        Index active = B;
        for (Index t = 0; t < T; ++t) {
            while (len(order_[static_cast<std::size_t>(active - 1)]) <= t) --active;
            batch_[static_cast<std::size_t>(t)] = active;
            off_[static_cast<std::size_t>(t) + 1] = off_[static_cast<std::size_t>(t)] + active;
        }
        total_ = off_.back();
        const Index H = hidden_;
        detail::reserve_cols(X_, input_dim_, total_);
        for (Index l = 0; l < layers_; ++l) {
            detail::reserve_cols(G_[static_cast<std::size_t>(l)], 4 * H, total_);
            detail::reserve_cols(C_[static_cast<std::size_t>(l)], H, total_);
            detail::reserve_cols(TC_[static_cast<std::size_t>(l)], H, total_);
            detail::reserve_cols(Hs_[static_cast<std::size_t>(l)], H, total_);
        }
    }

    const Matrix<Scalar>& run_forward() {
        using Array = Eigen::Array<Scalar, Eigen::Dynamic, 1>;
        const Index H = hidden_;
        for (Index l = 0; l < layers_; ++l) {
            const auto ls = static_cast<std::size_t>(l);
            const Matrix<Scalar>& in = l == 0 ? X_ : Hs_[ls - 1];
            Matrix<Scalar>& G = G_[ls];
            Matrix<Scalar>& C = C_[ls];
            Matrix<Scalar>& TC = TC_[ls];
            Matrix<Scalar>& Hs = Hs_[ls];
            const ConstMatrixMap Wih = std::as_const(*this).w_ih(l);
            const ConstMatrixMap Whh = std::as_const(*this).w_hh(l);
            const Eigen::Map<const Array> b(params_.data() + off_bias(l), 4 * H);
            // Input projections of every step and sequence at once: the
            // recurrence below is then left with one (4H x H)(H x b_t) product.
            detail::matmul_nn<Scalar>(Wih, in.leftCols(total_), G.leftCols(total_), false);
            for (Index t = 0; t < steps(); ++t) {
                const Index o = off_[static_cast<std::size_t>(t)];
                const Index bt = batch_[static_cast<std::size_t>(t)];
                const Index prev = t > 0 ? off_[static_cast<std::size_t>(t) - 1] : 0;
                if (t > 0) detail::matmul_nn<Scalar>(Whh, Hs.middleCols(prev, bt), G.middleCols(o, bt), true);
                // Gate nonlinearities column by column over contiguous
                // segments: Eigen vectorises these, whereas a whole-matrix
                // expression with a broadcast bias ran many times slower.
                for (Index j = 0; j < bt; ++j) {
                    Eigen::Map<Array> g(G.col(o + j).data(), 4 * H);
                    g.head(2 * H) = (g.head(2 * H) + b.head(2 * H)).logistic();
                    g.segment(2 * H, H) = (g.segment(2 * H, H) + b.segment(2 * H, H)).tanh();
                    g.tail(H) = (g.tail(H) + b.tail(H)).logistic();
                    Eigen::Map<Array> c(C.col(o + j).data(), H);
                    if (t > 0) {
                        const Eigen::Map<const Array> c_prev(C.col(prev + j).data(), H);
                        c = g.segment(H, H) * c_prev + g.head(H) * g.segment(2 * H, H);
                    } else {
                        c = g.head(H) * g.segment(2 * H, H);
                    }
                    Eigen::Map<Array> tc(TC.col(o + j).data(), H);
                    tc = c.tanh();
                    Eigen::Map<Array>(Hs.col(o + j).data(), H) = g.tail(H) * tc;
                }
            }
        }
        const Matrix<Scalar>& top = Hs_.back();
        last_.resize(H, batch_size());
        for (Index j = 0; j < batch_size(); ++j) last_.col(j) = top.col(off_[static_cast<std::size_t>(len(j)) - 1] + rank_[j]);
        if (!last_.allFinite()) check_finite(last_, "Lstm::forward: last hidden state (are the parameters finite?)");
        has_forward_ = true;
        return last_;
    }

    void run_backward(const Eigen::Ref<const Matrix<Scalar>>& d_last, std::span<const Matrix<Scalar>> d_hidden) {
        using Array = Eigen::Array<Scalar, Eigen::Dynamic, 1>;
        const Index H = hidden_;
        const Index B = batch_size();
        const Index N = total_;
        detail::reserve_cols(dG_, 4 * H, N);
        detail::reserve_cols(dH_, H, N);
        detail::reserve_cols(P_, H, N);
        detail::reserve_cols(dC_, H, B);

        // dH holds dL/dh of the current layer at every packed column; the
        // recurrence adds W_hh^T dgates_t into the columns of step t - 1.
        dH_.leftCols(N).setZero();
        for (Index j = 0; j < B; ++j) {
            const Index r = rank_[j];
            dH_.col(off_[static_cast<std::size_t>(len(j)) - 1] + r) += d_last.col(j);
            if (!d_hidden.empty()) {
                const Matrix<Scalar>& dj = d_hidden[static_cast<std::size_t>(j)];
                for (Index t = 0; t < len(j); ++t) dH_.col(off_[static_cast<std::size_t>(t)] + r) += dj.col(t);
            }
        }

        for (Index l = layers_ - 1; l >= 0; --l) {
            const auto ls = static_cast<std::size_t>(l);
            const Matrix<Scalar>& in = l == 0 ? X_ : Hs_[ls - 1];
            const Matrix<Scalar>& G = G_[ls];
            const Matrix<Scalar>& C = C_[ls];
            const Matrix<Scalar>& TC = TC_[ls];
            const Matrix<Scalar>& Hs = Hs_[ls];
            // The recurrence multiplies by W_hh^T once per step; a transposed
            // copy turns that into the plain product the fast narrow (batch
            // 1) kernels serve, instead of re-packing W_hh^T at every step.
            WhhT_ = w_hh(l).transpose();
            // Columns of sequences that end at step t were never written by
            // a later step (later steps use fewer columns), so one zeroing
            // makes their incoming cell gradient zero.
            dC_.leftCols(B).setZero();
            for (Index t = steps() - 1; t >= 0; --t) {
                const Index o = off_[static_cast<std::size_t>(t)];
                const Index bt = batch_[static_cast<std::size_t>(t)];
                const Index prev = t > 0 ? off_[static_cast<std::size_t>(t) - 1] : 0;
                for (Index j = 0; j < bt; ++j) {
                    const Eigen::Map<const Array> g(G.col(o + j).data(), 4 * H);
                    const auto gi = g.head(H);
                    const auto gf = g.segment(H, H);
                    const auto gg = g.segment(2 * H, H);
                    const auto go = g.tail(H);
                    const Eigen::Map<const Array> tc(TC.col(o + j).data(), H);
                    const Eigen::Map<const Array> dh(dH_.col(o + j).data(), H);
                    Eigen::Map<Array> dc(dC_.col(j).data(), H);
                    Eigen::Map<Array> dg(dG_.col(o + j).data(), 4 * H);
                    dc += dh * go * (Scalar(1) - tc.square());
                    dg.head(H) = dc * gg * gi * (Scalar(1) - gi);
                    if (t > 0) {
                        const Eigen::Map<const Array> c_prev(C.col(prev + j).data(), H);
                        dg.segment(H, H) = dc * c_prev * gf * (Scalar(1) - gf);
                    } else {
                        dg.segment(H, H).setZero();
                    }
                    dg.segment(2 * H, H) = dc * gi * (Scalar(1) - gg.square());
                    dg.tail(H) = dh * tc * go * (Scalar(1) - go);
                    dc *= gf;
                }
                if (t > 0) detail::matmul_nn<Scalar>(WhhT_, dG_.middleCols(o, bt), dH_.middleCols(prev, bt), true);
            }

            VectorMap db = grad_bias(l);
            for (Index k = 0; k < N; ++k) db += dG_.col(k);
            detail::matmul_nt<Scalar>(dG_.leftCols(N), in.leftCols(N), grad_w_ih(l), true);
            // dW_hh = sum_t dgates_t h_{t-1}^T as one product: P holds, for
            // each packed column of steps >= 1, the previous hidden state of
            // the same sequence (h_{-1} = 0 makes step 0 contribute nothing).
            const Index first = batch_[0];
            for (Index t = 1; t < steps(); ++t)
                P_.middleCols(off_[static_cast<std::size_t>(t)] - first, batch_[static_cast<std::size_t>(t)]) =
                    Hs.middleCols(off_[static_cast<std::size_t>(t) - 1], batch_[static_cast<std::size_t>(t)]);
            if (N > first)
                detail::matmul_nt<Scalar>(dG_.middleCols(first, N - first), P_.leftCols(N - first), grad_w_hh(l), true);
            if (l > 0) detail::matmul_tn<Scalar>(w_ih(l), dG_.leftCols(N), dH_.leftCols(N), false);
        }
        has_backward_ = true;
    }

    Index input_dim_, hidden_, layers_;
    std::vector<Index> offsets_;
    Vector<Scalar> params_, grads_;

    // Latest batch: lengths, packing plan, packed input and per-layer caches
    // (G: activated gates, C: cells, TC: tanh(cells), Hs: hidden states).
    std::vector<Index> lengths_, order_, rank_, batch_, off_;
    Index total_ = 0;
    Matrix<Scalar> X_, last_;
    std::vector<Matrix<Scalar>> G_, C_, TC_, Hs_;
    // Backward workspace (dG_ of layer 0 is kept for input_gradients()).
    Matrix<Scalar> dG_, dH_, P_, dC_, WhhT_;
    bool has_forward_ = false;
    bool has_backward_ = false;
};

}  // namespace mpirl::nn
