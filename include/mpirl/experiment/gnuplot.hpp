// mpirl/experiment/gnuplot.hpp
// PNG versions of the runner's plots through gnuplot, when it is on PATH
// (the SVGs of eval/plot.hpp are always written). gnuplot runs without a
// shell, inside the output folder, with file names relative to it, so no
// path is ever parsed as shell or gnuplot syntax. POSIX only.
#pragma once

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

namespace mpirl::experiment {

/// gnuplot on PATH (looked up directly, no shell).
inline bool have_gnuplot() {
    static const bool found = [] {
        const char* path = std::getenv("PATH");
        if (path == nullptr) return false;
        std::stringstream ss(path);
        std::string dir;
        while (std::getline(ss, dir, ':')) {
            const std::filesystem::path p = std::filesystem::path(dir.empty() ? "." : dir) / "gnuplot";
            std::error_code ec;
            if (::access(p.c_str(), X_OK) == 0 && !std::filesystem::is_directory(p, ec)) return true;
        }
        return false;
    }();
    return found;
}

/// Runs `gnuplot <script>` inside `dir` without a shell (fork and execvp with
/// an argument vector), stdin from /dev/null, stdout and stderr to
/// dir/gnuplot.log. The scripts name their files relative to `dir`, so no
/// path is ever parsed as shell or gnuplot syntax, whatever --out holds.
/// Returns the PNGs of `pngs` that gnuplot wrote (stale ones are removed
/// first); reports a failure on stderr.
inline std::vector<std::string> run_gnuplot(const std::filesystem::path& dir, const std::string& script, const std::vector<std::string>& pngs) {
    for (const auto& f : pngs) {
        std::error_code ec;
        std::filesystem::remove(dir / f, ec);
    }
    const std::string d = dir.string();
    const std::string log = (dir / "gnuplot.log").string();
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    const int fork_errno = errno;
    int status = -1;
    if (pid == 0) {
        if (::chdir(d.c_str()) != 0) ::_exit(126);
        const int in = ::open("/dev/null", O_RDONLY);
        const int err = ::open("gnuplot.log", O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (in >= 0) ::dup2(in, 0);
        if (err >= 0) {
            ::dup2(err, 1);
            ::dup2(err, 2);
        }
        char* argv[] = {const_cast<char*>("gnuplot"), const_cast<char*>(script.c_str()), nullptr};
        ::execvp("gnuplot", argv);
        ::_exit(127);
    }
    if (pid > 0)
        while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
        }
    std::vector<std::string> written;
    for (const auto& f : pngs) {
        std::error_code ec;
        if (std::filesystem::is_regular_file(dir / f, ec) && std::filesystem::file_size(dir / f, ec) > 0) written.push_back(f);
    }
    const bool ok = pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0 && written.size() == pngs.size();
    if (!ok) {
        std::string why = pid < 0 ? std::string("cannot start it: ") + std::strerror(fork_errno)
                          : WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                          : WIFSIGNALED(status) ? "killed by signal " + std::to_string(WTERMSIG(status))
                                                : std::string("unknown status");
        if (written.size() != pngs.size() && pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0)
            why = "not every PNG was written";
        std::fprintf(stderr, "gnuplot failed (%s; see %s): %zu of %zu PNGs written (the SVGs are complete)\n",
                     why.c_str(), log.c_str(), written.size(), pngs.size());
    }
    return written;
}

/// ",a.png,b.png" for a "wrote ..." line: only the PNGs that exist.
inline std::string png_list(const std::vector<std::string>& pngs) {
    std::string s;
    for (const auto& p : pngs) s += "," + p;
    return s;
}

}  // namespace mpirl::experiment
