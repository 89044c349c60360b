// mpirl/data/detail/hdf5_io.hpp
// Attribute and dataset reads and writes on open HDF5 objects: Writer (every
// failure an IoError) and Reader (every failure a FormatError, with what a
// dataset declares checked against DemoFileLimits before any allocation).
#pragma once

#include <hdf5.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/data/detail/hdf5_handles.hpp"
#include "mpirl/data/detail/hdf5_limits.hpp"
#include "mpirl/data/detail/hdf5_types.hpp"

namespace mpirl::data::detail::h5 {

// ---------------------------------------------------------------- writing

/// Writes everything to one file; each failure is an IoError naming `file`
/// and the object being written.
class Writer {
public:
    explicit Writer(std::string file) : file_(std::move(file)) {}

    [[noreturn]] void fail(const std::string& what) const {
        throw IoError(file_ + ": cannot write " + what + last_error());
    }

    Id scalar_space() const {
        Id s(H5Screate(H5S_SCALAR), H5Sclose);
        if (!s) fail("a dataspace");
        return s;
    }

    void attr(hid_t obj, const char* name, hid_t file_type, hid_t mem_type, const void* value,
              const std::string& where) const {
        Id space = scalar_space();
        Id a(H5Acreate2(obj, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
        if (!a || H5Awrite(a.get(), mem_type, value) < 0) fail("attribute '" + where + name + "'");
    }
    void attr_i64(hid_t obj, const char* name, std::int64_t v, const std::string& where = "") const {
        attr(obj, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &v, where);
    }
    void attr_u64(hid_t obj, const char* name, std::uint64_t v, const std::string& where = "") const {
        attr(obj, name, H5T_STD_U64LE, H5T_NATIVE_UINT64, &v, where);
    }
    void attr_bool(hid_t obj, const char* name, bool v, const std::string& where = "") const {
        const Id t = bool_type();
        const std::int8_t b = v ? 1 : 0;
        attr(obj, name, t.get(), t.get(), &b, where);
    }
    // Strings are fixed-length (null-terminated UTF-8): variable-length
    // strings live in HDF5's global heap, which has no checksum, and HDF5
    // 1.10 crashes reading a corrupted one. h5py shows them as bytes.
    Id string_type(std::size_t size) const {
        Id t(H5Tcopy(H5T_C_S1), H5Tclose);
        if (!t || H5Tset_size(t.get(), size) < 0 || H5Tset_cset(t.get(), H5T_CSET_UTF8) < 0 ||
            H5Tset_strpad(t.get(), H5T_STR_NULLTERM) < 0)
            fail("a string type");
        return t;
    }
    void attr_string(hid_t obj, const char* name, const std::string& v, const std::string& where = "") const {
        const Id t = string_type(v.size() + 1);
        attr(obj, name, t.get(), t.get(), v.c_str(), where);
    }
    void attr_strings(hid_t obj, const char* name, const std::vector<std::string>& v) const {
        std::size_t size = 1;
        for (const auto& s : v) size = std::max(size, s.size() + 1);
        std::vector<char> buf(size * v.size(), '\0');
        for (std::size_t i = 0; i < v.size(); ++i) std::memcpy(buf.data() + i * size, v[i].data(), v[i].size());
        const Id t = string_type(size);
        const hsize_t n = v.size();
        Id space(H5Screate_simple(1, &n, nullptr), H5Sclose);
        if (!space) fail(std::string("attribute '") + name + "'");
        Id a(H5Acreate2(obj, name, t.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
        if (!a || H5Awrite(a.get(), t.get(), buf.data()) < 0) fail(std::string("attribute '") + name + "'");
    }

    /// A dataset of `rank` dims from contiguous memory laid out row-major as
    /// the dims say (a column-major obs_dim x n matrix is row-major n x obs_dim).
    void dataset(hid_t group, const char* name, int rank, const hsize_t* dims, hid_t file_type, hid_t mem_type,
                 const void* data, const std::string& where) const {
        Id space(H5Screate_simple(rank, dims, nullptr), H5Sclose);
        if (!space) fail("dataspace of '" + where + name + "'");
        // One chunk per dataset with HDF5's Fletcher-32 checksum filter, so a
        // corrupted array fails to read instead of loading wrong numbers
        // (h5py and every HDF5 reader apply the filter transparently).
        Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
        if (!dcpl || H5Pset_chunk(dcpl.get(), rank, dims) < 0 || H5Pset_fletcher32(dcpl.get()) < 0 ||
            H5Pset_obj_track_times(dcpl.get(), false) < 0)
            fail("creation properties of '" + where + name + "'");
        Id d(H5Dcreate2(group, name, file_type, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT), H5Dclose);
        if (!d || H5Dwrite(d.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
            fail("dataset '" + where + name + "'");
    }

private:
    std::string file_;
};

// ---------------------------------------------------------------- reading

/// Reads from one open file; every failure is a FormatError naming the file
/// and the object.
class Reader {
public:
    /// `file_bytes`: the size of the file on disk, which bounds what any
    /// dataset or attribute in it can really hold (see DemoFileLimits).
    Reader(std::string file, std::uintmax_t file_bytes) : file_(std::move(file)), file_bytes_(file_bytes) {}

    [[noreturn]] void fail(const std::string& where, const std::string& why) const {
        throw FormatError(file_ + ": " + where + ": " + why + last_error());
    }
    const std::string& file() const { return file_; }

    bool has_attr(hid_t obj, const char* name) const { return H5Aexists(obj, name) > 0; }

    Id open_attr(hid_t obj, const char* name, const std::string& where) const {
        Id a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
        if (!a) fail(where + name, "attribute cannot be opened");
        return a;
    }

    /// Number of elements of an attribute's dataspace (scalar = 1).
    hssize_t attr_points(hid_t a, const std::string& where) const {
        Id space(H5Aget_space(a), H5Sclose);
        if (!space) fail(where, "attribute has no dataspace");
        const hssize_t n = H5Sget_simple_extent_npoints(space.get());
        if (n < 0) fail(where, "attribute has an unreadable dataspace");
        // Attributes are stored uncompressed: more values than the file has
        // bytes is a corrupt header, refused before a buffer is sized by it.
        if (static_cast<std::uintmax_t>(n) > file_bytes_)
            fail(where, "attribute claims " + std::to_string(n) + " values, more than the file's " +
                            std::to_string(file_bytes_) + " bytes");
        return n;
    }

    std::int64_t attr_int(hid_t obj, const char* name, const std::string& where) const {
        const std::string w = where + name;
        Id a = open_attr(obj, name, where);
        Id t(H5Aget_type(a.get()), H5Tclose);
        const H5T_class_t cls = t ? H5Tget_class(t.get()) : H5T_NO_CLASS;
        if (cls != H5T_INTEGER) fail(w, "attribute must be an integer");
        if (attr_points(a.get(), w) != 1) fail(w, "attribute must hold one value");
        std::int64_t v = 0;
        if (H5Aread(a.get(), H5T_NATIVE_INT64, &v) < 0) fail(w, "attribute cannot be read");
        return v;
    }

    std::uint64_t attr_uint(hid_t obj, const char* name, const std::string& where) const {
        const std::string w = where + name;
        Id a = open_attr(obj, name, where);
        Id t(H5Aget_type(a.get()), H5Tclose);
        if (!t || H5Tget_class(t.get()) != H5T_INTEGER) fail(w, "attribute must be an integer");
        if (attr_points(a.get(), w) != 1) fail(w, "attribute must hold one value");
        if (H5Tget_sign(t.get()) == H5T_SGN_2) {  // Minari writes seeds as signed integers
            std::int64_t v = 0;
            if (H5Aread(a.get(), H5T_NATIVE_INT64, &v) < 0) fail(w, "attribute cannot be read");
            if (v < 0) fail(w, "attribute must not be negative, got " + std::to_string(v));
            return static_cast<std::uint64_t>(v);
        }
        std::uint64_t v = 0;
        if (H5Aread(a.get(), H5T_NATIVE_UINT64, &v) < 0) fail(w, "attribute cannot be read");
        return v;
    }

    /// A bool stored as h5py does (8-bit enum) or as an integer 0/1.
    bool attr_bool(hid_t obj, const char* name, const std::string& where) const {
        const std::string w = where + name;
        Id a = open_attr(obj, name, where);
        Id t(H5Aget_type(a.get()), H5Tclose);
        if (attr_points(a.get(), w) != 1) fail(w, "attribute must hold one value");
        std::int64_t v = 0;
        const H5T_class_t cls = t ? H5Tget_class(t.get()) : H5T_NO_CLASS;
        if (cls == H5T_ENUM) {
            if (H5Tget_size(t.get()) != 1) fail(w, "bool enum attribute must be 8-bit");
            Id mem(H5Tget_native_type(t.get(), H5T_DIR_ASCEND), H5Tclose);
            std::int8_t b = 0;
            if (!mem || H5Aread(a.get(), mem.get(), &b) < 0) fail(w, "attribute cannot be read");
            v = b;
        } else if (cls == H5T_INTEGER) {
            if (H5Aread(a.get(), H5T_NATIVE_INT64, &v) < 0) fail(w, "attribute cannot be read");
        } else {
            fail(w, "attribute must be a bool");
        }
        if (v != 0 && v != 1) fail(w, "attribute must be 0 or 1, got " + std::to_string(v));
        return v == 1;
    }

    /// The strings of a string attribute (fixed or variable length; scalar
    /// or one-dimensional).
    std::vector<std::string> attr_strings(hid_t obj, const char* name, const std::string& where) const {
        const std::string w = where + name;
        Id a = open_attr(obj, name, where);
        Id t(H5Aget_type(a.get()), H5Tclose);
        if (!t || H5Tget_class(t.get()) != H5T_STRING) fail(w, "attribute must be a string");
        const hssize_t n = attr_points(a.get(), w);
        std::vector<std::string> out;
        if (H5Tis_variable_str(t.get()) > 0) {
            Id mem = vlen_string_type();
            std::vector<char*> ptrs(static_cast<std::size_t>(n), nullptr);
            if (n > 0 && H5Aread(a.get(), mem.get(), ptrs.data()) < 0) fail(w, "attribute cannot be read");
            for (char* p : ptrs) {
                out.emplace_back(p ? p : "");
                if (p) H5free_memory(p);
            }
        } else {
            const std::size_t size = H5Tget_size(t.get());
            if (size == 0) fail(w, "attribute has a zero-size string type");
            if (n > 0 && size > file_bytes_ / static_cast<std::uintmax_t>(n))
                fail(w, "attribute claims more string bytes than the file holds");
            std::vector<char> buf(size * static_cast<std::size_t>(n) + 1, '\0');
            Id mem(H5Tcopy(t.get()), H5Tclose);
            if (n > 0 && (!mem || H5Aread(a.get(), mem.get(), buf.data()) < 0)) fail(w, "attribute cannot be read");
            for (hssize_t i = 0; i < n; ++i) {
                const char* p = buf.data() + static_cast<std::size_t>(i) * size;
                out.emplace_back(p, strnlen(p, size));
            }
        }
        return out;
    }

    std::string attr_string(hid_t obj, const char* name, const std::string& where) const {
        auto v = attr_strings(obj, name, where);
        if (v.size() != 1) fail(where + name, "attribute must hold one string");
        return v.front();
    }

    /// Opens a dataset and returns it with its dims; checks its rank.
    std::pair<Id, std::vector<hsize_t>> open_dataset(hid_t group, const char* name, int rank,
                                                     const std::string& where) const {
        const std::string w = where + name;
        const htri_t exists = H5Lexists(group, name, H5P_DEFAULT);
        if (exists <= 0) fail(w, "missing dataset");
        Id d(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
        if (!d) fail(w, "is not a dataset (dict or tuple spaces are not supported)");
        Id space(H5Dget_space(d.get()), H5Sclose);
        if (!space) fail(w, "has no dataspace");
        const int r = H5Sget_simple_extent_ndims(space.get());
        if (r != rank)
            fail(w, "has rank " + std::to_string(r) + ", expected " + std::to_string(rank) +
                        (rank == 2 ? " (steps x dim)" : " (one value per step)"));
        std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
        if (H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr) < 0) fail(w, "has unreadable dims");
        check_declared_size(d.get(), dims, w);
        return {std::move(d), std::move(dims)};
    }

    /// What a dataset declares is checked before anything is allocated from
    /// it: every extent within DemoFileLimits::max_extent (so sizes derived
    /// from them cannot overflow), the declared bytes no more than the file
    /// could hold even fully compressed, and data actually written (HDF5
    /// reads a dataset that was declared but never written as fill values,
    /// i.e. zeros, without complaint).
    void check_declared_size(hid_t d, const std::vector<hsize_t>& dims, const std::string& w) const {
        hsize_t values = 1;
        for (hsize_t n : dims) {
            if (n > DemoFileLimits::max_extent)
                fail(w, "declares an extent of " + std::to_string(n) + ", above the limit of " +
                            std::to_string(DemoFileLimits::max_extent) + " (corrupted file?)");
            values *= n;  // rank <= 2 and n < 2^31: no overflow
        }
        Id t(H5Dget_type(d), H5Tclose);
        const std::size_t elem = t ? H5Tget_size(t.get()) : 0;
        if (elem == 0 || elem > 16) fail(w, "has an unsupported element type");
        const std::uintmax_t room = file_bytes_ > std::numeric_limits<std::uintmax_t>::max() / DemoFileLimits::max_expansion
                                        ? std::numeric_limits<std::uintmax_t>::max()
                                        : file_bytes_ * DemoFileLimits::max_expansion;
        if (values > room / elem)
            fail(w, "declares " + std::to_string(values) + " values of " + std::to_string(elem) + " bytes, more than a " +
                        std::to_string(file_bytes_) + "-byte file can hold (truncated or corrupted file)");
        if (values == 0) return;
        H5D_space_status_t status{};
        if (H5Dget_space_status(d, &status) < 0) fail(w, "storage status cannot be read");
        if (status == H5D_SPACE_STATUS_NOT_ALLOCATED || H5Dget_storage_size(d) == 0)
            fail(w, "is declared but its data were never written (it would read as zeros)");
        // A chunked dataset may miss some chunks. H5Dget_space_status cannot
        // tell (it compares allocated bytes with the raw size, which a
        // checksum or compression filter changes), so count the chunks.
        Id dcpl(H5Dget_create_plist(d), H5Pclose);
        if (!dcpl) fail(w, "creation properties cannot be read");
        if (H5Pget_layout(dcpl.get()) == H5D_CHUNKED) {
            std::vector<hsize_t> chunk(dims.size(), 0);
            if (H5Pget_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data()) != static_cast<int>(chunk.size()))
                fail(w, "chunk layout cannot be read");
            hsize_t expected = 1;
            for (std::size_t i = 0; i < dims.size(); ++i) {
                if (chunk[i] == 0) fail(w, "has a zero chunk size");
                expected *= (dims[i] + chunk[i] - 1) / chunk[i];  // at most `values` chunks: no overflow
            }
            Id space(H5Dget_space(d), H5Sclose);
            hsize_t written = 0;
            if (!space || H5Dget_num_chunks(d, space.get(), &written) < 0) fail(w, "chunks cannot be counted");
            if (written < expected)
                fail(w, "is only partly written: " + std::to_string(written) + " of " + std::to_string(expected) +
                            " chunks (the missing ones would read as zeros)");
        }
    }

    template <class S>
    void read_floats(hid_t d, S* out, const std::string& w) const {
        Id t(H5Dget_type(d), H5Tclose);
        if (!t || H5Tget_class(t.get()) != H5T_FLOAT) fail(w, "must hold floating-point values");
        if (H5Dread(d, native_float<S>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0)
            fail(w, "cannot be read (truncated or corrupted file?)");
    }

    /// Per-step flags stored as bools (h5py's enum) or integers 0/1.
    std::vector<bool> read_flags(hid_t d, std::size_t n, const std::string& w) const {
        Id t(H5Dget_type(d), H5Tclose);
        const H5T_class_t cls = t ? H5Tget_class(t.get()) : H5T_NO_CLASS;
        std::vector<std::int64_t> v(n, 0);
        if (cls == H5T_ENUM) {
            if (H5Tget_size(t.get()) != 1) fail(w, "bool enum must be 8-bit");
            Id mem(H5Tget_native_type(t.get(), H5T_DIR_ASCEND), H5Tclose);
            std::vector<std::int8_t> b(n, 0);
            if (!mem || (n > 0 && H5Dread(d, mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, b.data()) < 0))
                fail(w, "cannot be read (truncated or corrupted file?)");
            for (std::size_t i = 0; i < n; ++i) v[i] = b[i];
        } else if (cls == H5T_INTEGER) {
            if (n > 0 && H5Dread(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
                fail(w, "cannot be read (truncated or corrupted file?)");
        } else {
            fail(w, "must hold bools (or integers 0/1)");
        }
        std::vector<bool> out(n);
        for (std::size_t i = 0; i < n; ++i) {
            if (v[i] != 0 && v[i] != 1)
                fail(w, "value " + std::to_string(v[i]) + " at step " + std::to_string(i) + " is not a bool");
            out[i] = v[i] == 1;
        }
        return out;
    }

private:
    std::string file_;
    std::uintmax_t file_bytes_ = 0;
};

}  // namespace mpirl::data::detail::h5
