// Lstm: agreement with torch.nn.LSTM, finite-difference gradients, masking of
// unequal lengths, learning a task that needs memory, save/load, determinism
// and the errors bad input must raise.
#include <catch2/catch.hpp>

#include <mpirl/core/serialize.hpp>
#include <mpirl/nn/adam.hpp>
#include <mpirl/nn/clip.hpp>
#include <mpirl/nn/lstm.hpp>
#include <mpirl/nn/serialize.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <span>
#include <vector>

namespace fs = std::filesystem;
using mpirl::Index;
using mpirl::Matrix;
using mpirl::Rng;
using mpirl::nn::Lstm;
using mpirl::nn::LstmInit;
using mpirl::nn::LstmOptions;

namespace {

fs::path temp_file(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() / "mpirl_test_nn";
    fs::create_directories(dir);
    return dir / name;
}

template <class S>
std::vector<Matrix<S>> random_batch(Index dim, const std::vector<Index>& lengths, Rng& rng) {
    std::vector<Matrix<S>> seqs;
    for (Index n : lengths) {
        Matrix<S> x(dim, n);
        rng.fill_normal(x);
        seqs.push_back(x);
    }
    return seqs;
}

// A loss that reads every output: L = <A, last> + sum_j <V_j, H_j>, so that
// dL/dlast = A and dL/dH_j = V_j.
struct LinearLoss {
    Matrix<double> a;
    std::vector<Matrix<double>> v;  // empty: loss on the last state only

    double operator()(Lstm<double>& lstm, const std::vector<Matrix<double>>& seqs) const {
        double loss = (a.array() * lstm.forward(seqs).array()).sum();
        for (std::size_t j = 0; j < v.size(); ++j)
            loss += (v[j].array() * lstm.hidden_states(static_cast<Index>(j)).array()).sum();
        return loss;
    }
};

double central_difference(const std::function<double()>& f, double& x, double eps) {
    const double x0 = x;
    x = x0 + eps;
    const double up = f();
    x = x0 - eps;
    const double down = f();
    x = x0;
    return (up - down) / (2 * eps);
}

void check_gradients(bool loss_on_all_states) {
    Rng rng(7);
    const Index in = 3, hidden = 5;
    const std::vector<Index> lengths{4, 1, 6, 3};
    LstmOptions opt;
    opt.forget_bias = 0.5;
    Lstm<double> lstm(in, hidden, 2, rng, opt);
    // Larger weights than the default init push gates away from their
    // linear region, so a wrong derivative of a nonlinearity shows.
    for (double& p : lstm.parameters()) p *= 2.5;
    std::vector<Matrix<double>> seqs = random_batch<double>(in, lengths, rng);
    LinearLoss loss;
    loss.a = Matrix<double>(hidden, static_cast<Index>(lengths.size()));
    rng.fill_normal(loss.a);
    if (loss_on_all_states)
        for (Index n : lengths) {
            Matrix<double> v(hidden, n);
            rng.fill_normal(v);
            loss.v.push_back(v);
        }

    lstm.zero_grad();
    lstm.forward(seqs);
    if (loss_on_all_states)
        lstm.backward(loss.a, loss.v);
    else
        lstm.backward(loss.a);
    const std::vector<Matrix<double>> dx = lstm.input_gradients();
    const std::vector<double> analytic(lstm.gradients().begin(), lstm.gradients().end());

    const auto f = [&] { return loss(lstm, seqs); };
    const double eps = 1e-6;
    double worst = 0;
    for (std::size_t k = 0; k < analytic.size(); ++k) {
        const double numeric = central_difference(f, lstm.parameters()[k], eps);
        worst = std::max(worst, std::abs(numeric - analytic[k]) / std::max(1.0, std::abs(numeric)));
    }
    INFO("worst relative parameter-gradient error " << worst);
    CHECK(worst < 1e-7);

    REQUIRE(dx.size() == seqs.size());
    double worst_x = 0;
    for (std::size_t j = 0; j < seqs.size(); ++j) {
        REQUIRE(dx[j].rows() == in);
        REQUIRE(dx[j].cols() == lengths[j]);
        for (Index t = 0; t < lengths[j]; ++t)
            for (Index d = 0; d < in; ++d) {
                const double numeric = central_difference(f, seqs[j](d, t), eps);
                worst_x = std::max(worst_x, std::abs(numeric - dx[j](d, t)) / std::max(1.0, std::abs(numeric)));
            }
    }
    INFO("worst relative input-gradient error " << worst_x);
    CHECK(worst_x < 1e-7);
}

}  // namespace

