// mpirl/data/hdf5.hpp
// Demo files in Minari's HDF5 layout (one group per episode), written
// atomically and validated on load. The only mpirl header that includes <hdf5.h>.
//
// Layout (what h5py shows; see docs/data.md for the differences from Minari).
// Strings are fixed-length UTF-8; arrays are single chunks with Fletcher-32
// checksums; the file format is HDF5 1.10's (checksummed metadata).
//   /                       attributes: dataset_id, total_episodes, total_steps,
//                           minari_version, algorithm_name, env_name,
//                           obs_dim, act_dim, task_names, mpirl_format_version
//   /episode_<i>/           attributes: id, total_steps, seed, task_id, success
//       observations        (T+1, obs_dim) float32|float64
//       actions             (T, act_dim)   float32|float64
//       rewards             (T,)           float32|float64
//       terminations        (T,)           bool (HDF5 enum FALSE=0/TRUE=1, as h5py writes)
//       truncations         (T,)           bool
#pragma once

#include <hdf5.h>

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/core/types.hpp"
#include "mpirl/data/dataset.hpp"
#include "mpirl/data/trajectory.hpp"

namespace mpirl {

/// The dataset-level metadata of a demo file (root attributes).
struct DemoFileMetadata {
    /// Minari's dataset id, `(env_name-)dataset_name(-v<version>)`.
    std::string dataset_id = "mpirl-demos-v0";
    /// The mpirl environment the demos come from (e.g. "maze2d"); replaces
    /// Minari's Gymnasium `env_spec`. Empty: not recorded.
    std::string env_name;
    /// How the demos were produced (Minari's `algorithm_name`).
    std::string algorithm_name = "scripted expert";
    /// Name of each task, indexed by task id; may be empty.
    std::vector<std::string> task_names;
    // Filled in by save_demos from the episodes, and read back by load_demos.
    Index obs_dim = 0;
    Index act_dim = 0;
    Index total_episodes = 0;
    Index total_steps = 0;
    /// Version of the Minari layout this file follows (root-attribute
    /// metadata, as Minari 0.3 wrote it).
    std::string minari_version = "0.3.1";
};

/// Options of save_demos.
struct DemoSaveOptions {
    /// Replace an existing file. When false, an existing file is an IoError.
    bool overwrite = false;
};

/// What load_demos checks beyond the file's own consistency. A negative dim
/// or an empty name means "do not check".
struct DemoLoadOptions {
    Index expected_obs_dim = -1;  ///< usually env.obs_dim()
    Index expected_act_dim = -1;  ///< usually env.act_dim()
    std::string expected_env_name;
};

/// What load_demos accepts from a file before it allocates anything.
struct DemoFileLimits {
    /// Largest extent of a dataset (steps, dims): far above any demo file;
    /// it keeps T + 1 and every byte count derived from extents exact.
    static constexpr std::uint64_t max_extent = (std::uint64_t{1} << 31) - 1;
    /// A dataset's declared bytes may exceed the file's size only through
    /// compression; deflate, the strongest filter HDF5 ships, stays under
    /// 1032:1. A dataset declaring more is corrupt, whatever its filters.
    static constexpr std::uintmax_t max_expansion = 1032;
};

/// A whole demo file: metadata and episodes in file order.
template <class S>
struct DemoFile {
    DemoFileMetadata metadata;
    std::vector<Trajectory<S>> episodes;
};

namespace detail::h5 {

/// Owns one hid_t and closes it with the matching H5*close.
class Id {
public:
    using Closer = herr_t (*)(hid_t);
    Id() = default;
    Id(hid_t id, Closer closer) : id_(id), closer_(closer) {}
    Id(const Id&) = delete;
    Id& operator=(const Id&) = delete;
    Id(Id&& o) noexcept : id_(std::exchange(o.id_, H5I_INVALID_HID)), closer_(o.closer_) {}
    Id& operator=(Id&& o) noexcept {
        if (this != &o) {
            reset();
            id_ = std::exchange(o.id_, H5I_INVALID_HID);
            closer_ = o.closer_;
        }
        return *this;
    }
    ~Id() { reset(); }

