// Network files: round trips (network, network + Adam, Gaussian head) and
// every malformed case: wrong magic, version, architecture, scalar type,
// truncation, corruption, NaN, trailing records, missing file.
#include <catch2/catch.hpp>

#include <mpirl/nn/adam.hpp>
#include <mpirl/nn/gaussian.hpp>
#include <mpirl/nn/mlp.hpp>
#include <mpirl/nn/serialize.hpp>

#include <filesystem>
#include <fstream>
#include <limits>
#include <vector>

namespace fs = std::filesystem;
using namespace mpirl;
using nn::Activation;
using nn::Mlp;

namespace {

fs::path temp_file(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() / "mpirl_test_nn";
    fs::create_directories(dir);
    return dir / name;
}

std::vector<char> read_all(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_all(const fs::path& p, const std::vector<char>& bytes) {
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

Mlp<float> make_net(std::uint64_t seed, Index hidden = 16, Activation act = Activation::Tanh) {
    Rng rng(seed);
    return Mlp<float>(5, {hidden, hidden}, 3, act, Activation::Identity, rng);
}

std::vector<float> params_of(const Mlp<float>& n) { return {n.parameters().begin(), n.parameters().end()}; }

// Writes the records of `net` by hand, with the parameter values replaced.
void write_with_params(const fs::path& p, const Mlp<float>& net, const std::vector<float>& params) {
    ArchiveWriter w;
    w.write_u64("net.mlp.layers", static_cast<std::uint64_t>(net.num_layers()));
    for (std::size_t i = 0; i < net.widths().size(); ++i)
        w.write_u64("net.mlp.width" + std::to_string(i), static_cast<std::uint64_t>(net.widths()[i]));
    for (std::size_t i = 0; i < net.activations().size(); ++i)
        w.write_string("net.mlp.activation" + std::to_string(i), nn::activation_name(net.activations()[i]));
    w.write_span("net.mlp.parameters", params.data(), params.size());
    w.save(p, nn::kNetworkMagic, nn::kNetworkFormatVersion);
}

}  // namespace

TEST_CASE("save_network/load_network: round trip restores parameters bit for bit", "[nn][serialize]") {
    const auto p = temp_file("net.bin");
    const Mlp<float> a = make_net(1);
    nn::save_network(p, a);
    REQUIRE_FALSE(fs::exists(p.string() + ".tmp"));
    Mlp<float> b = make_net(2);
    REQUIRE(params_of(b) != params_of(a));
    nn::load_network(p, b);
    REQUIRE(params_of(b) == params_of(a));
    MatrixF x = MatrixF::Random(5, 7);
    Mlp<float> a2 = a;
    REQUIRE(b.forward(x) == a2.forward(x));

    ArchiveReader r(p, nn::kNetworkMagic, 1, 1);
    const Mlp<float> c = Mlp<float>::restore(r, "net");
    REQUIRE(c.same_architecture(a));
    REQUIRE(params_of(c) == params_of(a));
}

TEST_CASE("save_network with Adam: a checkpoint resumes training identically", "[nn][serialize][adam]") {
    const auto p = temp_file("ckpt.bin");
    Mlp<float> net = make_net(3);
    nn::Adam<float> opt(nn::AdamOptions{.lr = 1e-2});
    Rng rng(4);
    MatrixF x(5, 8), dy(3, 8);
    rng.fill_normal(x);
    rng.fill_normal(dy);
    auto train_step = [&](Mlp<float>& n, nn::Adam<float>& o) {
        n.zero_grad();
        n.forward(x);
        n.accumulate_gradients(dy);
        o.step(n.parameters(), n.gradients());
    };
    train_step(net, opt);
    train_step(net, opt);
    nn::save_network(p, net, opt);

    Mlp<float> net2 = make_net(9);
    nn::Adam<float> opt2;
    nn::load_network(p, net2, opt2);
    REQUIRE(opt2.steps() == 2);
    REQUIRE(opt2.lr() == 1e-2);
    for (int i = 0; i < 3; ++i) {
        train_step(net, opt);
        train_step(net2, opt2);
    }
    REQUIRE(params_of(net2) == params_of(net));
}

TEST_CASE("save_network: a DiagGaussian head round trips", "[nn][serialize][gaussian]") {
    const auto p = temp_file("head.bin");
    nn::DiagGaussian<float> g(3, -0.5);
    g.log_std()(1) = 0.25f;
    nn::save_network(p, g);
    nn::DiagGaussian<float> h(3);
    nn::load_network(p, h);
    REQUIRE(VectorF(h.log_std()) == VectorF(g.log_std()));
    nn::DiagGaussian<float> wrong(4);
    REQUIRE_THROWS_WITH(nn::load_network(p, wrong), Catch::Contains("log_std"));
}

TEST_CASE("load_network rejects every malformed file with a FormatError and leaves the net unchanged",
          "[nn][serialize]") {
    const auto p = temp_file("bad.bin");
    const Mlp<float> good = make_net(5);
    Mlp<float> target = make_net(6);
    const std::vector<float> before = params_of(target);
    auto expect_format_error = [&](const std::string& fragment) {
        REQUIRE_THROWS_AS(nn::load_network(p, target), FormatError);
        REQUIRE_THROWS_WITH(nn::load_network(p, target), Catch::Contains(fragment));
        REQUIRE(params_of(target) == before);
    };

    SECTION("wrong magic") {
        ArchiveWriter w;
        good.save(w, "net");
        w.save(p, "MPIRLOPT", 1);
        expect_format_error("wrong magic");
    }
    SECTION("unsupported version") {
        ArchiveWriter w;
        good.save(w, "net");
        w.save(p, nn::kNetworkMagic, nn::kNetworkFormatVersion + 1);
        expect_format_error("version 2");
    }
    SECTION("different width") {
        nn::save_network(p, make_net(5, 32));
        expect_format_error("net.mlp.width1");
    }
    SECTION("different activation") {
        nn::save_network(p, make_net(5, 16, Activation::Relu));
        expect_format_error("net.mlp.activation0");
    }
    SECTION("different depth") {
        Rng rng(1);
        nn::save_network(p, Mlp<float>(5, {16}, 3, Activation::Tanh, Activation::Identity, rng));
        expect_format_error("net.mlp.layers");
    }
    SECTION("double parameters into a float network") {
        Rng rng(1);
        nn::save_network(p, Mlp<double>(5, {16, 16}, 3, Activation::Tanh, Activation::Identity, rng));
        expect_format_error("float array");
    }
    SECTION("truncated file") {
        nn::save_network(p, good);
        auto bytes = read_all(p);
        bytes.resize(bytes.size() - 100);
        write_all(p, bytes);
        expect_format_error("truncated");
    }
    SECTION("file cut inside the header") {
        nn::save_network(p, good);
        auto bytes = read_all(p);
        bytes.resize(10);
        write_all(p, bytes);
        expect_format_error("too short");
    }
    SECTION("flipped byte (corruption)") {
        nn::save_network(p, good);
        auto bytes = read_all(p);
        bytes[bytes.size() / 2] ^= 0x40;
        write_all(p, bytes);
        expect_format_error("checksum");
    }
    SECTION("records end before the parameters") {
        ArchiveWriter w;
        w.write_u64("net.mlp.layers", 3);
        w.save(p, nn::kNetworkMagic, nn::kNetworkFormatVersion);
        expect_format_error("net.mlp.width0");
    }
    SECTION("NaN parameter") {
        std::vector<float> bad = params_of(good);
        bad[7] = std::numeric_limits<float>::quiet_NaN();
        write_with_params(p, good, bad);
        expect_format_error("non-finite");
    }
    SECTION("infinite parameter") {
        std::vector<float> bad = params_of(good);
        bad.back() = -std::numeric_limits<float>::infinity();
        write_with_params(p, good, bad);
        expect_format_error("non-finite");
    }
    SECTION("too few parameters") {
        std::vector<float> bad = params_of(good);
        bad.pop_back();
        write_with_params(p, good, bad);
        expect_format_error("net.mlp.parameters");
    }
    SECTION("trailing records") {
        ArchiveWriter w;
        good.save(w, "net");
        w.write_u64("extra", 1);
        w.save(p, nn::kNetworkMagic, nn::kNetworkFormatVersion);
        expect_format_error("trailing");
    }
    SECTION("unknown activation name") {
        ArchiveWriter w;
        w.write_u64("net.mlp.layers", 3);
        for (int i = 0; i < 4; ++i) w.write_u64("net.mlp.width" + std::to_string(i), good.widths()[std::size_t(i)]);
        w.write_string("net.mlp.activation0", "swish");
        w.save(p, nn::kNetworkMagic, nn::kNetworkFormatVersion);
        expect_format_error("swish");
    }
}

TEST_CASE("load_network: a missing file is an IoError", "[nn][serialize]") {
    Mlp<float> net = make_net(1);
    REQUIRE_THROWS_AS(nn::load_network(temp_file("does_not_exist.bin"), net), IoError);
}
