// Fuzz target: run_experiment's command line. The input is split into argv
// words at spaces, tabs, newlines and NULs; then come the runner's flag
// parsing and, for a command line that parses, the up-front checks run_sweep
// and run_analysis make before writing anything (check_before_running).
// Nothing is written or run. CLI11 errors (reported through
// parse_command_line's exit status) and mpirl errors are correct outcomes; a
// crash, abort, hang or any other exception is a finding.
#define MPIRL_RUN_EXPERIMENT_NO_MAIN 1
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wunused-function"  // run_sweep, run_analysis: only main calls them
#include "../../examples/run_experiment.cpp"
#pragma clang diagnostic pop

#include <sys/stat.h>

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace {

/// A word naming a device, FIFO or socket (as a whole, or after '='), which
/// --config would read from forever: such inputs are skipped (reading
/// /dev/zero is not a bug in the runner).
bool names_special_file(const std::string& w) {
    for (const std::string& p : {w, w.substr(w.find('=') + 1)}) {
        struct stat st{};
        if (!p.empty() && ::stat(p.c_str(), &st) == 0 && !S_ISREG(st.st_mode) && !S_ISDIR(st.st_mode)) return true;
    }
    return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    if (size > 4096) return 0;  // a command line, not a file
    std::vector<std::string> words{"run_experiment"};
    std::string word;
    for (std::size_t i = 0; i <= size; ++i) {
        const char c = i < size ? static_cast<char>(data[i]) : ' ';
        if (c == ' ' || c == '\t' || c == '\n' || c == '\0') {
            if (!word.empty()) words.push_back(std::move(word));
            word.clear();
        } else {
            word += c;
        }
    }
    for (const auto& w : words)
        if (names_special_file(w)) return 0;
    std::vector<const char*> argv;
    for (const auto& w : words) argv.push_back(w.c_str());

    std::ostream null(nullptr);  // CLI11's help and error text go nowhere
    CommandLine cl;
    try {
        if (parse_command_line(static_cast<int>(argv.size()), argv.data(), cl, null, null)) return 0;
        check_before_running(cl);
    } catch (const mpirl::Error&) {
    }
    return 0;
}
