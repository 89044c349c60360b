// tests/fault/demo_save_exit.cpp
// A host program that catches a failed demo save and goes on. ctest runs it
// in its own process and asserts exit status 0: the failure this guards
// against was not the error itself but a crash afterwards, at exit, inside
// HDF5's library shutdown, on a file id that a failed close left registered.
//
// The save fails in the kernel, as on a full disk: RLIMIT_FSIZE (SIGXFSZ
// ignored) makes every write past the limit fail with EFBIG.
#include <mpirl/data/hdf5.hpp>

#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <sys/resource.h>

#include "../data/point_env.hpp"

namespace fs = std::filesystem;

namespace {

std::vector<char> read_bytes(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

int fail(const std::string& why) {
    std::fprintf(stderr, "FAIL: %s\n", why.c_str());
    return 1;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) return fail("usage: mpirl_fault_demo_save <scratch folder>");
    const fs::path dir = argv[1];
    fs::create_directories(dir);
    const fs::path path = dir / "demos.hdf5";
    fs::remove(path);

    using mpirl_test::make_trajectory;
    const std::vector<mpirl::data::Trajectory<float>> few{make_trajectory<float>(6, 1, 11), make_trajectory<float>(9, 0, 12)};
    std::vector<mpirl::data::Trajectory<float>> many;
    for (int k = 0; k < 40; ++k) many.push_back(make_trajectory<float>(50, k % 2, static_cast<std::uint64_t>(k)));
    mpirl::data::DemoSaveOptions overwrite;
    overwrite.overwrite = true;

    mpirl::data::save_demos(path, few);
    const std::vector<char> before = read_bytes(path);

    // From here on no file may grow past the good file's size.
    std::signal(SIGXFSZ, SIG_IGN);
    const rlimit limit{before.size(), before.size()};
    if (setrlimit(RLIMIT_FSIZE, &limit) != 0) return fail("setrlimit");

    for (int attempt = 0; attempt < 2; ++attempt) {
        try {
            mpirl::data::save_demos(path, many, {}, overwrite);
            return fail("a save past the file size limit succeeded");
        } catch (const mpirl::IoError& e) {
            const std::string msg = e.what();
            std::printf("caught: %s\n", msg.c_str());
            if (msg.find(std::strerror(EFBIG)) == std::string::npos) return fail("the reason is missing: " + msg);
        }
    }
    if (read_bytes(path) != before) return fail("the previous file was changed");
    if (fs::exists(path.string() + ".tmp")) return fail("a temporary file was left behind");

    // HDF5 is still usable: the old file loads, and a save that fits works.
    if (mpirl::data::load_demos<float>(path).episodes.size() != few.size()) return fail("the previous file does not load");
    mpirl::data::save_demos(path, few, {}, overwrite);
    if (read_bytes(path) != before) return fail("a save after the failure wrote different bytes");

    fs::remove_all(dir);
    std::printf("ok: the failed saves were reported and the process goes on\n");
    return 0;  // the test is that this exit, through HDF5's shutdown, is clean
}
