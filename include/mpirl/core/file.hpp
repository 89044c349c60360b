// mpirl/core/file.hpp
// The one way mpirl publishes a whole file (archives, checkpoints, demo
// files, figures, images): write_file_atomic.
//
// Rules (see docs/reliability.md):
//   - the bytes go to `<path>.tmp` in the same folder, never to `path`;
//   - every write is checked (unbuffered, so the failing write reports);
//   - the temporary is fsync'ed and closed (both checked: on some file
//     systems a full disk is only reported there), then renamed over `path`,
//     then the folder is fsync'ed so the rename itself survives a crash;
//   - on any failure the temporary is removed, `path` keeps its previous
//     content, and the IoError names the file, the step that failed and the
//     operating system's reason (strerror), e.g. "No space left on device".
#pragma once

#include <cerrno>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <string>
#include <string_view>

#include <unistd.h>  // fsync; <fcntl.h> is avoided: it would put open() into every includer's namespace

#include "mpirl/core/error.hpp"

namespace mpirl {

namespace detail {

/// ": <strerror(err)>", for IoError messages.
inline std::string os_reason(int err) { return err != 0 ? std::string(": ") + std::strerror(err) : std::string(); }

/// Owns a C stream; closes it (unchecked) unless close() was called, which
/// reports the close's own error.
class File {
public:
    explicit File(std::FILE* f) : f_(f) {}
    File(const File&) = delete;
    File& operator=(const File&) = delete;
    ~File() {
        if (f_) std::fclose(f_);
    }
    std::FILE* get() const { return f_; }
    /// 0 on success, else the errno of the failed close (which flushes). The
    /// stream is released either way: retrying a close is wrong.
    int close() {
        std::FILE* f = f_;
        f_ = nullptr;
        errno = 0;
        return std::fclose(f) == 0 ? 0 : (errno != 0 ? errno : EIO);
    }

private:
    std::FILE* f_ = nullptr;
};

/// Writes all n bytes; 0 or the errno of the failed write.
inline int write_all(std::FILE* f, const unsigned char* p, std::size_t n) {
    errno = 0;
    if (n != 0 && std::fwrite(p, 1, n, f) != n) return errno != 0 ? errno : EIO;
    return 0;
}

/// Flushes the stream and fsyncs its file; 0 or the errno.
inline int sync_file(std::FILE* f) {
    errno = 0;
    if (std::fflush(f) != 0) return errno != 0 ? errno : EIO;
    if (::fsync(fileno(f)) != 0) return errno;
    return 0;
}

/// Syncs the folder holding `path`, so that a rename into it is durable.
/// 0, or the errno; file systems that cannot sync a folder (EINVAL) count
/// as success, there is nothing more to do on them.
inline int sync_parent_folder(const std::filesystem::path& path) {
    std::filesystem::path dir = path.parent_path();
    if (dir.empty()) dir = ".";
    File d(std::fopen(dir.c_str(), "r"));  // a folder opens read-only; it is never read
    if (!d.get()) return errno;
    if (::fsync(fileno(d.get())) != 0 && errno != EINVAL) return errno;
    return d.close();
}

}  // namespace detail

/// One contiguous piece of a file's content.
struct FilePiece {
    const void* data = nullptr;
    std::size_t size = 0;
};

/// Publishes the pieces, in order, as the file `path`, atomically and
/// durably (see the rules at the top of this header). `who` prefixes the
/// messages (e.g. "save_demos"). Throws IoError naming the file, the failed
/// step and the system's reason; `path` is then untouched and no temporary
/// is left.
inline void write_file_atomic(const std::filesystem::path& path, std::initializer_list<FilePiece> pieces,
                              std::string_view who = {}) {
    const std::string prefix = who.empty() ? std::string() : std::string(who) + ": ";
    const std::filesystem::path tmp = path.string() + ".tmp";
    const std::string tmp_name = tmp.string();
    auto fail = [&](const std::string& what, int err) {
        std::error_code ignored;
        std::filesystem::remove(tmp, ignored);
        throw IoError(prefix + what + detail::os_reason(err));
    };
    // A leftover temporary (a killed earlier save) is replaced, not reused:
    // unlinking it first and creating exclusively ("x") also means a symlink
    // planted there is never followed.
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    errno = 0;
    detail::File out(std::fopen(tmp.c_str(), "wbx"));
    if (!out.get()) {
        const int err = errno;
        throw IoError(prefix + "cannot open '" + tmp_name + "' for writing" + detail::os_reason(err));
    }
    // Unbuffered: each piece is one checked write(2), so a failure is
    // reported by the write that hit it, with its errno.
    std::setvbuf(out.get(), nullptr, _IONBF, 0);
    for (const FilePiece& piece : pieces)
        if (const int err = detail::write_all(out.get(), static_cast<const unsigned char*>(piece.data), piece.size))
            fail("failed writing '" + tmp_name + "'", err);
    if (const int err = detail::sync_file(out.get())) fail("failed writing '" + tmp_name + "' (fsync)", err);
    if (const int err = out.close()) fail("failed writing '" + tmp_name + "' (close)", err);
    if (std::rename(tmp.c_str(), path.c_str()) != 0)
        fail("cannot move '" + tmp_name + "' to '" + path.string() + "'", errno);
    // The new content is in place; a failed folder sync means it might not
    // survive a power cut, which the caller should hear about.
    if (const int err = detail::sync_parent_folder(path))
        throw IoError(prefix + "wrote '" + path.string() + "' but cannot sync its folder" + detail::os_reason(err));
}

/// write_file_atomic of `n` bytes at `data`.
inline void write_file_atomic(const std::filesystem::path& path, const void* data, std::size_t n,
                              std::string_view who = {}) {
    write_file_atomic(path, {FilePiece{data, n}}, who);
}

/// write_file_atomic of a text.
inline void write_file_atomic(const std::filesystem::path& path, std::string_view text, std::string_view who = {}) {
    write_file_atomic(path, {FilePiece{text.data(), text.size()}}, who);
}

}  // namespace mpirl
