// Fuzz target: the agents' load, Ppo<float> ("MPIRLPPO") and Sac<float>
// ("MPIRLSAC") built with a small fixed configuration, from an agent file
// in memory. The input is read as it is and with its size field and
// checksum made to match (see fuzz_common.hpp). Any mpirl::Error is a
// correct outcome; anything else is a finding.
#include "fuzz_common.hpp"

#include <cstdint>
#include <span>

namespace {

void load(std::span<const unsigned char> bytes) {
    using namespace mpirl;
    using Ppo = rl::Ppo<float>;
    using Sac = rl::Sac<float>;
    try {
        ArchiveReader r(bytes, "fuzz-input", Ppo::kFileMagic, 1, Ppo::kFileVersion);
        Rng rng(1);
        Ppo ppo(4, 2, fuzz::ppo_config(), rng);
        ppo.load(r, "ppo");
        r.expect_end();
    } catch (const Error&) {
    }
    try {
        ArchiveReader r(bytes, "fuzz-input", Sac::kFileMagic, 1, Sac::kFileVersion);
        Rng rng(1);
        Sac sac(4, 2, fuzz::sac_config(), rng);
        sac.load(r, "sac");
        r.expect_end();
    } catch (const Error&) {
    }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    load({data, size});
    load(mpirl::fuzz::with_valid_header(data, size));
    return 0;
}