TEST_CASE("Lstm: parameter layout is one buffer of W_ih, W_hh, b per layer", "[nn][lstm]") {
    Rng rng(1);
    Lstm<float> lstm(7, 4, 3, rng);
    REQUIRE(lstm.num_parameters() == 16 * (7 + 4 + 1) + 2 * 16 * (4 + 4 + 1));
    REQUIRE(static_cast<Index>(lstm.parameters().size()) == lstm.num_parameters());
    REQUIRE(static_cast<Index>(lstm.gradients().size()) == lstm.num_parameters());
    REQUIRE(lstm.w_ih(0).rows() == 16);
    REQUIRE(lstm.w_ih(0).cols() == 7);
    REQUIRE(lstm.w_ih(1).cols() == 4);
    REQUIRE(lstm.w_hh(2).cols() == 4);
    REQUIRE(lstm.bias(2).size() == 16);
    // The views alias the flat buffer in the documented order.
    REQUIRE(lstm.w_ih(0).data() == lstm.parameters().data());
    REQUIRE(lstm.w_hh(0).data() == lstm.parameters().data() + 16 * 7);
    REQUIRE(lstm.bias(0).data() == lstm.parameters().data() + 16 * 11);
    REQUIRE(lstm.w_ih(1).data() == lstm.parameters().data() + 16 * 12);
    REQUIRE(lstm.bias(2).data() + 16 == lstm.parameters().data() + lstm.num_parameters());
    REQUIRE(lstm.grad_w_hh(1).data() == lstm.gradients().data() + 16 * 12 + 16 * 4);
    // Uniform init: every value within PyTorch's bound 1/sqrt(hidden).
    for (float p : lstm.parameters()) REQUIRE(std::abs(p) <= 0.5f);
    REQUIRE_THROWS_AS(lstm.w_ih(3), mpirl::InvalidArgument);
}

TEST_CASE("Lstm: initialisation options", "[nn][lstm]") {
    Rng rng(2);
    LstmOptions opt;
    opt.init = LstmInit::Orthogonal;
    opt.gain = 1.5;
    opt.forget_bias = 1.0;
    Lstm<double> lstm(3, 6, 2, rng, opt);
    for (Index l = 0; l < 2; ++l) {
        for (Index gate = 0; gate < 4; ++gate) {
            const Matrix<double> q = lstm.w_hh(l).middleRows(gate * 6, 6);
            CHECK((q.transpose() * q - 2.25 * Matrix<double>::Identity(6, 6)).norm() < 1e-9);
            const Matrix<double> u = lstm.w_ih(l).middleRows(gate * 6, 6);
            CHECK((u.transpose() * u - 2.25 * Matrix<double>::Identity(u.cols(), u.cols())).norm() < 1e-9);
        }
        CHECK(lstm.bias(l).segment(0, 6).isZero());
        CHECK(lstm.bias(l).segment(6, 6).isConstant(1.0));
        CHECK(lstm.bias(l).segment(12, 12).isZero());
    }
    LstmOptions bad;
    bad.init = LstmInit::Orthogonal;
    bad.gain = 0;
    REQUIRE_THROWS_AS(Lstm<double>(3, 6, 2, rng, bad), mpirl::InvalidArgument);
    bad = {};
    bad.forget_bias = std::numeric_limits<double>::quiet_NaN();
    REQUIRE_THROWS_AS(Lstm<double>(3, 6, 2, rng, bad), mpirl::InvalidArgument);
}

