// mpirl/core/serialize.hpp
// The versioned binary archive behind every save/load in mpirl (networks,
// optimisers, normalisers, buffers, RNGs, whole algorithms).
//
// File layout (little-endian):
//   magic    8 bytes   identifies the kind of file (e.g. "MPIRLNET")
//   version  u32       format version of that kind
//   size     u64       payload size in bytes
//   payload  size bytes  a sequence of named, typed records
//   checksum u64       FNV-1a of the payload
// Readers reject a wrong magic, an unsupported version, a truncated file, a
// checksum mismatch, a record with an unexpected name, type or shape, and any
// non-finite stored value, each with a FormatError naming the file and field.
// Every size, shape and count read from a file is bounded (ArchiveLimits and
// the bytes the file still holds) before anything is allocated from it.
// Writers build the payload in memory and publish it with write_file_atomic
// (temporary file, fsync, rename), so a failed save never leaves a
// half-written file and its error names the reason.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <new>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl {

namespace detail {

inline std::uint64_t fnv1a(const unsigned char* data, std::size_t n) {
    std::uint64_t h = 0xcbf29ce484222325ULL;
    for (std::size_t i = 0; i < n; ++i) {
        h ^= data[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}

enum class RecordType : std::uint8_t { U64 = 1, I64 = 2, F64 = 3, String = 4, F32Array = 5, F64Array = 6, Bytes = 7 };

template <class S>
constexpr RecordType array_type() {
    static_assert(std::is_same_v<S, float> || std::is_same_v<S, double>,
                  "mpirl archives store float or double arrays");
    return std::is_same_v<S, float> ? RecordType::F32Array : RecordType::F64Array;
}

inline const char* type_name(RecordType t) {
    switch (t) {
        case RecordType::U64: return "u64";
        case RecordType::I64: return "i64";
        case RecordType::F64: return "f64";
        case RecordType::String: return "string";
        case RecordType::F32Array: return "float array";
        case RecordType::F64Array: return "double array";
        case RecordType::Bytes: return "bytes";
    }
    return "unknown";
}

}  // namespace detail

/// Builds an archive in memory; `save` publishes it atomically.
class ArchiveWriter {
public:
    void write_u64(std::string_view name, std::uint64_t v) { header(name, detail::RecordType::U64); raw(&v, 8); }
    void write_i64(std::string_view name, std::int64_t v) { header(name, detail::RecordType::I64); raw(&v, 8); }
    void write_f64(std::string_view name, double v) { header(name, detail::RecordType::F64); raw(&v, 8); }
    void write_bool(std::string_view name, bool v) { write_u64(name, v ? 1 : 0); }
    void write_string(std::string_view name, std::string_view v) {
        header(name, detail::RecordType::String);
        const std::uint64_t n = v.size();
        raw(&n, 8);
        raw(v.data(), v.size());
    }
    void write_bytes(std::string_view name, const void* data, std::size_t n) {
        header(name, detail::RecordType::Bytes);
        const std::uint64_t len = n;
        raw(&len, 8);
        raw(data, n);
    }

    /// A dense matrix or vector of float or double, with its shape.
    template <class Derived>
    void write_array(std::string_view name, const Eigen::DenseBase<Derived>& m) {
        using S = typename Derived::Scalar;
        header(name, detail::array_type<S>());
        const std::uint64_t rows = static_cast<std::uint64_t>(m.rows());
        const std::uint64_t cols = static_cast<std::uint64_t>(m.cols());
        raw(&rows, 8);
        raw(&cols, 8);
        const Matrix<S> plain = m;  // column-major copy
        raw(plain.data(), sizeof(S) * static_cast<std::size_t>(plain.size()));
    }

    /// A flat array given as pointer and length (e.g. a network's parameter span).
    template <class S>
    void write_span(std::string_view name, const S* data, std::size_t n) {
        header(name, detail::array_type<S>());
        const std::uint64_t rows = n, cols = 1;
        raw(&rows, 8);
        raw(&cols, 8);
        raw(data, sizeof(S) * n);
    }

    void write_rng(std::string_view name, const Rng& rng) {
        const std::string base(name);
        const auto& st = rng.state();
        for (int i = 0; i < 4; ++i) write_u64(base + ".s" + std::to_string(i), st.s[static_cast<std::size_t>(i)]);
        write_f64(base + ".cached", st.cached_normal);
        write_bool(base + ".has_cached", st.has_cached_normal);
    }

    const std::vector<unsigned char>& payload() const { return buf_; }

    /// Writes magic, version, payload and checksum to `path` with
    /// write_file_atomic (temporary file, fsync, rename): a failed save
    /// leaves the previous file as it was, and its IoError gives the reason.
    void save(const std::filesystem::path& path, std::string_view magic, std::uint32_t version) const {
        if (magic.size() != 8) throw InvalidArgument("ArchiveWriter::save: magic must be 8 characters");
        const std::uint64_t size = buf_.size();
        const std::uint64_t sum = detail::fnv1a(buf_.data(), buf_.size());
        write_file_atomic(path, {{magic.data(), 8}, {&version, 4}, {&size, 8}, {buf_.data(), buf_.size()}, {&sum, 8}});
    }

private:
    void raw(const void* p, std::size_t n) {
        const auto* c = static_cast<const unsigned char*>(p);
        buf_.insert(buf_.end(), c, c + n);
    }
    void header(std::string_view name, detail::RecordType t) {
        const std::uint32_t len = static_cast<std::uint32_t>(name.size());
        raw(&len, 4);
        raw(name.data(), name.size());
        const auto tb = static_cast<std::uint8_t>(t);
        raw(&tb, 1);
    }

    std::vector<unsigned char> buf_;
};

/// What an ArchiveReader accepts from a file, whatever the file claims.
/// Every size and count read from a file is checked against these and
/// against the bytes the file still holds *before* anything is allocated,
/// so a crafted or corrupted file costs at most its own size in memory.
struct ArchiveLimits {
    /// Largest archive read (the whole payload is held in memory). Far above
    /// any mpirl checkpoint; a larger size field is corruption.
    static constexpr std::uint64_t max_file_bytes = std::uint64_t{1} << 40;  // 1 TiB
    /// Largest array extent (rows or cols) and record count: no mpirl object
    /// has a dimension near 2^31, and the bound keeps every size derived
    /// from one (rows * cols, len + 1, ...) far from overflow.
    static constexpr std::uint64_t max_extent = (std::uint64_t{1} << 31) - 1;
    /// Fewest bytes one record takes (name length u32, a 1-byte name, type
    /// byte, 8-byte value): a count of records can never exceed the bytes
    /// left divided by this.
    static constexpr std::uint64_t min_record_bytes = 4 + 1 + 1 + 8;
};

/// Reads an archive written by ArchiveWriter, checking everything it reads.
class ArchiveReader {
public:
    /// Opens and validates `path`: magic must match, version must lie in
    /// [min_version, max_version], size and checksum must agree.
    ArchiveReader(const std::filesystem::path& path, std::string_view magic, std::uint32_t min_version,
                  std::uint32_t max_version)
        : source_(path.string()) {
        try {
            open(path, magic, min_version, max_version);
        } catch (...) {
            detail::rethrow_as_file_error(source_);
        }
    }

    /// The same checks on a whole archive already in memory (the bytes a
    /// file would hold: header, payload, checksum); `source` names it in
    /// errors. The bytes are copied, so `bytes` need not outlive the reader.
    ArchiveReader(std::span<const unsigned char> bytes, std::string source, std::string_view magic,
                  std::uint32_t min_version, std::uint32_t max_version)
        : source_(std::move(source)) {
        try {
            if (magic.size() != 8) throw InvalidArgument("ArchiveReader: magic must be 8 characters");
            const std::uint64_t size = check_header(bytes.data(), bytes.size(), magic, min_version, max_version);
            buf_.assign(bytes.data() + kHeaderBytes, bytes.data() + kHeaderBytes + size);
            std::uint64_t sum = 0;
            std::memcpy(&sum, bytes.data() + kHeaderBytes + size, 8);
            check_sum(sum);
        } catch (...) {
            detail::rethrow_as_file_error(source_);
        }
    }

    std::uint32_t version() const { return version_; }
    const std::string& source() const { return source_; }
    bool at_end() const { return pos_ == buf_.size(); }

    std::uint64_t read_u64(std::string_view name) { header(name, detail::RecordType::U64); std::uint64_t v; raw(&v, 8, name); return v; }
    std::int64_t read_i64(std::string_view name) { header(name, detail::RecordType::I64); std::int64_t v; raw(&v, 8, name); return v; }
    bool read_bool(std::string_view name) {
        const auto v = read_u64(name);
        if (v > 1) fail(name, "is not a boolean");
        return v == 1;
    }
    /// A finite double.
    double read_f64(std::string_view name) {
        header(name, detail::RecordType::F64);
        double v;
        raw(&v, 8, name);
        if (!std::isfinite(v)) fail(name, "holds a non-finite value");
        return v;
    }
    std::string read_string(std::string_view name) {
        header(name, detail::RecordType::String);
        const std::size_t n = read_length(name);
        std::string s(n, '\0');
        raw(s.data(), n, name);
        return s;
    }
    std::vector<unsigned char> read_bytes(std::string_view name) {
        header(name, detail::RecordType::Bytes);
        const std::size_t n = read_length(name);
        std::vector<unsigned char> v(n);
        raw(v.data(), n, name);
        return v;
    }

    /// A count of items that follow in the file (saved with write_u64 or
    /// write_i64), each made of at least `records_per_item` records. The
    /// count is checked before the caller sizes anything by it: >= 0, at
    /// most ArchiveLimits::max_extent, and no more than the remaining bytes
    /// can hold (ArchiveLimits::min_record_bytes per record).
    std::size_t read_count(std::string_view name, std::size_t records_per_item = 1) {
        const auto t = header_of(name, {detail::RecordType::U64, detail::RecordType::I64});
        std::uint64_t v;
        raw(&v, 8, name);
        if (t == detail::RecordType::I64 && static_cast<std::int64_t>(v) < 0)
            fail(name, "is negative (" + std::to_string(static_cast<std::int64_t>(v)) + ")");
        if (v > ArchiveLimits::max_extent)
            fail(name, "is " + std::to_string(v) + ", above the limit of " + std::to_string(ArchiveLimits::max_extent));
        const std::uint64_t per_item =
            ArchiveLimits::min_record_bytes * std::max<std::uint64_t>(1, records_per_item);  // both small: no overflow
        if (v > remaining() / per_item)
            fail(name, "claims " + std::to_string(v) + " items but only " + std::to_string(remaining()) +
                           " bytes follow (truncated or corrupted file)");
        return static_cast<std::size_t>(v);
    }

    /// Reads an array of any shape into a new matrix (checked finite).
    template <class S>
    Matrix<S> read_array(std::string_view name) {
        header(name, detail::array_type<S>());
        std::uint64_t rows, cols;
        raw(&rows, 8, name);
        raw(&cols, 8, name);
        check_shape(name, rows, cols, sizeof(S));
        Matrix<S> m;
        try {
            m.resize(static_cast<Index>(rows), static_cast<Index>(cols));
        } catch (const std::bad_alloc&) {
            fail(name, "needs " + detail::shape_string(static_cast<Index>(rows), static_cast<Index>(cols)) +
                           " values: not enough memory");
        }
        raw(m.data(), sizeof(S) * static_cast<std::size_t>(rows * cols), name);
        if (m.size() != 0 && !m.allFinite()) fail(name, "holds a non-finite value");
        return m;
    }

    /// Reads an array that must have shape rows x cols (negative = any).
    template <class S>
    Matrix<S> read_array(std::string_view name, Index rows, Index cols) {
        Matrix<S> m = read_array<S>(name);
        if ((rows >= 0 && m.rows() != rows) || (cols >= 0 && m.cols() != cols))
            fail(name, "has shape " + detail::shape_string(m.rows(), m.cols()) + ", expected " +
                           detail::shape_string(rows < 0 ? m.rows() : rows, cols < 0 ? m.cols() : cols));
        return m;
    }

    /// Reads a flat array of exactly n values into `out`.
    template <class S>
    void read_span(std::string_view name, S* out, std::size_t n) {
        const Matrix<S> m = read_array<S>(name);
        if (static_cast<std::size_t>(m.size()) != n || m.cols() != 1)
            fail(name, "has " + std::to_string(m.size()) + " values, expected " + std::to_string(n));
        if (n != 0) std::memcpy(out, m.data(), sizeof(S) * n);
    }

    void read_rng(std::string_view name, Rng& rng) {
        const std::string base(name);
        Rng::State st;
        for (int i = 0; i < 4; ++i) st.s[static_cast<std::size_t>(i)] = read_u64(base + ".s" + std::to_string(i));
        st.cached_normal = read_f64(base + ".cached");
        st.has_cached_normal = read_bool(base + ".has_cached");
        try {
            rng.set_state(st);
        } catch (const InvalidArgument& e) {
            fail(name, e.what());
        }
    }

    /// Throws unless every record has been consumed.
    void expect_end() const {
        if (!at_end()) throw FormatError(source_ + ": unexpected trailing records");
    }

    [[noreturn]] void fail(std::string_view name, const std::string& why) const {
        throw FormatError(source_ + ": field '" + std::string(name) + "' " + why);
    }

private:
    static constexpr std::uint64_t kHeaderBytes = 20, kTrailerBytes = 8;

    void open(const std::filesystem::path& path, std::string_view magic, std::uint32_t min_version,
              std::uint32_t max_version) {
        if (magic.size() != 8) throw InvalidArgument("ArchiveReader: magic must be 8 characters");
        std::ifstream in(path, std::ios::binary);
        if (!in) throw IoError("cannot open '" + source_ + "' for reading" + detail::os_reason(errno));
        // The header first: its size field is checked against the file's
        // real size (and the cap) before the payload buffer is allocated.
        unsigned char head[kHeaderBytes];
        in.read(reinterpret_cast<char*>(head), kHeaderBytes);
        if (in.gcount() != static_cast<std::streamsize>(kHeaderBytes))
            throw FormatError(source_ + ": file too short to be an mpirl archive (truncated?)");
        std::error_code ec;
        const std::uintmax_t file_size = std::filesystem::file_size(path, ec);
        if (ec) throw IoError("cannot read the size of '" + source_ + "': " + ec.message());
        const std::uint64_t size = check_header(head, file_size, magic, min_version, max_version);
        try {
            buf_.resize(static_cast<std::size_t>(size));
        } catch (const std::bad_alloc&) {
            throw IoError(source_ + ": not enough memory to load its " + std::to_string(size) + " bytes");
        }
        std::uint64_t sum = 0;
        in.read(reinterpret_cast<char*>(buf_.data()), static_cast<std::streamsize>(size));
        in.read(reinterpret_cast<char*>(&sum), 8);
        if (!in) throw FormatError(source_ + ": file too short for its header (truncated while reading?)");
        check_sum(sum);
    }

    /// Checks the 20-byte header `head` of an archive of `total` bytes
    /// (magic, version, payload size) and returns the payload size. The size
    /// is checked against the real total (and the cap) before anything is
    /// allocated from it. `head` must hold 20 bytes if total >= 20.
    std::uint64_t check_header(const unsigned char* head, std::uintmax_t total, std::string_view magic,
                               std::uint32_t min_version, std::uint32_t max_version) {
        if (total < kHeaderBytes) throw FormatError(source_ + ": file too short to be an mpirl archive (truncated?)");
        if (std::memcmp(head, magic.data(), 8) != 0)
            throw FormatError(source_ + ": wrong magic (expected '" + std::string(magic) + "'), not this kind of mpirl file");
        std::memcpy(&version_, head + 8, 4);
        if (version_ < min_version || version_ > max_version)
            throw FormatError(source_ + ": unsupported format version " + std::to_string(version_) + " (supported " +
                              std::to_string(min_version) + ".." + std::to_string(max_version) + ")");
        std::uint64_t size = 0;
        std::memcpy(&size, head + 12, 8);
        // Subtract from the real size (at least 20 here) rather than add to
        // the claimed one, which could wrap around.
        if (total < kHeaderBytes + kTrailerBytes || size != total - kHeaderBytes - kTrailerBytes)
            throw FormatError(source_ + ": file size does not match its header (truncated or appended to)");
        if (size > ArchiveLimits::max_file_bytes)
            throw FormatError(source_ + ": payload of " + std::to_string(size) + " bytes is above the limit of " +
                              std::to_string(ArchiveLimits::max_file_bytes));
        return size;
    }

    void check_sum(std::uint64_t sum) const {
        if (sum != detail::fnv1a(buf_.data(), buf_.size()))
            throw FormatError(source_ + ": checksum mismatch (corrupted file)");
    }

    std::size_t remaining() const { return buf_.size() - pos_; }
    void raw(void* out, std::size_t n, std::string_view name) {
        if (n > remaining()) fail(name, "is truncated");
        if (n == 0) return;  // an empty array has no storage to copy into
        std::memcpy(out, buf_.data() + pos_, n);
        pos_ += n;
    }
    /// The u64 length of a string or byte record, checked against the bytes left.
    std::size_t read_length(std::string_view name) {
        std::uint64_t n;
        raw(&n, 8, name);
        if (n > remaining()) fail(name, "is truncated (claims " + std::to_string(n) + " bytes)");
        return static_cast<std::size_t>(n);
    }
    /// rows, cols are extents read from the file: each within
    /// ArchiveLimits::max_extent (so they are valid, non-negative Index
    /// values and rows * cols cannot overflow), and rows * cols values of
    /// `elem` bytes must fit in what is left, checked by division. This
    /// holds for every shape, empty ones included: a 0 x 7e16 record is as
    /// corrupt as a 7e16 x 1 one.
    void check_shape(std::string_view name, std::uint64_t rows, std::uint64_t cols, std::size_t elem) const {
        if (rows > ArchiveLimits::max_extent || cols > ArchiveLimits::max_extent)
            fail(name, "has an impossible shape " + std::to_string(static_cast<std::int64_t>(rows)) + " x " +
                           std::to_string(static_cast<std::int64_t>(cols)) + " (corrupted file)");
        if (rows * cols > remaining() / elem) fail(name, "is truncated");
    }
    void header(std::string_view name, detail::RecordType expected) { header_of(name, {expected}); }
    /// Checks the next record's name and that its type is one of `allowed`.
    detail::RecordType header_of(std::string_view name, std::initializer_list<detail::RecordType> allowed) {
        std::uint32_t len;
        raw(&len, 4, name);
        if (len > remaining()) fail(name, "record header is corrupt");
        const std::string got(reinterpret_cast<const char*>(buf_.data() + pos_), len);
        pos_ += len;
        if (got != name) fail(name, "expected here, found '" + got + "' (file written by a different model?)");
        std::uint8_t t;
        raw(&t, 1, name);
        for (const auto a : allowed)
            if (t == static_cast<std::uint8_t>(a)) return a;
        fail(name, std::string("has the wrong type, expected ") + detail::type_name(*allowed.begin()));
    }

    std::string source_;
    std::vector<unsigned char> buf_;
    std::size_t pos_ = 0;
    std::uint32_t version_ = 0;
};

}  // namespace mpirl
