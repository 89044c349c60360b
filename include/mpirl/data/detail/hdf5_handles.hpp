// mpirl/data/detail/hdf5_handles.hpp
// RAII for the HDF5 C API: an owning hid_t (Id), the silencing of HDF5's
// error-stack printing (ErrorSilencer) and the last message on that stack.
#pragma once

#include <hdf5.h>

#include <string>
#include <utility>

namespace mpirl::data::detail::h5 {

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

}  // namespace mpirl::data::detail::h5