TEST_CASE("Lstm: matches torch.nn.LSTM on a packed batch of unequal lengths", "[nn][lstm]") {
    // Reference: torch.nn.LSTM(3, 4, num_layers=2) in float64 with
    // weight_*_l{l}[r, c] = our flat parameter k = 0.5 sin(0.37 k + 0.1)
    // (column-major per matrix, layer by layer), bias_ih = our bias,
    // bias_hh = 0, x_j[d, t] = cos(0.3 (d + 1)(t + 1) + j), lengths (5, 3, 6)
    // through pack_padded_sequence(enforce_sorted=False); h_n[-1] below.
    Rng rng(0);
    Lstm<double> lstm(3, 4, 2, rng);
    REQUIRE(lstm.num_parameters() == 272);
    for (Index k = 0; k < lstm.num_parameters(); ++k)
        lstm.parameters()[static_cast<std::size_t>(k)] = 0.5 * std::sin(0.37 * static_cast<double>(k) + 0.1);
    const std::vector<Index> lengths{5, 3, 6};
    std::vector<Matrix<double>> seqs;
    for (std::size_t j = 0; j < lengths.size(); ++j) {
        Matrix<double> x(3, lengths[j]);
        for (Index t = 0; t < x.cols(); ++t)
            for (Index d = 0; d < 3; ++d)
                x(d, t) = std::cos(0.3 * static_cast<double>((d + 1) * (t + 1)) + static_cast<double>(j));
        seqs.push_back(x);
    }
    Matrix<double> expected(4, 3);
    expected << -0.066607686158, -0.071795605583, -0.077914177716,  //
        -0.101784759615, -0.108212201971, -0.095026872661,          //
        -0.121966924426, -0.130059548638, -0.098244089416,          //
        -0.124398339364, -0.134411821181, -0.087319733417;
    const Matrix<double>& last = lstm.forward(seqs);
    REQUIRE(last.rows() == 4);
    REQUIRE(last.cols() == 3);
    CHECK((last - expected).cwiseAbs().maxCoeff() < 1e-11);
    // Second step of sequence 1 (torch's padded output[1, 1]).
    Eigen::Vector4d h11(-0.069119898301, -0.105158992380, -0.128059111034, -0.134298115208);
    CHECK((lstm.hidden_states(1).col(1) - h11).cwiseAbs().maxCoeff() < 1e-11);
}

TEST_CASE("Lstm: float (SIMD products) agrees with double (Eigen products)", "[nn][lstm]") {
    // The gradient checks run in double; this carries their verdict over to
    // float, whose products take other code paths (nn/detail/gemm.hpp), at
    // both the narrow (batch 1) and the blocked (batch 16) shapes, with a
    // hidden size that is no multiple of the vector width.
    Rng rng(11);
    const Index in = 13, hidden = 20;
    Lstm<double> ld(in, hidden, 2, rng);
    Lstm<float> lf(in, hidden, 2, rng);
    for (Index k = 0; k < ld.num_parameters(); ++k)
        lf.parameters()[static_cast<std::size_t>(k)] = static_cast<float>(ld.parameters()[static_cast<std::size_t>(k)]);
    for (const std::vector<Index>& lengths : {std::vector<Index>{40}, std::vector<Index>{9, 40, 17, 33, 1, 40, 25, 8,
                                                                                          12, 30, 40, 2, 19, 22, 5, 36}}) {
        INFO("batch " << lengths.size());
        const std::vector<Matrix<double>> xd = random_batch<double>(in, lengths, rng);
        std::vector<Matrix<float>> xf;
        for (const auto& x : xd) xf.push_back(x.cast<float>());
        Matrix<double> dd(hidden, static_cast<Index>(lengths.size()));
        rng.fill_normal(dd);
        ld.zero_grad();
        lf.zero_grad();
        const Matrix<double> yd = ld.forward(xd);
        const Matrix<float> yf = lf.forward(xf);
        CHECK((yf.cast<double>() - yd).cwiseAbs().maxCoeff() < 1e-5);
        ld.backward(dd);
        lf.backward(dd.cast<float>());
        double worst = 0, scale = 0;
        for (Index k = 0; k < ld.num_parameters(); ++k) {
            const double g = ld.gradients()[static_cast<std::size_t>(k)];
            worst = std::max(worst, std::abs(g - static_cast<double>(lf.gradients()[static_cast<std::size_t>(k)])));
            scale = std::max(scale, std::abs(g));
        }
        CHECK(worst < 1e-4 * std::max(1.0, scale));
        const auto gxd = ld.input_gradients();
        const auto gxf = lf.input_gradients();
        for (std::size_t j = 0; j < gxd.size(); ++j)
            CHECK((gxf[j].cast<double>() - gxd[j]).cwiseAbs().maxCoeff() < 1e-4 * std::max(1.0, scale));
    }
}