    hid_t get() const { return id_; }
    explicit operator bool() const { return id_ >= 0; }
    /// Closes the id (if any) on every path, errors ignored: used on unwind.
    void reset() noexcept { (void)close(); }
    /// Closes now and reports whether the close succeeded (a file's close
    /// flushes, so a failed close means a failed write). The handle is empty
    /// afterwards either way, and a failed close is never retried: in HDF5
    /// 1.10 a file whose H5Fclose failed stays registered on freed state, so
    /// any further call on it (H5Fclose again, H5Idec_ref) crashes, and so
    /// does the library's shutdown at exit. Closes that can fail that way
    /// are kept away from the disk instead: save_demos builds its file in
    /// memory (MemoryImage) and writes the bytes itself.
    bool close() noexcept {
        const hid_t id = std::exchange(id_, H5I_INVALID_HID);
        if (id < 0 || !closer_) return true;
        return closer_(id) >= 0;
    }

private:
    hid_t id_ = H5I_INVALID_HID;
    Closer closer_ = nullptr;
};

/// Turns off HDF5's printing of its error stack for the lifetime of the
/// object and restores the caller's handler after: errors become exceptions.
class ErrorSilencer {
public:
    ErrorSilencer() {
        H5Eget_auto2(H5E_DEFAULT, &func_, &data_);
        H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    }
    ErrorSilencer(const ErrorSilencer&) = delete;
    ErrorSilencer& operator=(const ErrorSilencer&) = delete;
    ~ErrorSilencer() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }

private:
    H5E_auto2_t func_ = nullptr;
    void* data_ = nullptr;
};

/// The most specific message on HDF5's error stack (then cleared).
inline std::string last_error() {
    std::string msg;
    auto walk = [](unsigned n, const H5E_error2_t* e, void* out) -> herr_t {
        if (n == 0 && e && e->desc) *static_cast<std::string*>(out) = e->desc;
        return 0;
    };
    H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, walk, &msg);
    H5Eclear2(H5E_DEFAULT);
    return msg.empty() ? std::string() : " (HDF5: " + msg + ")";
}

template <class S>
hid_t native_float() {
    static_assert(std::is_same_v<S, float> || std::is_same_v<S, double>, "demo files hold float or double data");
    return std::is_same_v<S, float> ? H5T_NATIVE_FLOAT : H5T_NATIVE_DOUBLE;
}
template <class S>
hid_t file_float() {
    return std::is_same_v<S, float> ? H5T_IEEE_F32LE : H5T_IEEE_F64LE;
}

/// h5py's representation of numpy bool: an 8-bit enum FALSE=0, TRUE=1.
inline Id bool_type() {
    Id t(H5Tenum_create(H5T_NATIVE_INT8), H5Tclose);
    if (!t) throw IoError("HDF5: cannot create the bool type" + last_error());
    std::int8_t v = 0;
    H5Tenum_insert(t.get(), "FALSE", &v);
    v = 1;
    H5Tenum_insert(t.get(), "TRUE", &v);
    return t;
}

inline Id vlen_string_type() {
    Id t(H5Tcopy(H5T_C_S1), H5Tclose);
    if (!t || H5Tset_size(t.get(), H5T_VARIABLE) < 0 || H5Tset_cset(t.get(), H5T_CSET_UTF8) < 0)
        throw IoError("HDF5: cannot create the string type" + last_error());
    return t;
}

/// The bytes of one HDF5 file built in memory by the core driver (no
/// backing store), handed over at H5Fclose through the file-image callbacks.
/// With it the HDF5 library never writes to disk, so a full disk can never
/// make one of its closes fail (see Id::close); the finished bytes are
/// published with write_file_atomic, which reports the system's reason.
/// H5Fget_file_image is not used: in HDF5 1.10 it corrupts the checksum of
/// the 1.10-format superblock. Must outlive every id of the file and every
/// property list it was attached to.
class MemoryImage {
public:
    MemoryImage() = default;
    MemoryImage(const MemoryImage&) = delete;
    MemoryImage& operator=(const MemoryImage&) = delete;
    ~MemoryImage() { std::free(mem_); }

