// Fuzz target: ArchiveReader on arbitrary bytes, and load_training_state
// (a PPO agent, a VecEnv of PointGoal and an Rng) behind it. The input is a
// whole archive file; it is read as it is (header checks) and again with its
// size field and checksum made to match (record parsers). Any mpirl::Error
// is a correct outcome; a crash, sanitizer report, leak, hang or any other
// exception is a finding.
#include "fuzz_common.hpp"

#include <mpirl/rl/checkpoint.hpp>

#include <cstdint>
#include <cstdlib>
#include <span>

namespace {

void load(std::span<const unsigned char> bytes) {
    using namespace mpirl;
    try {
        ArchiveReader r(bytes, "fuzz-input", "MPIRLTST", 1, 1);
        fuzz::read_sample(r);
    } catch (const Error&) {
    }
    try {
        // The agent and VecEnv cost more than a header check: build them
        // only for inputs whose header and checksum pass.
        (void)ArchiveReader(bytes, "fuzz-input", rl::kTrainingStateMagic, 1, rl::kTrainingStateVersion);
        Rng rng(1);
        rl::Ppo<float> agent(4, 2, fuzz::ppo_config(), rng);
        rl::VecEnv<fuzz::Env> vec(fuzz::Env{}, fuzz::kNumEnvs);
        rl::load_training_state(bytes, "fuzz-input", agent, vec, rng);
        // What loaded must hold together: users index an episode's
        // observations by its steps.
        for (const auto& ep : vec.take_episodes())
            if (ep.obs.rows() != 4 || ep.obs.cols() != ep.act.cols() + 1 || ep.env_rewards.size() != ep.act.cols())
                std::abort();
    } catch (const Error&) {
    }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    load({data, size});
    load(mpirl::fuzz::with_valid_header(data, size));
    return 0;
}