TEST_CASE("Lstm: gradients match finite differences (loss on the last state)", "[nn][lstm][gradient]") {
    check_gradients(false);
}

TEST_CASE("Lstm: gradients match finite differences (loss on every hidden state)", "[nn][lstm][gradient]") {
    check_gradients(true);
}

TEMPLATE_TEST_CASE("Lstm: a sequence's result does not depend on its batch or padding", "[nn][lstm][mask]", float,
                   double) {
    using S = TestType;
    const S tol = std::is_same_v<S, float> ? S(1e-5) : S(1e-12);
    Rng rng(3);
    Lstm<S> lstm(4, 8, 2, rng);
    const std::vector<Index> lengths{5, 9, 1, 9, 3};
    const std::vector<Matrix<S>> seqs = random_batch<S>(4, lengths, rng);
    Matrix<S> d_last(8, 5);
    rng.fill_normal(d_last);

    // Batch result and gradient.
    lstm.zero_grad();
    const Matrix<S> last = lstm.forward(seqs);
    const std::vector<Matrix<S>> states = lstm.hidden_states();
    lstm.backward(d_last);
    const Matrix<S> grad_batch = Eigen::Map<const Matrix<S>>(lstm.gradients().data(), lstm.num_parameters(), 1);
    const std::vector<Matrix<S>> dx_batch = lstm.input_gradients();

    // Each sequence alone: same outputs, and the batch gradient is the sum
    // of the single-sequence gradients (nothing leaks past a sequence's end).
    lstm.zero_grad();
    for (std::size_t j = 0; j < seqs.size(); ++j) {
        INFO("sequence " << j);
        const Matrix<S> alone = lstm.forward(std::vector<Matrix<S>>{seqs[j]});
        CHECK((alone.col(0) - last.col(static_cast<Index>(j))).cwiseAbs().maxCoeff() < tol);
        CHECK((lstm.hidden_states(0) - states[j]).cwiseAbs().maxCoeff() < tol);
        REQUIRE(states[j].cols() == lengths[j]);
        CHECK((states[j].col(lengths[j] - 1) - last.col(static_cast<Index>(j))).cwiseAbs().maxCoeff() == S(0));
        lstm.backward(d_last.col(static_cast<Index>(j)));
        CHECK((lstm.input_gradients()[0] - dx_batch[j]).cwiseAbs().maxCoeff() < tol);
    }
    const Matrix<S> grad_sum = Eigen::Map<const Matrix<S>>(lstm.gradients().data(), lstm.num_parameters(), 1);
    CHECK((grad_sum - grad_batch).cwiseAbs().maxCoeff() < tol * (S(1) + grad_batch.cwiseAbs().maxCoeff()));

    // Padded time-major input with NaN in the padding: never read.
    const Index t_max = 9, B = 5;
    Matrix<S> padded = Matrix<S>::Constant(4, t_max * B, std::numeric_limits<S>::quiet_NaN());
    for (Index j = 0; j < B; ++j)
        for (Index t = 0; t < lengths[static_cast<std::size_t>(j)]; ++t)
            padded.col(t * B + j) = seqs[static_cast<std::size_t>(j)].col(t);
    const Matrix<S>& last_padded = lstm.forward_padded(padded, lengths);
    CHECK(last_padded == last);
}

