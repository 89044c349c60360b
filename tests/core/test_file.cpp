// write_file_atomic and the savers built on it: a write that fails in the
// kernel (a file size limit, as on a full disk) reports the reason, keeps
// the previous file and leaves no temporary behind.
#include <catch2/catch.hpp>

#include <mpirl/core/file.hpp>
#include <mpirl/core/image.hpp>
#include <mpirl/core/serialize.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <unistd.h>

#include "../fault/file_size_limit.hpp"

namespace fs = std::filesystem;
using namespace mpirl;
using mpirl_test::run_with_file_size_limit;

namespace {

fs::path temp_dir() {
    const fs::path dir = fs::temp_directory_path() / ("mpirl_test_core_file_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    return dir;
}

std::string read_text(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace

TEST_CASE("write_file_atomic: writes, replaces, and leaves no temporary", "[core][file]") {
    const fs::path p = temp_dir() / "a.txt";
    write_file_atomic(p, std::string_view("first"));
    REQUIRE(read_text(p) == "first");
    // A stale temporary from a killed save is replaced, not appended to.
    std::ofstream(p.string() + ".tmp") << "stale stale stale";
    write_file_atomic(p, std::string_view("second"));
    REQUIRE(read_text(p) == "second");
    REQUIRE_FALSE(fs::exists(p.string() + ".tmp"));
    fs::remove_all(p.parent_path());
}

TEST_CASE("write_file_atomic: a missing folder is an IoError with the reason", "[core][file]") {
    REQUIRE_THROWS_MATCHES(
        write_file_atomic("/nonexistent-dir-for-mpirl/x.txt", std::string_view("x"), "save"), IoError,
        Catch::Matchers::Message(
            "save: cannot open '/nonexistent-dir-for-mpirl/x.txt.tmp' for writing: No such file or directory"));
}

TEST_CASE("write_file_atomic: a failed write names the reason, keeps the old file, leaves no temporary",
          "[core][file][fault]") {
    const fs::path p = temp_dir() / "checkpoint.bin";
    write_file_atomic(p, std::string_view("previous content"));
    const std::string big(64 * 1024, 'x');
    const auto r = run_with_file_size_limit(16 * 1024, [&] {
        try {
            write_file_atomic(p, big, "save");
        } catch (const IoError& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    });
    REQUIRE(r.exit_code == 0);
    CHECK(r.text == "save: failed writing '" + p.string() + ".tmp': File too large");
    CHECK(read_text(p) == "previous content");
    CHECK_FALSE(fs::exists(p.string() + ".tmp"));
    fs::remove_all(p.parent_path());
}

TEST_CASE("Archive: a checkpoint save that fails on write names the reason and keeps the old checkpoint",
          "[core][serialize][fault]") {
    const fs::path p = temp_dir() / "checkpoint.bin";
    {
        ArchiveWriter w;
        w.write_u64("step", 1);
        w.save(p, "MPIRLTST", 1);
    }
    const std::string before = read_text(p);
    const auto r = run_with_file_size_limit(16 * 1024, [&] {
        ArchiveWriter w;
        w.write_u64("step", 2);
        w.write_array("weights", MatrixF::Ones(64, 256));  // 64 KiB: past the limit
        try {
            w.save(p, "MPIRLTST", 1);
        } catch (const IoError& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    });
    REQUIRE(r.exit_code == 0);
    CHECK(r.text == "failed writing '" + p.string() + ".tmp': File too large");
    CHECK(read_text(p) == before);
    CHECK_FALSE(fs::exists(p.string() + ".tmp"));
    ArchiveReader back(p, "MPIRLTST", 1, 1);
    CHECK(back.read_u64("step") == 1);
    fs::remove_all(p.parent_path());
}

TEST_CASE("write_png: a failed write names the reason", "[core][image][fault]") {
    const fs::path p = temp_dir() / "frame.png";
    Image img(256, 256);
    for (int y = 0; y < 256; ++y)
        for (int x = 0; x < 256; ++x)
            img.set(x, y, Rgb{static_cast<std::uint8_t>(x * 7), static_cast<std::uint8_t>(y * 13),
                              static_cast<std::uint8_t>(x ^ y)});
    const auto r = run_with_file_size_limit(1024, [&] {
        try {
            write_png(p, img);
        } catch (const IoError& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    });
    REQUIRE(r.exit_code == 0);
    CHECK(r.text == "write_png: failed writing '" + p.string() + ".tmp': File too large");
    CHECK_FALSE(fs::exists(p));
    CHECK_FALSE(fs::exists(p.string() + ".tmp"));
    fs::remove_all(p.parent_path());
}
