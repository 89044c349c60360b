// mpirl/experiment/folder_lock.hpp
// One runner per output folder: an exclusive flock(LOCK_EX | LOCK_NB) on
// <dir>/.lock, which holds the owner's PID. Released when the object dies,
// or by the kernel when the process does (kill -9 leaves no stale lock).
// POSIX only.
#pragma once

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>

#include "mpirl/core/error.hpp"

namespace mpirl::experiment {

/// An exclusive lock on an output folder: flock(LOCK_EX | LOCK_NB) on
/// <dir>/.lock, which holds the owner's PID. Taken before the folder's
/// settings are checked, so two runners never share a folder; released when
/// the object dies, or by the kernel when the process does (kill -9 leaves
/// no stale lock).
class FolderLock {
public:
    explicit FolderLock(const std::filesystem::path& dir) {
        const std::filesystem::path p = dir / ".lock";
        fd_ = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
        if (fd_ < 0) throw IoError("cannot open the lock file '" + p.string() + "': " + std::strerror(errno));
        if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
            const int err = errno;
            std::string holder;
            for (int attempt = 0; attempt < 20 && holder.empty(); ++attempt) {  // the holder writes its PID just after locking
                char buf[32] = {};
                const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
                for (ssize_t k = 0; k < n; ++k)
                    if (buf[k] >= '0' && buf[k] <= '9') holder += buf[k];
                if (holder.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(25));
            }
            ::close(fd_);
            fd_ = -1;
            if (err != EWOULDBLOCK)
                throw IoError("cannot lock '" + p.string() + "': " + std::strerror(err));
            throw StateError("'" + dir.string() + "' is in use by another runner (pid " +
                                    (holder.empty() ? std::string("unknown") : holder) + ", lock file " + p.string() +
                                    "); wait for it to finish, or use another --out");
        }
        const std::string pid = std::to_string(::getpid()) + "\n";
        if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size()))
            std::fprintf(stderr, "cannot write the PID into '%s' (the lock is held anyway)\n", p.c_str());
    }
    FolderLock(const FolderLock&) = delete;
    FolderLock& operator=(const FolderLock&) = delete;
    ~FolderLock() {
        if (fd_ < 0) return;
        if (::ftruncate(fd_, 0) != 0) {
        }
        ::close(fd_);
    }

private:
    int fd_ = -1;
};

}  // namespace mpirl::experiment