TEST_CASE("Lstm: learns to remember the sign of the first of 50 steps", "[nn][lstm][learning][slow]") {
    // x_t ~ N(0, 1) for all 50 steps, label = [x_0 > 0], a linear head on
    // the last hidden state: only a network that keeps x_0 through 49 steps
    // of noise of the same size can beat 50%. Forget bias 5 (sigmoid = 0.993)
    // lets the gradient of step 0 reach the loss at all; with PyTorch's
    // default (0) neither this Lstm nor torch.nn.LSTM leaves 50% within
    // thousands of steps. Clipping damps the loss spikes such tasks show.
    const Index T = 50, hidden = 16, batch = 32;
    const int iterations = 1200;
    const double lr = 5e-3;
    Rng rng(2024);
    LstmOptions opt;
    opt.forget_bias = 5.0;
    Lstm<float> lstm(1, hidden, 2, rng, opt);
    Matrix<float> head(1, hidden + 1);  // [w, bias]
    rng.fill_uniform(head, -0.1, 0.1);
    mpirl::nn::AdamOptions aopt;
    aopt.lr = lr;
    mpirl::nn::Adam<float> adam_lstm(aopt), adam_head(aopt);

    const auto make_batch = [&](Index n, std::vector<Matrix<float>>& xs, std::vector<float>& ys) {
        xs.assign(static_cast<std::size_t>(n), Matrix<float>(1, T));
        ys.resize(static_cast<std::size_t>(n));
        for (std::size_t j = 0; j < xs.size(); ++j) {
            rng.fill_normal(xs[j]);
            ys[j] = xs[j](0, 0) > 0 ? 1.f : 0.f;
        }
    };
    const auto logit = [&](const Matrix<float>& h, Index j) {
        return head.leftCols(hidden).row(0).dot(h.col(j)) + head(0, hidden);
    };

    std::vector<Matrix<float>> xs;
    std::vector<float> ys;
    Matrix<float> d_last(hidden, batch), head_grad(1, hidden + 1);
    for (int it = 0; it < iterations; ++it) {
        make_batch(batch, xs, ys);
        const Matrix<float>& h = lstm.forward(xs);
        head_grad.setZero();
        for (Index j = 0; j < batch; ++j) {
            // d BCE-with-logits / d logit = sigmoid(logit) - y, batch mean.
            const float z = logit(h, j);
            const float dz = (1.f / (1.f + std::exp(-z)) - ys[static_cast<std::size_t>(j)]) / batch;
            d_last.col(j) = dz * head.leftCols(hidden).row(0).transpose();
            head_grad.leftCols(hidden) += dz * h.col(j).transpose();
            head_grad(0, hidden) += dz;
        }
        lstm.zero_grad();
        lstm.backward(d_last);
        mpirl::nn::clip_grad_norm(lstm.gradients(), 1.0f);
        const double decay = 1.0 - 0.9 * it / iterations;  // linear to lr / 10
        adam_lstm.set_lr(lr * decay);
        adam_head.set_lr(lr * decay);
        adam_lstm.step(lstm.parameters(), lstm.gradients());
        adam_head.step(std::span<float>(head.data(), static_cast<std::size_t>(head.size())),
                       std::span<const float>(head_grad.data(), static_cast<std::size_t>(head_grad.size())));
    }

    const Index n_test = 2000;
    make_batch(n_test, xs, ys);
    const Matrix<float>& h = lstm.forward(xs);
    Index correct = 0;
    for (Index j = 0; j < n_test; ++j) correct += (logit(h, j) > 0) == (ys[static_cast<std::size_t>(j)] > 0.5f);
    const double accuracy = static_cast<double>(correct) / static_cast<double>(n_test);
    INFO("held-out accuracy " << accuracy);
    REQUIRE(accuracy >= 0.95);
}