    /// Makes files created with `fapl` live in this image. False on failure.
    bool attach(hid_t fapl) {
        H5FD_file_image_callbacks_t cb{};
        cb.image_malloc = &on_malloc;
        cb.image_memcpy = &on_memcpy;
        cb.image_realloc = &on_realloc;
        cb.image_free = &on_free;
        cb.udata_copy = &udata_copy;
        cb.udata_free = &udata_free;
        cb.udata = this;
        // The increment only sets how often the driver asks to grow; on_realloc
        // grows geometrically, so a large file costs few copies.
        return H5Pset_fapl_core(fapl, std::size_t{1} << 20, false) >= 0 && H5Pset_file_image_callbacks(fapl, &cb) >= 0;
    }

    /// The finished file, valid once H5Fclose has succeeded: the image up to
    /// the end-of-file address recorded in the superblock (the driver's
    /// buffer is rounded up to its increment). Throws IoError naming `file`
    /// if the image is not a complete HDF5 file.
    std::pair<const unsigned char*, std::size_t> bytes(const std::string& file) const {
        // Superblock versions 2 and 3 (what the 1.10 format writes):
        // signature (8), version, size of offsets, size of lengths, flags,
        // then base address, extension address, end-of-file address (8 each).
        static constexpr unsigned char signature[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
        std::uint64_t base = 0, eof = 0;
        if (!closed_ || !mem_ || size_ < 48 || std::memcmp(mem_, signature, 8) != 0 || (mem_[8] != 2 && mem_[8] != 3) ||
            mem_[9] != 8)
            throw IoError("save_demos: HDF5 produced no complete file image for '" + file + "'");
        std::memcpy(&base, mem_ + 12, 8);
        std::memcpy(&eof, mem_ + 28, 8);
        if (base != 0 || eof < 48 || eof > size_)
            throw IoError("save_demos: HDF5 produced an inconsistent file image for '" + file + "'");
        return {mem_, static_cast<std::size_t>(eof)};
    }

private:
    static MemoryImage& self(void* u) { return *static_cast<MemoryImage*>(u); }
    // Asked only to load an existing file: before creating, HDF5 first tries
    // to open a file of the same name on disk ("tentative open"). Refusing
    // makes that attempt fail before it reads anything; HDF5 then creates
    // the file as asked.
    static void* on_malloc(std::size_t, H5FD_file_image_op_t, void*) { return nullptr; }
    static void* on_memcpy(void* dst, const void* src, std::size_t n, H5FD_file_image_op_t, void*) {
        return std::memcpy(dst, src, n);
    }
    static void* on_realloc(void* p, std::size_t n, H5FD_file_image_op_t, void* u) {
        MemoryImage& m = self(u);
        if (p != m.mem_ || m.closed_) return nullptr;  // one file per image
        if (n > m.cap_) {
            const std::size_t cap = std::max(n, m.cap_ > std::numeric_limits<std::size_t>::max() / 2 ? n : 2 * m.cap_);
            void* q = std::realloc(m.mem_, cap);
            if (!q) return nullptr;  // HDF5 reports the failed write
            m.mem_ = static_cast<unsigned char*>(q);
            m.cap_ = cap;
        }
        m.size_ = n;  // the driver zero-fills what it adds
        return m.mem_;
    }
    static herr_t on_free(void* p, H5FD_file_image_op_t op, void* u) {
        MemoryImage& m = self(u);
        // At the file's close the buffer is the finished file: keep it.
        if (p == m.mem_ && op == H5FD_FILE_IMAGE_OP_FILE_CLOSE) {
            m.closed_ = true;
            return 0;
        }
        std::free(p);  // every buffer the driver holds came from on_realloc
        if (p == m.mem_) {
            m.mem_ = nullptr;
            m.cap_ = m.size_ = 0;
        }
        return 0;
    }
    // Property-list copies share the one image (it outlives them all).
    static void* udata_copy(void* u) { return u; }
    static herr_t udata_free(void*) { return 0; }

    unsigned char* mem_ = nullptr;
    std::size_t cap_ = 0;
    std::size_t size_ = 0;
    bool closed_ = false;
};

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

template <class S>
void write_episode(const Writer& w, hid_t file, std::size_t index, const Trajectory<S>& tr) {
    const std::string gname = "episode_" + std::to_string(index);
    const std::string where = gname + "/";
    Id gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
    if (!gcpl || H5Pset_obj_track_times(gcpl.get(), false) < 0) w.fail("creation properties of '" + gname + "'");
    Id g(H5Gcreate2(file, gname.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose);
    if (!g) w.fail("group '" + gname + "'");
    const auto T = static_cast<hsize_t>(tr.length());
    w.attr_i64(g.get(), "id", static_cast<std::int64_t>(index), where);
    w.attr_i64(g.get(), "total_steps", static_cast<std::int64_t>(T), where);
    w.attr_u64(g.get(), "seed", tr.seed(), where);
    w.attr_i64(g.get(), "task_id", static_cast<std::int64_t>(tr.task_id()), where);
    w.attr_bool(g.get(), "success", tr.success(), where);

    // Views may carry an outer stride; copy to plain matrices for the writes.
    const Matrix<S> obs = tr.observations();
    const Matrix<S> act = tr.actions();
    const Vector<S> rew = tr.rewards();
    const hsize_t obs_dims[2] = {T + 1, static_cast<hsize_t>(tr.obs_dim())};
    const hsize_t act_dims[2] = {T, static_cast<hsize_t>(tr.act_dim())};
    w.dataset(g.get(), "observations", 2, obs_dims, file_float<S>(), native_float<S>(), obs.data(), where);
    w.dataset(g.get(), "actions", 2, act_dims, file_float<S>(), native_float<S>(), act.data(), where);
    w.dataset(g.get(), "rewards", 1, &T, file_float<S>(), native_float<S>(), rew.data(), where);
    const Id bt = bool_type();
    std::vector<std::int8_t> flags(T);
    for (hsize_t t = 0; t < T; ++t) flags[t] = tr.terminations()[t] ? 1 : 0;
    w.dataset(g.get(), "terminations", 1, &T, bt.get(), bt.get(), flags.data(), where);
    for (hsize_t t = 0; t < T; ++t) flags[t] = tr.truncations()[t] ? 1 : 0;
    w.dataset(g.get(), "truncations", 1, &T, bt.get(), bt.get(), flags.data(), where);
}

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

template <class S>
Trajectory<S> read_episode(const Reader& r, hid_t file, Index index, Index& obs_dim, Index& act_dim) {
    const std::string gname = "episode_" + std::to_string(index);
    const std::string where = gname + "/";
    if (H5Lexists(file, gname.c_str(), H5P_DEFAULT) <= 0) r.fail(gname, "missing episode group");
    Id g(H5Gopen2(file, gname.c_str(), H5P_DEFAULT), H5Gclose);
    if (!g) r.fail(gname, "is not a group");

    for (const char* a : {"id", "total_steps"})
        if (!r.has_attr(g.get(), a)) r.fail(where + a, "missing attribute");
    const std::int64_t id = r.attr_int(g.get(), "id", where);
    if (id != index) r.fail(where + "id", "is " + std::to_string(id) + ", expected " + std::to_string(index));
    const std::int64_t total_steps = r.attr_int(g.get(), "total_steps", where);
    const std::uint64_t seed = r.has_attr(g.get(), "seed") ? r.attr_uint(g.get(), "seed", where) : 0;
    const std::int64_t task_id = r.has_attr(g.get(), "task_id") ? r.attr_int(g.get(), "task_id", where) : 0;
    if (task_id < 0) r.fail(where + "task_id", "must be >= 0, got " + std::to_string(task_id));
    const bool success = r.has_attr(g.get(), "success") && r.attr_bool(g.get(), "success", where);

    auto [act_d, act_dims] = r.open_dataset(g.get(), "actions", 2, where);
    const auto T = static_cast<Index>(act_dims[0]);
    if (T < 1) r.fail(where + "actions", "episode has no steps");
    if (total_steps != T)
        r.fail(where + "total_steps", "is " + std::to_string(total_steps) + " but actions has " + std::to_string(T) +
                                          " rows");
    auto [obs_d, obs_dims] = r.open_dataset(g.get(), "observations", 2, where);
    if (static_cast<Index>(obs_dims[0]) != T + 1)
        r.fail(where + "observations", "has " + std::to_string(obs_dims[0]) + " rows, expected T+1 = " +
                                           std::to_string(T + 1) + " (initial and final observation included)");
    const auto od = static_cast<Index>(obs_dims[1]);
    const auto ad = static_cast<Index>(act_dims[1]);
    if (od < 1) r.fail(where + "observations", "has no columns");
    if (ad < 1) r.fail(where + "actions", "has no columns");
    if (obs_dim >= 0 && od != obs_dim)
        r.fail(where + "observations", "has obs_dim " + std::to_string(od) + ", expected " + std::to_string(obs_dim));
    if (act_dim >= 0 && ad != act_dim)
        r.fail(where + "actions", "has act_dim " + std::to_string(ad) + ", expected " + std::to_string(act_dim));
    obs_dim = od;
    act_dim = ad;

    auto [rew_d, rew_dims] = r.open_dataset(g.get(), "rewards", 1, where);
    auto [term_d, term_dims] = r.open_dataset(g.get(), "terminations", 1, where);
    auto [trunc_d, trunc_dims] = r.open_dataset(g.get(), "truncations", 1, where);
    for (const auto& [name, dims] : {std::pair{"rewards", rew_dims}, std::pair{"terminations", term_dims},
                                     std::pair{"truncations", trunc_dims}})
        if (static_cast<Index>(dims[0]) != T)
            r.fail(where + name, "has " + std::to_string(dims[0]) + " entries, expected " + std::to_string(T) +
                                     " (one per step)");

    // Row-major (n, dim) on disk is column-major dim x n in memory.
    Matrix<S> obs(od, T + 1);
    Matrix<S> act(ad, T);
    Vector<S> rew(T);
    r.read_floats(obs_d.get(), obs.data(), where + "observations");
    r.read_floats(act_d.get(), act.data(), where + "actions");
    r.read_floats(rew_d.get(), rew.data(), where + "rewards");
    if (!obs.allFinite()) r.fail(where + "observations", "contains NaN or inf");
    if (!act.allFinite()) r.fail(where + "actions", "contains NaN or inf");
    if (!rew.allFinite()) r.fail(where + "rewards", "contains NaN or inf");
    auto term = r.read_flags(term_d.get(), static_cast<std::size_t>(T), where + "terminations");
    auto trunc = r.read_flags(trunc_d.get(), static_cast<std::size_t>(T), where + "truncations");
    return Trajectory<S>(std::move(obs), std::move(act), std::move(rew), std::move(term), std::move(trunc), success,
                         static_cast<Index>(task_id), seed);
}

inline bool starts_with(const char* s, const char* prefix) { return std::strncmp(s, prefix, std::strlen(prefix)) == 0; }

}  // namespace detail::h5

/// Writes episodes to `path` in Minari's HDF5 layout. The file is built in
/// memory (about its own size), then published with write_file_atomic
/// (`<path>.tmp`, fsync, rename), so a failed save leaves no partial file
/// and the previous `path` intact, and the process can go on using HDF5.
/// Throws IoError if `path` exists and `options.overwrite` is false or on a
/// write failure (naming the system's reason); ShapeError,
/// NumericError or InvalidArgument (naming the episode) on invalid episodes,
/// before anything is written. Returns the metadata as written (dims and
/// totals filled in).
template <class S>
DemoFileMetadata save_demos(const std::filesystem::path& path, const std::vector<Trajectory<S>>& episodes,
                            DemoFileMetadata meta = {}, const DemoSaveOptions& options = {}) {
    namespace fs = std::filesystem;
    const std::string file = path.string();
    if (episodes.empty()) throw InvalidArgument("save_demos: no episodes to write to '" + file + "'");
    for (std::size_t i = 0; i < episodes.size(); ++i) {
        const std::string where = "save_demos: episode " + std::to_string(i);
        const auto& e = episodes[i];
        e.validate(where);
        if (e.length() < 1) throw InvalidArgument(where + " has no steps");
        if (e.obs_dim() != episodes.front().obs_dim())
            throw ShapeError(where + " has obs_dim " + std::to_string(e.obs_dim()) + ", episode 0 has " +
                             std::to_string(episodes.front().obs_dim()));
        if (e.act_dim() != episodes.front().act_dim())
            throw ShapeError(where + " has act_dim " + std::to_string(e.act_dim()) + ", episode 0 has " +
                             std::to_string(episodes.front().act_dim()));
        if (!meta.task_names.empty() && e.task_id() >= static_cast<Index>(meta.task_names.size()))
            throw InvalidArgument(where + " has task id " + std::to_string(e.task_id()) + " but only " +
                                  std::to_string(meta.task_names.size()) + " task names are given");
    }
    std::error_code ec;
    if (!options.overwrite && fs::exists(path, ec))
        throw IoError("save_demos: '" + file + "' exists; pass overwrite = true to replace it");

    meta.obs_dim = episodes.front().obs_dim();
    meta.act_dim = episodes.front().act_dim();
    meta.total_episodes = static_cast<Index>(episodes.size());
    meta.total_steps = 0;
    for (const auto& e : episodes) meta.total_steps += e.length();

    const detail::h5::ErrorSilencer silence;
    // Built in memory, published by write_file_atomic: see MemoryImage.
    detail::h5::MemoryImage image;
    {
        detail::h5::Writer w(file);
        using detail::h5::Id;
        Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
        // The HDF5 1.10 file format checksums every metadata block and
        // indexes a single-chunk dataset without a B-tree (smaller files);
        // any reader built on HDF5 >= 1.10 (h5py, Minari) opens it.
        if (!fapl || H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0 ||
            H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_V110) < 0 || !image.attach(fapl.get()))
            w.fail("file access properties");
        // No modification times in object headers: the same demos give the
        // same bytes, so files can be compared and hashed.
        Id fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
        if (!fcpl || H5Pset_obj_track_times(fcpl.get(), false) < 0) w.fail("file creation properties");
        // The name only labels the in-memory file; nothing is created on disk.
        Id f(H5Fcreate(file.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose);
        if (!f) w.fail("the file (cannot create it)");
        w.attr_string(f.get(), "dataset_id", meta.dataset_id);
        w.attr_i64(f.get(), "total_episodes", meta.total_episodes);
        w.attr_i64(f.get(), "total_steps", meta.total_steps);
        w.attr_string(f.get(), "minari_version", meta.minari_version);
        w.attr_string(f.get(), "algorithm_name", meta.algorithm_name);
        w.attr_string(f.get(), "env_name", meta.env_name);
        w.attr_i64(f.get(), "obs_dim", meta.obs_dim);
        w.attr_i64(f.get(), "act_dim", meta.act_dim);
        w.attr_i64(f.get(), "mpirl_format_version", 1);
        if (!meta.task_names.empty()) w.attr_strings(f.get(), "task_names", meta.task_names);
        for (std::size_t i = 0; i < episodes.size(); ++i) detail::h5::write_episode(w, f.get(), i, episodes[i]);
        if (!f.close()) w.fail("the file (closing it failed)");
    }
    const auto [data, size] = image.bytes(file);
    write_file_atomic(path, data, size, "save_demos");
    return meta;
}

/// Every demo of a task dataset.
template <class S>
DemoFileMetadata save_demos(const std::filesystem::path& path, const TaskDataset<S>& data, DemoFileMetadata meta = {},
                            const DemoSaveOptions& options = {}) {
    return save_demos(path, data.demos(), std::move(meta), options);
}

/// Every demo of a multi-task dataset, task after task.
template <class S>
DemoFileMetadata save_demos(const std::filesystem::path& path, const MultiTaskDataset<S>& data,
                            DemoFileMetadata meta = {}, const DemoSaveOptions& options = {}) {
    std::vector<Trajectory<S>> all;
    for (Index id : data.task_ids())
        for (const auto& d : data.task(id).demos()) all.push_back(d);
    return save_demos(path, all, std::move(meta), options);
}

/// Reads and validates a demo file. Throws IoError if it cannot be opened,
/// FormatError naming the file, episode and field for anything else: not an
/// HDF5 file, truncated or corrupted, missing Minari root attributes, missing
/// group/dataset/attribute, wrong type, rank or shape, T+1 vs T mismatch,
/// dims that differ between episodes or from `options`, non-finite values,
/// flags other than 0/1, totals that disagree with the episodes. Float
/// arrays stored as float64 are converted to S on read.
template <class S = float>
DemoFile<S> load_demos(const std::filesystem::path& path, const DemoLoadOptions& options = {}) try {
    namespace fs = std::filesystem;
    using detail::h5::Id;
    const std::string file = path.string();
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError("load_demos: '" + file + "' does not exist");
    if (!fs::is_regular_file(path, ec)) throw IoError("load_demos: '" + file + "' is not a regular file");
    const std::uintmax_t file_bytes = fs::file_size(path, ec);
    if (ec) throw IoError("load_demos: cannot read the size of '" + file + "': " + ec.message());
    const detail::h5::ErrorSilencer silence;
    const detail::h5::Reader r(file, file_bytes);
    const htri_t is_h5 = H5Fis_hdf5(file.c_str());
    if (is_h5 == 0) throw FormatError(file + ": not an HDF5 file");
    if (is_h5 < 0) throw IoError(file + ": cannot be read" + detail::h5::last_error());
    Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    if (!fapl || H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0)
        throw IoError(file + ": cannot set up HDF5 file access" + detail::h5::last_error());
    Id f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose);
    if (!f) throw FormatError(file + ": cannot be opened as HDF5 (truncated or corrupted?)" + detail::h5::last_error());

