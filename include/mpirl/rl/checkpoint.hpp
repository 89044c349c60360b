// mpirl/rl/checkpoint.hpp
// Checkpoint plumbing shared by the agents: saving any Network (its own
// format if it has one, else its flat parameters) and whole training states.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

#include "mpirl/core/network.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"

namespace mpirl::rl {

namespace detail {

/// Saves a network: through its own save(w, prefix) when it has one (mpirl's
/// Mlp records its architecture too), otherwise its flat parameter buffer.
template <class N>
void save_any_network(ArchiveWriter& w, const N& net, std::string_view prefix) {
    if constexpr (requires { net.save(w, prefix); }) {
        net.save(w, prefix);
    } else {
        // Network::parameters() is non-const by concept; saving only reads it.
        auto p = const_cast<N&>(net).parameters();
        w.write_span(std::string(prefix) + ".parameters", p.data(), p.size());
    }
}

/// Loads what save_any_network wrote into a network of the same shape.
template <class N>
void load_any_network(ArchiveReader& r, N& net, std::string_view prefix) {
    if constexpr (requires { net.load(r, prefix); }) {
        net.load(r, prefix);
    } else {
        auto p = net.parameters();
        r.read_span(std::string(prefix) + ".parameters", p.data(), p.size());
    }
}

/// The records of a training state, in the order save_training_state writes them.
template <class Agent, class VecEnvT>
void load_training_records(ArchiveReader& r, Agent& agent, VecEnvT& vec, Rng& rng) {
    agent.load(r, "agent");
    vec.load(r, "vec_env");
    r.read_rng("rng", rng);
    r.expect_end();
}

}  // namespace detail

inline constexpr std::string_view kTrainingStateMagic = "MPIRLRUN";
inline constexpr std::uint32_t kTrainingStateVersion = 1;

/// Writes agent, vectorised environment and Rng into one file (atomically),
/// everything needed to resume a run mid-training bit-identically.
template <class Agent, class VecEnvT>
void save_training_state(const std::filesystem::path& path, const Agent& agent, const VecEnvT& vec, const Rng& rng) {
    ArchiveWriter w;
    agent.save(w, "agent");
    vec.save(w, "vec_env");
    w.write_rng("rng", rng);
    w.save(path, kTrainingStateMagic, kTrainingStateVersion);
}

/// Restores what save_training_state wrote into objects built with the same
/// configuration. FormatError names the file and field on any mismatch.
template <class Agent, class VecEnvT>
void load_training_state(const std::filesystem::path& path, Agent& agent, VecEnvT& vec, Rng& rng) try {
    ArchiveReader r(path, kTrainingStateMagic, 1, kTrainingStateVersion);
    detail::load_training_records(r, agent, vec, rng);
} catch (...) {
    mpirl::detail::rethrow_as_file_error(path.string());
}

/// The same from the bytes of a training-state file already in memory;
/// `source` names them in errors.
template <class Agent, class VecEnvT>
void load_training_state(std::span<const unsigned char> bytes, const std::string& source, Agent& agent, VecEnvT& vec,
                         Rng& rng) try {
    ArchiveReader r(bytes, source, kTrainingStateMagic, 1, kTrainingStateVersion);
    detail::load_training_records(r, agent, vec, rng);
} catch (...) {
    mpirl::detail::rethrow_as_file_error(source);
}

}  // namespace mpirl::rl