TEST_CASE("Lstm: save/load round trip and architecture checks", "[nn][lstm][serialize]") {
    Rng rng(5);
    Lstm<float> a(6, 8, 2, rng);
    const auto path = temp_file("lstm_roundtrip.bin");
    mpirl::nn::save_network(path, a);

    Lstm<float> b(6, 8, 2, rng);  // different draws
    REQUIRE_FALSE(std::equal(a.parameters().begin(), a.parameters().end(), b.parameters().begin()));
    mpirl::nn::load_network(path, b);
    REQUIRE(std::equal(a.parameters().begin(), a.parameters().end(), b.parameters().begin()));
    const std::vector<Matrix<float>> seqs = random_batch<float>(6, {7, 3}, rng);
    const Matrix<float> ya = a.forward(seqs);
    REQUIRE(b.forward(seqs) == ya);

    SECTION("restore builds the architecture from the file") {
        mpirl::ArchiveReader r(path, mpirl::nn::kNetworkMagic, 1, mpirl::nn::kNetworkFormatVersion);
        Lstm<float> c = Lstm<float>::restore(r, "net");
        r.expect_end();
        REQUIRE(c.input_dim() == 6);
        REQUIRE(c.hidden() == 8);
        REQUIRE(c.layers() == 2);
        REQUIRE(c.forward(seqs) == ya);
    }

    SECTION("inside a larger archive, under a prefix") {
        mpirl::ArchiveWriter w;
        w.write_u64("step", 12);
        a.save(w, "encoder");
        const auto p2 = temp_file("lstm_prefixed.bin");
        w.save(p2, "MPIRLTST", 1);
        Lstm<float> c(6, 8, 2, rng);
        mpirl::ArchiveReader r(p2, "MPIRLTST", 1, 1);
        REQUIRE(r.read_u64("step") == 12);
        c.load(r, "encoder");
        r.expect_end();
        REQUIRE(std::equal(a.parameters().begin(), a.parameters().end(), c.parameters().begin()));
    }
    SECTION("a different architecture is a FormatError naming the field") {
        Lstm<float> wrong_in(5, 8, 2, rng), wrong_h(6, 9, 2, rng), wrong_l(6, 8, 3, rng);
        REQUIRE_THROWS_WITH(mpirl::nn::load_network(path, wrong_in),
                            Catch::Contains("input_dim") && Catch::Contains("is 6"));
        REQUIRE_THROWS_WITH(mpirl::nn::load_network(path, wrong_h), Catch::Contains("hidden"));
        REQUIRE_THROWS_WITH(mpirl::nn::load_network(path, wrong_l), Catch::Contains("layers"));
        REQUIRE_THROWS_AS(mpirl::nn::load_network(path, wrong_l), mpirl::FormatError);
    }
    SECTION("another scalar type is a FormatError and leaves the parameters alone") {
        Rng r2(9);
        Lstm<double> d(6, 8, 2, r2);
        const std::vector<double> before(d.parameters().begin(), d.parameters().end());
        REQUIRE_THROWS_AS(mpirl::nn::load_network(path, d), mpirl::FormatError);
        REQUIRE(std::equal(before.begin(), before.end(), d.parameters().begin()));
    }
    SECTION("another network's file is rejected") {
        mpirl::ArchiveWriter w;
        w.write_u64("net.mlp.layers", 1);
        const auto p3 = temp_file("not_an_lstm.bin");
        w.save(p3, mpirl::nn::kNetworkMagic, mpirl::nn::kNetworkFormatVersion);
        REQUIRE_THROWS_WITH(mpirl::nn::load_network(p3, b), Catch::Contains("net.lstm.input_dim"));
    }
}

