// Fuzz target: load_demos on arbitrary bytes (float; a file that loads
// again as double with expected dims). HDF5 needs
// a file, so each input is written to one scratch file in /dev/shm (a tmpfs:
// no disk I/O per run) or, without it, the temporary folder. HDF5 parses the
// file; we do not fuzz HDF5 for its own bugs (docs/reliability.md): start
// from the seed corpus (valid and crafted demo files), so that mutations
// reach our validation. Any mpirl::Error is a correct outcome.
#include <mpirl/data/hdf5.hpp>

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

namespace {

namespace fs = std::filesystem;

const fs::path& scratch_file() {
    static const fs::path path = [] {
        std::error_code ec;
        fs::path dir = fs::is_directory("/dev/shm", ec) && ::access("/dev/shm", W_OK) == 0 ? fs::path("/dev/shm")
                                                                                          : fs::temp_directory_path();
        return dir / ("mpirl_fuzz_demos_" + std::to_string(::getpid()) + ".hdf5");
    }();
    return path;
}

/// Every HDF5 id load_demos opens must be closed when it returns or throws.
void check_no_open_ids() {
    if (H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL) != 0) {
        std::fprintf(stderr, "fuzz_demos: load_demos left HDF5 ids open\n");
        std::abort();
    }
}

void load(const fs::path& path) {
    try {
        (void)mpirl::data::load_demos<float>(path);
    } catch (const mpirl::Error&) {
        check_no_open_ids();
        return;
    }
    check_no_open_ids();
    try {  // a file that loads: again as double, with the dims checked against options
        mpirl::data::DemoLoadOptions o;
        o.expected_obs_dim = 4;
        o.expected_act_dim = 2;
        (void)mpirl::data::load_demos<double>(path, o);
    } catch (const mpirl::Error&) {
    }
    check_no_open_ids();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    // No free lists: HDF5 returns freed memory at once, so the leak checks
    // see its allocations balance.
    H5set_free_list_limits(0, 0, 0, 0, 0, 0);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const fs::path& path = scratch_file();
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();  // the scratch folder is broken: not a finding, but stop
    if (size != 0 && std::fwrite(data, 1, size, f) != size) std::abort();
    if (std::fclose(f) != 0) std::abort();
    load(path);
    std::remove(path.c_str());  // per input: libFuzzer may end the process without running atexit
    return 0;
}