    DemoFile<S> out;
    auto& meta = out.metadata;
    for (const char* a : {"dataset_id", "total_episodes", "total_steps", "minari_version"})
        if (!r.has_attr(f.get(), a))
            r.fail(std::string("root attribute '") + a + "'",
                   "missing: not a demo file in Minari's layout (Minari >= 0.4 keeps metadata in a separate "
                   "metadata.json, which mpirl does not read)");
    meta.dataset_id = r.attr_string(f.get(), "dataset_id", "/");
    meta.minari_version = r.attr_string(f.get(), "minari_version", "/");
    const std::int64_t total_episodes = r.attr_int(f.get(), "total_episodes", "/");
    const std::int64_t total_steps = r.attr_int(f.get(), "total_steps", "/");
    if (total_episodes < 1) r.fail("/total_episodes", "must be >= 1, got " + std::to_string(total_episodes));
    if (static_cast<std::uint64_t>(total_episodes) > DemoFileLimits::max_extent)
        r.fail("/total_episodes", "is " + std::to_string(total_episodes) + ", above the limit of " +
                                      std::to_string(DemoFileLimits::max_extent));
    meta.algorithm_name = r.has_attr(f.get(), "algorithm_name") ? r.attr_string(f.get(), "algorithm_name", "/") : "";
    meta.env_name = r.has_attr(f.get(), "env_name") ? r.attr_string(f.get(), "env_name", "/") : "";
    if (r.has_attr(f.get(), "task_names")) meta.task_names = r.attr_strings(f.get(), "task_names", "/");
    if (!options.expected_env_name.empty() && meta.env_name != options.expected_env_name)
        r.fail("/env_name", "is '" + meta.env_name + "', expected '" + options.expected_env_name + "'");