TEST_CASE("Lstm: same seed, bit-identical parameters after training", "[nn][lstm][determinism]") {
    const auto train = [](std::uint64_t seed) {
        Rng rng(seed);
        Lstm<float> lstm(3, 12, 2, rng);
        mpirl::nn::Adam<float> adam;
        for (int it = 0; it < 5; ++it) {
            const std::vector<Matrix<float>> seqs = random_batch<float>(3, {20, 7, 13}, rng);
            Matrix<float> d_last(12, 3);
            rng.fill_normal(d_last);
            lstm.zero_grad();
            lstm.forward(seqs);
            lstm.backward(d_last);
            adam.step(lstm.parameters(), lstm.gradients());
        }
        return std::vector<float>(lstm.parameters().begin(), lstm.parameters().end());
    };
    const std::vector<float> a = train(42), b = train(42), c = train(43);
    REQUIRE(a.size() == b.size());
    REQUIRE(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
    REQUIRE(a != c);
}

TEST_CASE("Lstm: bad input raises a clear error", "[nn][lstm][errors]") {
    Rng rng(6);
    REQUIRE_THROWS_AS(Lstm<float>(0, 4, 1, rng), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(Lstm<float>(3, 0, 1, rng), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(Lstm<float>(3, 4, 0, rng), mpirl::InvalidArgument);

    Lstm<float> lstm(3, 4, 2, rng);
    REQUIRE_THROWS_AS(lstm.backward(Matrix<float>::Zero(4, 1)), mpirl::StateError);
    REQUIRE_THROWS_AS(lstm.last_hidden(), mpirl::StateError);
    REQUIRE_THROWS_AS(lstm.input_gradients(), mpirl::StateError);

    REQUIRE_THROWS_WITH(lstm.forward(std::vector<Matrix<float>>{}), Catch::Contains("empty"));
    REQUIRE_THROWS_WITH(lstm.forward(std::vector<Matrix<float>>{Matrix<float>::Zero(3, 4), Matrix<float>(3, 0)}),
                        Catch::Contains("sequence 1") && Catch::Contains("no steps"));
    REQUIRE_THROWS_AS(lstm.forward(std::vector<Matrix<float>>{Matrix<float>(3, 0)}), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(lstm.forward(std::vector<Matrix<float>>{Matrix<float>::Zero(2, 5)}), mpirl::ShapeError);
    Matrix<float> nan = Matrix<float>::Zero(3, 5);
    nan(1, 3) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(lstm.forward(std::vector<Matrix<float>>{nan}), mpirl::NumericError);

    const std::vector<Index> lengths{2, 0};
    REQUIRE_THROWS_AS(lstm.forward_padded(Matrix<float>::Zero(3, 4), lengths), mpirl::InvalidArgument);
    const std::vector<Index> ok{2, 3};
    REQUIRE_THROWS_AS(lstm.forward_padded(Matrix<float>::Zero(3, 5), ok), mpirl::ShapeError);
    REQUIRE_THROWS_AS(lstm.forward_padded(Matrix<float>::Zero(3, 6), std::span<const Index>{}),
                      mpirl::InvalidArgument);

    lstm.forward(std::vector<Matrix<float>>{Matrix<float>::Zero(3, 5), Matrix<float>::Zero(3, 2)});
    REQUIRE_THROWS_AS(lstm.backward(Matrix<float>::Zero(4, 1)), mpirl::ShapeError);
    REQUIRE_THROWS_AS(lstm.backward(Matrix<float>::Zero(3, 2)), mpirl::ShapeError);
    Matrix<float> d_nan = Matrix<float>::Zero(4, 2);
    d_nan(0, 0) = std::numeric_limits<float>::infinity();
    REQUIRE_THROWS_AS(lstm.backward(d_nan), mpirl::NumericError);
    const std::vector<Matrix<float>> one{Matrix<float>::Zero(4, 5)};
    REQUIRE_THROWS_WITH(lstm.backward(Matrix<float>::Zero(4, 2), one), Catch::Contains("one per sequence"));
    const std::vector<Matrix<float>> wrong_len{Matrix<float>::Zero(4, 5), Matrix<float>::Zero(4, 5)};
    REQUIRE_THROWS_WITH(lstm.backward(Matrix<float>::Zero(4, 2), wrong_len), Catch::Contains("d_hidden[1]"));
    REQUIRE_THROWS_AS(lstm.hidden_states(2), mpirl::InvalidArgument);

    // Non-finite parameters are reported, not propagated silently.
    lstm.parameters()[0] = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_AS(lstm.forward(std::vector<Matrix<float>>{Matrix<float>::Ones(3, 5)}), mpirl::NumericError);
}
