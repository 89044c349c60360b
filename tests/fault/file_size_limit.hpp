// tests/fault/file_size_limit.hpp
// Write-failure injection without root, hooks or a special file system: a
// child process gets RLIMIT_FSIZE (the largest file it may write) and
// ignores SIGXFSZ, so any write past the limit fails in the kernel with
// EFBIG ("File too large"), exactly where a full disk fails with ENOSPC.
// The library's write path cannot tell the difference, which is the point.
#pragma once

#include <csignal>
#include <cstdio>
#include <exception>
#include <functional>
#include <string>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

namespace mpirl_test {

struct ChildResult {
    int exit_code = -1;  ///< the child's exit status, -1 if it died of a signal
    int signal = 0;      ///< the signal that killed it, else 0
    std::string text;    ///< what `body` returned (or the escaped exception's what())
};

/// Runs `body` in a forked child whose files may not grow past `limit`
/// bytes. The child returns body's text through a pipe and leaves with
/// _exit (no destructors or atexit handlers of the test program run
/// twice); exit code 0 if body returned, 3 if it threw.
inline ChildResult run_with_file_size_limit(rlim_t limit, const std::function<std::string()>& body) {
    int fds[2];
    if (::pipe(fds) != 0) return {-1, 0, "pipe failed"};
    std::fflush(nullptr);  // nothing buffered is written twice
    const pid_t pid = ::fork();
    if (pid < 0) return {-1, 0, "fork failed"};
    if (pid == 0) {
        ::close(fds[0]);
        std::signal(SIGXFSZ, SIG_IGN);
        const rlimit rl{limit, limit};
        int code = 0;
        std::string text;
        if (::setrlimit(RLIMIT_FSIZE, &rl) != 0) {
            text = "setrlimit failed";
            code = 4;
        } else {
            try {
                text = body();
            } catch (const std::exception& e) {
                text = e.what();
                code = 3;
            }
        }
        std::size_t done = 0;
        while (done < text.size()) {
            const ::ssize_t w = ::write(fds[1], text.data() + done, text.size() - done);
            if (w <= 0) break;
            done += static_cast<std::size_t>(w);
        }
        ::_exit(code);
    }
    ::close(fds[1]);
    ChildResult r;
    char buf[512];
    for (::ssize_t n; (n = ::read(fds[0], buf, sizeof buf)) > 0;) r.text.append(buf, static_cast<std::size_t>(n));
    ::close(fds[0]);
    int status = 0;
    ::waitpid(pid, &status, 0);
    if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
    if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
    return r;
}

}  // namespace mpirl_test
