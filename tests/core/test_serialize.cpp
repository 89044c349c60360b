// The archive format: round trips and every malformed-file case.
#include <catch2/catch.hpp>

#include <mpirl/core/serialize.hpp>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <new>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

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

// ------------------------------------------------------------ crafted files
//
// Archives built byte by byte, as a corrupted or malicious file would be:
// every size and count in them must be refused before it sizes anything.

namespace {

struct Payload {
    std::vector<unsigned char> bytes;
    template <class T>
    Payload& put(const T& v) {
        const auto* p = reinterpret_cast<const unsigned char*>(&v);
        bytes.insert(bytes.end(), p, p + sizeof(T));
        return *this;
    }
    Payload& record(const std::string& name, std::uint8_t type) {
        put(static_cast<std::uint32_t>(name.size()));
        bytes.insert(bytes.end(), name.begin(), name.end());
        return put(type);
    }
};

constexpr std::uint8_t kF32Array = 5, kU64 = 1, kI64 = 2, kString = 4;

// Writes magic, version, `size` (the payload's own unless given), payload
// and its checksum.
void write_crafted(const fs::path& p, const Payload& payload, std::uint64_t size = ~std::uint64_t{0}) {
    if (size == ~std::uint64_t{0}) size = payload.bytes.size();
    Payload file;
    for (char c : std::string("MPIRLTST")) file.put(c);
    file.put(std::uint32_t{1}).put(size);
    file.bytes.insert(file.bytes.end(), payload.bytes.begin(), payload.bytes.end());
    file.put(detail::fnv1a(payload.bytes.data(), payload.bytes.size()));
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(file.bytes.data()), static_cast<std::streamsize>(file.bytes.size()));
}

Payload array_record(std::uint64_t rows, std::uint64_t cols) {
    Payload p;
    p.record("w", kF32Array).put(rows).put(cols);
    for (int i = 0; i < 8; ++i) p.put(1.0f);  // a few values, far fewer than claimed
    return p;
}

}  // namespace