    // Optional, but when present a dim must be one: a negative value is not
    // "unknown", it is a corrupt or foreign file.
    auto root_dim = [&](const char* name) -> Index {
        if (!r.has_attr(f.get(), name)) return -1;
        const std::int64_t v = r.attr_int(f.get(), name, "/");
        if (v < 1 || static_cast<std::uint64_t>(v) > DemoFileLimits::max_extent)
            r.fail(std::string("/") + name, "must be >= 1, got " + std::to_string(v));
        return static_cast<Index>(v);
    };
    Index obs_dim = root_dim("obs_dim");
    Index act_dim = root_dim("act_dim");
    if (options.expected_obs_dim >= 0 && obs_dim >= 0 && obs_dim != options.expected_obs_dim)
        r.fail("/obs_dim", "is " + std::to_string(obs_dim) + ", but the environment has obs_dim " +
                               std::to_string(options.expected_obs_dim));
    if (options.expected_act_dim >= 0 && act_dim >= 0 && act_dim != options.expected_act_dim)
        r.fail("/act_dim", "is " + std::to_string(act_dim) + ", but the environment has act_dim " +
                               std::to_string(options.expected_act_dim));
    if (obs_dim < 0) obs_dim = options.expected_obs_dim;
    if (act_dim < 0) act_dim = options.expected_act_dim;

