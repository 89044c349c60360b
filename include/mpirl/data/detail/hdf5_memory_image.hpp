// mpirl/data/detail/hdf5_memory_image.hpp
// MemoryImage: an HDF5 file built in memory by the core driver, whose bytes
// save_demos publishes itself (so HDF5 never writes to disk).
#pragma once

#include <hdf5.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <utility>

#include "mpirl/core/error.hpp"

namespace mpirl::data::detail::h5 {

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

}  // namespace mpirl::data::detail::h5