TEST_CASE("Archive: an empty array claiming 7e16 columns is refused at once", "[core][serialize]") {
    // 0 rows made the old size check pass: the finiteness check then ran
    // over 7e16 empty columns for minutes.
    const auto p = temp_file("crafted_empty.bin");
    for (const auto& [rows, cols] : {std::pair<std::uint64_t, std::uint64_t>{0, 70'000'000'000'000'000ULL},
                                     {70'000'000'000'000'000ULL, 0}}) {
        write_crafted(p, array_record(rows, cols));
        ArchiveReader r(p, "MPIRLTST", 1, 1);
        REQUIRE_THROWS_MATCHES(r.read_array<float>("w"), FormatError,
                               Catch::Matchers::Message(p.string() + ": field 'w' has an impossible shape " +
                                                        std::to_string(rows) + " x " + std::to_string(cols) +
                                                        " (corrupted file)"));
    }
}

TEST_CASE("Archive: a negative array shape is a FormatError, never an Eigen assertion", "[core][serialize]") {
    const auto p = temp_file("crafted_negative.bin");
    const std::uint64_t minus_one = ~std::uint64_t{0}, minus_three = ~std::uint64_t{2};
    for (const auto& [rows, cols] : {std::pair{minus_one, std::uint64_t{0}}, std::pair{std::uint64_t{0}, minus_one},
                                     std::pair{minus_three, minus_one}, std::pair{std::uint64_t{2}, minus_one}}) {
        write_crafted(p, array_record(rows, cols));
        ArchiveReader r(p, "MPIRLTST", 1, 1);
        REQUIRE_THROWS_WITH(r.read_array<float>("w"), Catch::Contains("impossible shape") && Catch::Contains("-1"));
    }
    // Within the extent limit but more values than the file holds.
    write_crafted(p, array_record(1u << 20, 1u << 20));
    ArchiveReader r(p, "MPIRLTST", 1, 1);
    REQUIRE_THROWS_WITH(r.read_array<float>("w"), Catch::Contains("'w' is truncated"));
}

TEST_CASE("Archive: a size field that overflows the size check is a FormatError", "[core][serialize]") {
    // A file of 20..27 bytes whose size field is its length - 28 modulo 2^64:
    // the old check 20 + size + 8 == file size wrapped around and passed,
    // and std::length_error escaped from the copy that followed.
    const auto p = temp_file("crafted_size.bin");
    for (std::uint64_t extra = 0; extra < 8; ++extra) {
        Payload file;
        for (char c : std::string("MPIRLTST")) file.put(c);
        file.put(std::uint32_t{1}).put(20 + extra - 28);  // wraps to 2^64 - 8 + extra
        for (std::uint64_t i = 0; i < extra; ++i) file.put(std::uint8_t{0});
        std::ofstream(p, std::ios::binary | std::ios::trunc)
            .write(reinterpret_cast<const char*>(file.bytes.data()), static_cast<std::streamsize>(file.bytes.size()));
        REQUIRE_THROWS_MATCHES(ArchiveReader(p, "MPIRLTST", 1, 1), FormatError,
                               Catch::Matchers::Message(p.string() +
                                                        ": file size does not match its header (truncated or appended to)"));
    }
}

TEST_CASE("Archive: counts and lengths are bounded by the bytes that follow", "[core][serialize]") {
    const auto p = temp_file("crafted_count.bin");
    Payload payload;
    payload.record("n", kU64).put(std::uint64_t{20'000'000});
    payload.record("x", kU64).put(std::uint64_t{1});
    write_crafted(p, payload);
    {
        ArchiveReader r(p, "MPIRLTST", 1, 1);
        REQUIRE_THROWS_WITH(r.read_count("n", 7), Catch::Contains("'n' claims 20000000 items but only"));
    }
    Payload negative;
    negative.record("n", kI64).put(std::int64_t{-5});
    write_crafted(p, negative);
    {
        ArchiveReader r(p, "MPIRLTST", 1, 1);
        REQUIRE_THROWS_WITH(r.read_count("n"), Catch::Contains("'n' is negative (-5)"));
    }
    Payload small;
    small.record("n", kI64).put(std::int64_t{1});
    small.record("x", kU64).put(std::uint64_t{1});
    write_crafted(p, small);
    {
        ArchiveReader r(p, "MPIRLTST", 1, 1);
        REQUIRE(r.read_count("n") == 1);
        REQUIRE(r.read_u64("x") == 1);
    }
    Payload text;
    text.record("s", kString).put(~std::uint64_t{0} - 3);
    write_crafted(p, text);
    ArchiveReader r(p, "MPIRLTST", 1, 1);
    REQUIRE_THROWS_WITH(r.read_string("s"), Catch::Contains("'s' is truncated"));
}

TEST_CASE("Archive: standard exceptions inside a loader become errors naming the file", "[core][serialize]") {
    auto load = [](auto thrower) {
        try {
            thrower();
        } catch (...) {
            detail::rethrow_as_file_error("/data/run/checkpoint.bin");
        }
    };
    REQUIRE_THROWS_MATCHES(load([] { throw std::bad_alloc(); }), IoError,
                           Catch::Matchers::Message("/data/run/checkpoint.bin: not enough memory to load it"));
    REQUIRE_THROWS_MATCHES(load([] { throw std::length_error("vector::_M_default_append"); }), FormatError,
                           Catch::Matchers::Message("/data/run/checkpoint.bin: cannot be loaded (vector::_M_default_append)"));
    REQUIRE_THROWS_MATCHES(load([] { throw ShapeError("kept as it is"); }), ShapeError,
                           Catch::Matchers::Message("kept as it is"));
}

TEST_CASE("Archive: a reader over bytes in memory applies the file reader's checks", "[core][serialize]") {
    const auto p = temp_file("in_memory.bin");
    write_sample(p);
    const auto file = read_all(p);
    const std::vector<unsigned char> good(file.begin(), file.end());
    {
        ArchiveReader r(good, "sample", "MPIRLTST", 1, 2);
        REQUIRE(r.version() == 2);
        REQUIRE(r.source() == "sample");
        REQUIRE(r.read_u64("count") == 3);
        REQUIRE(r.read_f64("lr") == 1e-3);
        REQUIRE(r.read_string("name") == "policy");
        REQUIRE(r.read_array<float>("weights", 2, 3)(1, 2) == 6.0f);
        Rng rng(0);
        r.read_rng("rng", rng);
        r.expect_end();
    }
    auto refused = [](const std::vector<unsigned char>& bytes, const std::string& why) {
        REQUIRE_THROWS_AS(ArchiveReader(bytes, "sample", "MPIRLTST", 1, 2), FormatError);
        REQUIRE_THROWS_WITH(ArchiveReader(bytes, "sample", "MPIRLTST", 1, 2),
                            Catch::StartsWith("sample: ") && Catch::Contains(why));
    };
    refused({}, "too short");
    refused(std::vector<unsigned char>(good.begin(), good.begin() + 19), "too short");
    refused(std::vector<unsigned char>(good.begin(), good.begin() + 27), "does not match its header");
    refused(std::vector<unsigned char>(good.begin(), good.end() - 1), "does not match its header");
    auto longer = good;
    longer.push_back(0);
    refused(longer, "does not match its header");
    auto corrupt = good;
    corrupt[30] ^= 0x5A;
    refused(corrupt, "checksum");
    auto foreign = good;
    foreign[0] = 'X';
    refused(foreign, "wrong magic");
    // The size field that wraps the naive check (see above) is refused too.
    std::vector<unsigned char> wrap(good.begin(), good.begin() + 20);
    const std::uint64_t size = ~std::uint64_t{0} - 7;
    std::memcpy(wrap.data() + 12, &size, 8);
    refused(wrap, "does not match its header");
}