    // Count the episode groups so a file with more or fewer than its
    // total_episodes attribute claims is rejected.
    // One pass over the links (looking links up by index sorts them per call).
    std::int64_t groups = 0;
    auto count = [](hid_t, const char* name, const H5L_info_t*, void* n) -> herr_t {
        if (detail::h5::starts_with(name, "episode_")) ++*static_cast<std::int64_t*>(n);
        return 0;
    };
    hsize_t at = 0;
    if (H5Literate(f.get(), H5_INDEX_NAME, H5_ITER_NATIVE, &at, count, &groups) < 0)
        r.fail("/", "root group cannot be listed");
    if (groups != total_episodes)
        r.fail("/total_episodes", "is " + std::to_string(total_episodes) + " but the file has " +
                                      std::to_string(groups) + " episode groups");

    std::int64_t steps = 0;
    out.episodes.reserve(static_cast<std::size_t>(total_episodes));
    for (std::int64_t i = 0; i < total_episodes; ++i) {
        // Dims (from the root attributes, the options or episode 0) are
        // enforced inside, with the episode named.
        auto tr = detail::h5::read_episode<S>(r, f.get(), static_cast<Index>(i), obs_dim, act_dim);
        if (!meta.task_names.empty() && tr.task_id() >= static_cast<Index>(meta.task_names.size()))
            r.fail("episode_" + std::to_string(i) + "/task_id",
                   "is " + std::to_string(tr.task_id()) + " but the file names only " +
                       std::to_string(meta.task_names.size()) + " tasks");
        steps += tr.length();
        out.episodes.push_back(std::move(tr));
    }
    if (steps != total_steps)
        r.fail("/total_steps", "is " + std::to_string(total_steps) + " but the episodes hold " +
                                   std::to_string(steps) + " steps");
    meta.obs_dim = obs_dim;
    meta.act_dim = act_dim;
    meta.total_episodes = static_cast<Index>(total_episodes);
    meta.total_steps = static_cast<Index>(total_steps);
    return out;
} catch (...) {
    detail::rethrow_as_file_error(path.string());
}

