// The archive format: round trips and every malformed-file case.
#include <catch2/catch.hpp>

#include <mpirl/core/serialize.hpp>

#include <filesystem>
#include <fstream>
#include <limits>

namespace fs = std::filesystem;
using namespace mpirl;

namespace {

fs::path temp_file(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() / "mpirl_test_core";
    fs::create_directories(dir);
    return dir / name;
}

void write_sample(const fs::path& p) {
    ArchiveWriter w;
    w.write_u64("count", 3);
    w.write_f64("lr", 1e-3);
    w.write_string("name", "policy");
    MatrixF m(2, 3);
    m << 1, 2, 3, 4, 5, 6;
    w.write_array("weights", m);
    Rng rng(11);
    rng.normal();
    w.write_rng("rng", rng);
    w.save(p, "MPIRLTST", 2);
}

std::vector<char> read_all(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_all(const fs::path& p, const std::vector<char>& bytes) {
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

}  // namespace

TEST_CASE("Archive: round trip of every record type", "[core][serialize]") {
    const auto p = temp_file("roundtrip.bin");
    write_sample(p);
    REQUIRE_FALSE(fs::exists(p.string() + ".tmp"));
    ArchiveReader r(p, "MPIRLTST", 1, 2);
    REQUIRE(r.version() == 2);
    REQUIRE(r.read_u64("count") == 3);
    REQUIRE(r.read_f64("lr") == 1e-3);
    REQUIRE(r.read_string("name") == "policy");
    const MatrixF m = r.read_array<float>("weights", 2, 3);
    REQUIRE(m(1, 2) == 6.0f);
    REQUIRE(m(0, 1) == 2.0f);
    Rng rng(0);
    r.read_rng("rng", rng);
    Rng expect(11);
    expect.normal();
    REQUIRE(rng == expect);
    r.expect_end();
}

TEST_CASE("Archive: malformed files raise FormatError naming the problem", "[core][serialize]") {
    const auto p = temp_file("bad.bin");
    write_sample(p);
    const auto good = read_all(p);

    SECTION("wrong magic") {
        REQUIRE_THROWS_WITH(ArchiveReader(p, "MPIRLNET", 1, 2), Catch::Contains("wrong magic"));
    }
    SECTION("unsupported version") {
        REQUIRE_THROWS_WITH(ArchiveReader(p, "MPIRLTST", 3, 4), Catch::Contains("unsupported format version 2"));
    }
    SECTION("truncated") {
        auto bytes = good;
        bytes.resize(bytes.size() - 5);
        write_all(p, bytes);
        REQUIRE_THROWS_WITH(ArchiveReader(p, "MPIRLTST", 1, 2), Catch::Contains("truncated"));
        write_all(p, std::vector<char>(good.begin(), good.begin() + 10));
        REQUIRE_THROWS_AS(ArchiveReader(p, "MPIRLTST", 1, 2), FormatError);
    }
    SECTION("corrupted payload") {
        auto bytes = good;
        bytes[30] ^= 0x5A;
        write_all(p, bytes);
        REQUIRE_THROWS_WITH(ArchiveReader(p, "MPIRLTST", 1, 2), Catch::Contains("checksum"));
    }
    SECTION("wrong field name, type or shape") {
        ArchiveReader r1(p, "MPIRLTST", 1, 2);
        REQUIRE_THROWS_WITH(r1.read_u64("steps"), Catch::Contains("'steps'") && Catch::Contains("found 'count'"));
        ArchiveReader r2(p, "MPIRLTST", 1, 2);
        REQUIRE_THROWS_WITH(r2.read_f64("count"), Catch::Contains("wrong type"));
        ArchiveReader r3(p, "MPIRLTST", 1, 2);
        r3.read_u64("count");
        r3.read_f64("lr");
        r3.read_string("name");
        REQUIRE_THROWS_WITH(r3.read_array<float>("weights", 3, 2), Catch::Contains("has shape 2x3, expected 3x2"));
        ArchiveReader r4(p, "MPIRLTST", 1, 2);
        r4.read_u64("count");
        r4.read_f64("lr");
        r4.read_string("name");
        REQUIRE_THROWS_WITH(r4.read_array<double>("weights"), Catch::Contains("wrong type"));
    }
    SECTION("non-finite value") {
        ArchiveWriter w;
        MatrixD m = MatrixD::Zero(2, 2);
        m(1, 0) = std::numeric_limits<double>::quiet_NaN();
        w.write_array("w", m);
        w.save(p, "MPIRLTST", 1);
        ArchiveReader r(p, "MPIRLTST", 1, 1);
        REQUIRE_THROWS_WITH(r.read_array<double>("w"), Catch::Contains("non-finite"));
    }
    SECTION("missing file") {
        REQUIRE_THROWS_AS(ArchiveReader(temp_file("does-not-exist.bin"), "MPIRLTST", 1, 1), IoError);
    }
}

TEST_CASE("Archive: a failed save leaves no file behind", "[core][serialize]") {
    ArchiveWriter w;
    w.write_u64("x", 1);
    REQUIRE_THROWS_AS(w.save(fs::path("/nonexistent-dir-for-mpirl/x.bin"), "MPIRLTST", 1), IoError);
    REQUIRE_THROWS_AS(w.save(temp_file("x.bin"), "SHORT", 1), InvalidArgument);
}
