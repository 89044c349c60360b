// mpirl/experiment/analysis.hpp
// An analysis: one sweep per value of one setting (--vary KEY=V1,V2,...),
// one after the other, then a table and a grouped bar chart of the final
// success per value and method (the paper's Figure 5; Figure 4 over several
// target tasks). Each value's sweep goes to <out>/<key>-<label>.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <exception>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/core/file.hpp"
#include "mpirl/eval/plot.hpp"
#include "mpirl/eval/progress.hpp"
#include "mpirl/experiment/executor.hpp"
#include "mpirl/experiment/family.hpp"
#include "mpirl/experiment/folder_lock.hpp"
#include "mpirl/experiment/gnuplot.hpp"
#include "mpirl/experiment/settings.hpp"
#include "mpirl/experiment/sweep.hpp"

namespace mpirl::experiment {

/// One value of the varied setting: its label and the settings it gives.
struct Variant {
    std::string label;
    Settings s;
};

inline const std::vector<std::string> kVaryKeys = {"target", "target-demos", "pool-count", "pool-tasks", "lambda"};

/// Parses --vary KEY=V1,V2,... (pool-tasks: task lists separated by '/')
/// and --vary-labels; each variant's sweep goes to <out>/<key>-<label>.
inline std::vector<Variant> variants_of(const Settings& base, const std::string& vary, const std::string& labels_text,
                                 bool vary_given, bool labels_given) {
    if (!vary_given) {
        if (labels_given) throw InvalidArgument("--vary-labels needs --vary");
        return {};
    }
    const auto eq = vary.find('=');
    const std::string key = vary.substr(0, eq);
    if (eq == std::string::npos || std::find(kVaryKeys.begin(), kVaryKeys.end(), key) == kVaryKeys.end())
        throw InvalidArgument("--vary: expected KEY=V1,V2,... with KEY one of target, target-demos, "
                                     "pool-count, pool-tasks, lambda; got '" + vary + "'");
    const std::vector<std::string> values =
        split_list(vary.substr(eq + 1), "--vary " + key, key == "pool-tasks" ? '/' : ',');
    const std::vector<std::string> labels =
        labels_given ? split_list(labels_text, "--vary-labels") : std::vector<std::string>{};
    if (!labels.empty() && labels.size() != values.size())
        throw InvalidArgument("--vary-labels: " + std::to_string(labels.size()) + " labels for " +
                                     std::to_string(values.size()) + " values");
    std::vector<Variant> out;
    for (std::size_t i = 0; i < values.size(); ++i) {
        Variant v{labels.empty() ? values[i] : labels[i], base};
        const std::string& x = values[i];
        auto number = [&](double lo, bool integer) {
            std::size_t used = 0;
            double d = 0;
            try {
                d = std::stod(x, &used);
            } catch (const std::exception&) {
                used = 0;
            }
            // a count must also fit the integer it becomes (1e47 demos would overflow the cast)
            constexpr long kMaxCount = 1'000'000'000;
            const std::string low = std::to_string(static_cast<long>(lo));
            if (used != x.size() || !std::isfinite(d) || d < lo ||
                (integer && (d != std::floor(d) || d > static_cast<double>(kMaxCount))))
                throw InvalidArgument("--vary " + key + ": '" + x + "' is not " +
                                             (integer ? "an integer in [" + low + ", " + std::to_string(kMaxCount) + "]"
                                                      : "a number >= " + low));
            return d;
        };
        if (key == "target") v.s.target = x;
        if (key == "target-demos") v.s.target_demos = static_cast<Index>(number(1, true));
        if (key == "pool-count") v.s.pool_count = static_cast<Index>(number(1, true));
        if (key == "lambda") v.s.lambda = number(0, false);
        if (key == "pool-tasks") {
            if (base.no_pool) throw InvalidArgument("--vary pool-tasks and --no-pool exclude each other");
            v.s.pool_tasks = split_list(x, "--vary pool-tasks");
        }
        if (v.label.find_first_of("/\\\\ ") != std::string::npos)
            throw InvalidArgument("--vary-labels: '" + v.label + "' must not contain '/', '\\\\' or spaces");
        for (const auto& other : out)
            if (other.label == v.label)
                throw InvalidArgument(std::string(labels.empty() ? "--vary " + key : "--vary-labels") + ": '" +
                                             v.label + "' is listed twice (each value gets its own folder)");
        v.s.out = (std::filesystem::path(base.out) / (key + "-" + v.label)).string();
        out.push_back(std::move(v));
    }
    return out;
}


/// The sweeps of an analysis (--vary), one after the other, then a table and a
/// grouped bar chart of the final success per value and method (Figure 5).
/// `exec` runs each sweep (default: this process's threads); only its root
/// writes the analysis's outputs.
template <EnvFamily F>
int run_analysis(const Settings& given, const std::string& vary, const std::vector<Variant>& variants,
                 const FreshRuns& fresh = {}, Executor* exec = nullptr) {
    LocalExecutor local;
    Executor& ex = exec ? *exec : local;
    Settings base = given;
    base.env = std::string(F::name);
    for (const auto& v : variants) {  // every value is checked before the first sweep
        describe_tasks<F>(v.s);
        check_configs<F>(v.s);
    }
    const std::filesystem::path out(base.out);
    std::optional<FolderLock> lock;  // each sweep also locks its own folder
    std::exception_ptr failed_to_prepare;
    if (ex.root()) {
        try {
            std::filesystem::create_directories(out);
            lock.emplace(out);
            Json cfg = settings_json(base);
            cfg["vary"] = vary;
            {
                Json labels = Json::array();
                for (const auto& v : variants) labels.push_back(v.label);
                cfg["vary_labels"] = labels;
            }
            const std::filesystem::path cfg_path = out / "config.json";
            if (std::filesystem::exists(cfg_path)) {
                Json old;
                try {
                    std::ifstream in(cfg_path);
                    old = Json::parse(in);
                } catch (const std::exception&) {
                }
                if (!old.is_null() && !same_sweep(old, cfg))
                    throw InvalidArgument("'" + base.out + "' holds an analysis with other settings (" +
                                                 cfg_path.string() + "); use another --out");
            }
            write_file_atomic(cfg_path, cfg.dump(2) + "\n");
        } catch (...) {
            failed_to_prepare = std::current_exception();
        }
    }
    if (!ex.prepared(!failed_to_prepare, out)) {
        if (failed_to_prepare) std::rethrow_exception(failed_to_prepare);
        return 1;  // the root reports why
    }
    const auto t0 = std::chrono::steady_clock::now();
    int status = 0;
    std::vector<std::map<std::string, MethodStats>> results;
    for (const auto& v : variants) {
        if (ex.root()) std::printf("\n== %s: %s ==\n", vary.substr(0, vary.find('=')).c_str(), v.label.c_str());
        std::map<std::string, MethodStats> st;
        status = std::max(status,
                          run_sweep<F>(v.s, &st, std::filesystem::path(v.s.out).filename().string() + "/", fresh, &ex));
        results.push_back(std::move(st));
    }
    if (!ex.root()) return status;
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::string key = vary.substr(0, vary.find('='));

    // MPIRL against the best other method of each row (the paper's headline).
    const bool headline = std::find(base.methods.begin(), base.methods.end(), "mpirl") != base.methods.end() &&
                          std::any_of(base.methods.begin(), base.methods.end(),
                                      [](const std::string& m) { return is_baseline(m); });
    std::ostringstream md;
    md << "| " << key;
    for (const auto& m : base.methods) md << " | " << m;
    if (headline) md << " | MPIRL minus next best";
    md << " |\n|---";
    for (std::size_t k = 0; k < base.methods.size() + (headline ? 1 : 0); ++k) md << "|---:";
    md << "|\n";
    double gap_sum = 0;
    int gap_rows = 0;
    eval::BarChart bars;
    bars.title = base.env + ": final success rate by " + key;
    bars.y_label = "final success rate";
    bars.y_max = 1.0;
    bars.series_names = base.methods;
    std::ostringstream dat;
    for (std::size_t i = 0; i < variants.size(); ++i) {
        md << "| " << variants[i].label;
        eval::BarGroup g;
        g.label = variants[i].label;
        dat << variants[i].label;
        for (const auto& m : base.methods) {
            auto it = results[i].find(m);
            const double mean = it == results[i].end() ? 0.0 : it->second.final_mean;
            const double sd = it == results[i].end() ? 0.0 : it->second.final_std;
            char buf[64];
            if (it == results[i].end())
                std::snprintf(buf, sizeof buf, "n/a");
            else
                std::snprintf(buf, sizeof buf, "%.1f%% +- %.1f%%", 100 * mean, 100 * sd);
            md << " | " << buf;
            g.values.push_back(mean);
            g.errors.push_back(sd);
            dat << ',' << mean << ',' << sd;
        }
        if (headline && results[i].count("mpirl")) {
            std::string best;
            double best_v = -1;
            for (const auto& [m, st] : results[i])
                if (is_baseline(m) && st.final_mean > best_v) {
                    best_v = st.final_mean;
                    best = m;
                }
            if (!best.empty()) {
                const double gap = results[i].at("mpirl").final_mean - best_v;
                char buf[96];
                std::snprintf(buf, sizeof buf, "%+.1f (vs %s)", 100 * gap, best.c_str());
                md << " | " << buf;
                gap_sum += gap;
                ++gap_rows;
            } else {
                md << " | n/a";
            }
        }
        md << " |\n";
        dat << '\n';
        bars.groups.push_back(std::move(g));
    }
    if (gap_rows > 0) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "\nMPIRL minus the next best method, averaged over the %d rows: %+.1f points.\n",
                      gap_rows, 100 * gap_sum / gap_rows);
        md << buf;
    }
    md << "\nSeeds per cell: " << base.seeds << ". Wall time: " << eval::format_duration(wall)
       << " (this invocation).\n";
    write_file_atomic(out / "analysis.md", md.str());
    eval::write_svg(out / "analysis.svg", bars);
    std::vector<std::string> pngs;
    if (have_gnuplot()) {
        write_file_atomic(out / "analysis.dat", dat.str());
        std::ostringstream gp;
        gp << "set terminal pngcairo size 1000,560 noenhanced\nset datafile separator ','\n";
        gp << "set output 'analysis.png'\n";
        gp << "set title '" << bars.title << "'\nset ylabel 'final success rate'\nset xlabel '" << key << "'\n";
        gp << "set yrange [0:1]\nset style data histogram\nset style histogram errorbars gap 1 lw 1\n";
        gp << "set xtics rotate by -25 left\nset bmargin 6\n";
        gp << "set style fill solid 0.7 border -1\nset key outside right\nplot ";
        for (std::size_t k = 0; k < base.methods.size(); ++k)
            gp << (k ? ", " : "") << "'analysis.dat' using " << 2 + 2 * k << ':' << 3 + 2 * k
               << (k == 0 ? ":xtic(1)" : "") << " title '" << base.methods[k] << "'";
        gp << "\n";
        write_file_atomic(out / "analysis.gp", gp.str());
        pngs = run_gnuplot(out, "analysis.gp", {"analysis.png"});
    }
    std::printf("\n%s", md.str().c_str());
    std::printf("wrote %s/{analysis.md,analysis.svg%s} and one sweep folder per value\n", base.out.c_str(),
                png_list(pngs).c_str());
    return status;
}

}  // namespace mpirl::experiment