/// The root metadata of a demo file (the whole file is validated).
inline DemoFileMetadata read_demo_metadata(const std::filesystem::path& path, const DemoLoadOptions& options = {}) {
    return load_demos<float>(path, options).metadata;
}

/// The demos of one task in a file, in file order. InvalidArgument if the
/// file holds none of that task.
template <class S = float>
TaskDataset<S> load_task_dataset(const std::filesystem::path& path, Index task_id,
                                 const DemoLoadOptions& options = {}) {
    DemoFile<S> f = load_demos<S>(path, options);
    TaskDataset<S> out(task_id);
    std::vector<Index> seen;
    for (auto& e : f.episodes) {
        if (e.task_id() == task_id)
            out.add(std::move(e));
        else if (std::find(seen.begin(), seen.end(), e.task_id()) == seen.end())
            seen.push_back(e.task_id());
    }
    if (out.empty()) {
        std::string tasks;
        for (Index t : seen) tasks += (tasks.empty() ? "" : ", ") + std::to_string(t);
        throw InvalidArgument("load_task_dataset: '" + path.string() + "' holds no demos of task " +
                              std::to_string(task_id) + " (it holds tasks " + tasks + ")");
    }
    return out;
}

/// Every demo of several files, grouped by task. Files must agree on the
/// dims and, where recorded, on the environment name.
template <class S = float>
MultiTaskDataset<S> load_multi_task_dataset(const std::vector<std::filesystem::path>& paths,
                                            const DemoLoadOptions& options = {}) {
    if (paths.empty()) throw InvalidArgument("load_multi_task_dataset: no files given");
    MultiTaskDataset<S> out;
    std::string env_name, env_file;
    for (const auto& p : paths) {
        DemoFile<S> f = load_demos<S>(p, options);
        if (!f.metadata.env_name.empty()) {
            if (!env_name.empty() && env_name != f.metadata.env_name)
                throw FormatError(p.string() + ": demos of environment '" + f.metadata.env_name + "', but '" +
                                  env_file + "' holds '" + env_name + "'");
            env_name = f.metadata.env_name;
            env_file = p.string();
        }
        try {
            for (auto& e : f.episodes) out.add(std::move(e));
        } catch (const ShapeError& e) {
            throw ShapeError(p.string() + ": " + e.what());
        }
    }
    return out;
}

/// Every demo of one file, grouped by task.
template <class S = float>
MultiTaskDataset<S> load_multi_task_dataset(const std::filesystem::path& path, const DemoLoadOptions& options = {}) {
    return load_multi_task_dataset<S>(std::vector<std::filesystem::path>{path}, options);
}

}  // namespace mpirl
