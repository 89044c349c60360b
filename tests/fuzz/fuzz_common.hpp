// Shared by the fuzz targets and the seed-corpus generator: the small fixed
// objects archives are loaded into, and the archive header fix-up.
#pragma once

#include <mpirl/core/serialize.hpp>
#include <mpirl/envs/sanity.hpp>
#include <mpirl/rl/ppo.hpp>
#include <mpirl/rl/sac.hpp>
#include <mpirl/rl/vec_env.hpp>

#include <cstdint>
#include <cstring>
#include <vector>

namespace mpirl::fuzz {

using Env = envs::PointGoal<float>;

inline rl::PpoConfig ppo_config() {
    rl::PpoConfig c;
    c.hidden = {8};
    c.minibatch_size = 8;
    c.normalize_reward = true;
    return c;
}

inline rl::SacConfig sac_config() {
    rl::SacConfig c;
    c.hidden = {8};
    c.batch_size = 4;
    c.buffer_capacity = 32;
    c.learning_starts = 8;
    return c;
}

inline constexpr Index kNumEnvs = 2;

/// A mutated archive almost never keeps a matching size field and checksum,
/// so the targets also try each input with both rewritten: the bytes after
/// the 20-byte header, minus the last 8, become the payload. That lets
/// mutations reach the record parsers behind the checksum.
inline std::vector<unsigned char> with_valid_header(const std::uint8_t* data, std::size_t size) {
    std::vector<unsigned char> b(data, data + size);
    if (b.size() < 28) return b;
    const std::uint64_t payload = b.size() - 28;
    std::memcpy(b.data() + 12, &payload, 8);
    const std::uint64_t sum = mpirl::detail::fnv1a(b.data() + 20, payload);
    std::memcpy(b.data() + 20 + payload, &sum, 8);
    return b;
}

/// The records of the typed-read sample ("MPIRLTST"): every kind of read
/// ArchiveReader offers, in the order make_corpus writes them.
inline void write_sample(ArchiveWriter& w) {
    w.write_u64("u", 7);
    w.write_i64("i", -3);
    w.write_f64("f", 0.25);
    w.write_bool("b", true);
    w.write_string("s", "text");
    const unsigned char bytes[3] = {1, 2, 3};
    w.write_bytes("bytes", bytes, 3);
    MatrixF m(2, 3);
    m << 1, 2, 3, 4, 5, 6;
    w.write_array("af", m);
    w.write_array("ad", MatrixD::Identity(2, 2));
    const float span[4] = {1, 2, 3, 4};
    w.write_span("span", span, 4);
    w.write_u64("n", 2);
    for (int k = 0; k < 2; ++k) w.write_array("item" + std::to_string(k), VectorD::Constant(3, k));
    Rng rng(3);
    rng.normal();
    w.write_rng("rng", rng);
}

inline void read_sample(ArchiveReader& r) {
    (void)r.read_u64("u");
    (void)r.read_i64("i");
    (void)r.read_f64("f");
    (void)r.read_bool("b");
    (void)r.read_string("s");
    (void)r.read_bytes("bytes");
    (void)r.read_array<float>("af", 2, 3);
    (void)r.read_array<double>("ad");
    float span[4];
    r.read_span("span", span, 4);
    const std::size_t n = r.read_count("n");
    for (std::size_t k = 0; k < n; ++k) (void)r.read_array<double>("item" + std::to_string(k), -1, 1);
    Rng rng(0);
    r.read_rng("rng", rng);
    r.expect_end();
}

}  // namespace mpirl::fuzz
