// optional: box2d (the tabletop family)
// The experiment runner's command line: a sweep of methods x seeds on one
// environment family and target task, run in parallel (one run per core,
// each single-threaded, so results equal running them one by one), with a
// progress display for the whole sweep, resumable from per-run checkpoints
// (a killed sweep restarted with the same command continues and loses no
// finished run). The work is the library's (mpirl/experiment/): this file
// maps its settings table to flags.
//
// Per run (<out>/<method>/seed<k>/): curve.csv (env steps, success rate,
// return, wall time), diagnostics.csv (every per-iteration diagnostic:
// reward terms, discriminator accuracy, PPO's KL, phase times), summary.json,
// config.json. Per sweep (<out>/): summary.md (mean +- std of the final
// success per method), curves.svg (success curves with std bands, as the
// paper's Figure 4), final.svg (bar chart), and .png versions when gnuplot
// is installed.
//
//   run_experiment --env maze2d --methods mpirl,bc,gail,dvd,sqil,goalpro --seeds 4
//                  --steps 500000 --out results/fig4_maze2d
//   run_experiment --env tabletop --target door-open --methods mpirl,bc --out results/fig4_door_open
//   run_experiment --config sweep.ini       (CLI11 config file with the same keys)
//
// Environments: maze2d (LARGE by default; tasks 0-3 are the goal balls),
// block-stacking (tasks by index or name, e.g. purple_on_blue), in builds
// with Box2D tabletop (tasks by index or name, e.g. button-press-wall), and
// the pool-free sanity families point-goal, key-door and reacher
// (docs/environments/sanity.md).
//
// Built with MPIRL_WITH_MPI, `mpirun -np N run_experiment <the same flags>`
// spreads the runs over N ranks that share the --out folder (docs/cluster.md).
#include <mpirl/experiment/experiment.hpp>
#if MPIRL_WITH_MPI
#include <mpirl/experiment/mpi.hpp>
#endif
#if MPIRL_EXAMPLE_HAS_BOX2D
#include <mpirl/experiment/families/tabletop.hpp>
#endif

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <set>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

namespace ex = mpirl::experiment;

#if MPIRL_EXAMPLE_HAS_BOX2D
using Families = ex::FamilyList<ex::Maze2DFamily, ex::BlockStackingFamily, ex::TabletopFamily, ex::PointGoalFamily,
                                ex::KeyDoorFamily, ex::ReacherFamily>;
#else
using Families = ex::FamilyList<ex::Maze2DFamily, ex::BlockStackingFamily, ex::PointGoalFamily, ex::KeyDoorFamily,
                                ex::ReacherFamily>;
#endif

namespace {

/// A CLI11 validator with a plain message ("--steps: must be a number > 0, got '-5'"): the text must parse
/// whole as a finite number that `ok` accepts; `what` completes "must be a number ...".
template <class Ok>
CLI::Validator number_where(Ok ok, const std::string& what, const std::string& description) {
    return CLI::Validator(
        [ok, what](std::string& in) -> std::string {
            try {
                std::size_t used = 0;
                const double v = std::stod(in, &used);
                if (used == in.size() && std::isfinite(v) && ok(v)) return {};
            } catch (const std::exception&) {
            }
            return "must be a number " + what + ", got '" + in + "'";
        },
        description);
}

CLI::Validator number_at_least(double lo, bool strict) {
    char what[64];
    std::snprintf(what, sizeof what, "%s %g", strict ? ">" : ">=", lo);
    return number_where([lo, strict](double v) { return strict ? v > lo : v >= lo; }, what,
                        strict ? "> " + std::to_string(static_cast<long>(lo))
                               : ">= " + std::to_string(static_cast<long>(lo)));
}

/// A number in [lo, hi): CLI11's Range includes its upper end.
CLI::Validator number_below(double lo, double hi) {
    char what[96];
    std::snprintf(what, sizeof what, "in [%g, %g)", lo, hi);
    return number_where([lo, hi](double v) { return v >= lo && v < hi; }, what,
                        "[" + ex::detail::num(lo) + ", " + ex::detail::num(hi) + ")");
}

/// One row of the settings table as a CLI11 option (a list setting reads
/// its text into `lists`, split once parsing is done).
void add_option(CLI::App& app, const ex::Option& o, ex::Settings& s, std::map<std::string, std::string>& lists) {
    CLI::Option* opt = std::visit(
        [&](auto ptr) -> CLI::Option* {
            using T = std::remove_reference_t<decltype(s.*ptr)>;
            if constexpr (std::is_same_v<T, bool>)
                return app.add_flag(o.flag, s.*ptr, o.help);
            else if constexpr (std::is_same_v<T, std::vector<std::string>>)
                return app.add_option(o.flag, lists[o.name()], o.help);
            else
                return app.add_option(o.flag, s.*ptr, o.help);
        },
        o.field);
    if (o.show_default && !std::holds_alternative<bool ex::Settings::*>(o.field)) opt->capture_default_str();
    if (o.hidden) opt->group("");
    using K = ex::Check::Kind;
    switch (o.check.kind) {
        case K::None: break;
        case K::Positive: opt->check(number_at_least(0, true)); break;
        case K::NonNegative: opt->check(number_at_least(0, false)); break;
        case K::Range:
            if (o.check.hi_open)
                opt->check(number_below(o.check.lo, o.check.hi));
            else if (std::holds_alternative<double ex::Settings::*>(o.field))
                opt->check(CLI::Range(o.check.lo, o.check.hi));
            else  // an integer's range reads as one: "0 to 256"
                opt->check(CLI::Range(static_cast<long>(o.check.lo), static_cast<long>(o.check.hi)));
            break;
        case K::OneOf: opt->check(CLI::IsMember(o.check.choices)); break;
    }
}

}  // namespace

/// The command line, parsed and checked flag by flag (nothing written or run yet).
struct CommandLine {
    ex::Settings s;
    std::string vary_text;
    std::vector<ex::Variant> variants;
    ex::FreshRuns fresh;
};

/// Parses the flags into `cl`. Returns the exit status when CLI11 ends the
/// program (--help, a malformed flag: reported on `out` / `err`), else
/// nullopt. A bad value is an mpirl::InvalidArgument naming its flag. The
/// checks that build environments and configurations (check_before_running)
/// come after, in run_sweep and run_analysis.
std::optional<int> parse_command_line(int argc, const char* const* argv, CommandLine& cl, std::ostream& out,
                                      std::ostream& err) {
    ex::Settings& s = cl.s;
    std::map<std::string, std::string> lists;
    std::string vary_labels_text;
    std::vector<std::string> fresh_runs;
    CLI::App app{"Run a sweep of IRL methods x seeds on one environment (paper section 6)"};
    app.set_config("--config", "", "read options from a config file (INI/TOML, keys as the long flags)");
    for (const auto& o : ex::options()) add_option(app, o, s, lists);
    // Every family this runner knows, tabletop too in a build without Box2D (refused below with the reason).
    std::vector<std::string> envs = Families::names();
    if (!Families::contains("tabletop")) envs.insert(envs.begin() + 2, "tabletop");
    app.get_option("--env")->check(CLI::IsMember(envs));
    app.add_option("--vary", cl.vary_text,
                   "one sweep per value, then a table and a bar chart (Figure 5; Figure 4 over several targets). "
                   "KEY=V1,V2,... with KEY target, target-demos, pool-count, lambda, or pool-tasks (task lists "
                   "separated by '/')");
    app.add_option("--vary-labels", vary_labels_text, "comma-separated names of the --vary values (folders, axis)");
    app.add_option("--fresh-run", fresh_runs,
                   "start this unfinished run over, deleting its checkpoint and partial outputs first: NAME as the "
                   "runner prints it (<method>/seed<k>; in an analysis <key>-<label>/<method>/seed<k>); repeatable "
                   "or comma-separated")
        ->delimiter(',');
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e, out, err);
    } catch (const std::logic_error& e) {
        // CLI11 reads a flag's "=value" with std::stoll, which throws its own
        // std::out_of_range for a number past its range (e.g.
        // "--no-pool=18446744073709551616"): name the word it came from.
        std::string word;
        for (int i = 1; i < argc && word.empty(); ++i) {
            const std::string w = argv[i];
            const auto eq = w.find('=');
            if (w.rfind("--", 0) != 0 || eq == std::string::npos) continue;
            const CLI::Option* o = app.get_option_no_throw(w.substr(0, eq));
            if (o != nullptr && o->get_expected_max() == 0) word = w;
        }
        throw mpirl::InvalidArgument("command line: cannot read the value of " +
                                     (word.empty() ? std::string("a flag") : "'" + word + "'") +
                                     " (a switch takes true, false or a small integer; " + e.what() + ")");
    }
    if (!Families::contains(s.env))
        throw mpirl::InvalidArgument("--env " + s.env + ": this build has no Box2D (configure with MPIRL_WITH_BOX2D=ON)");
    // The family's defaults (Maze2D: the exploring PPO preset) for every setting not given.
    const ex::Settings defaults = ex::visit_family(s.env, []<class F>() { return ex::family_defaults<F>(); }, Families{});
    for (const auto& o : ex::options())
        if (!app.count(o.name())) std::visit([&](auto ptr) { s.*ptr = defaults.*ptr; }, o.field);
    for (const auto& o : ex::options())
        if (auto* ptr = std::get_if<std::vector<std::string> ex::Settings::*>(&o.field); ptr && app.count(o.name()))
            s.**ptr = ex::split_list(lists[o.name()], o.name());
    // Every flag is checked here, before anything is written or run (the
    // seeds first: run names, for --fresh-run below, count up from --first-seed).
    ex::validate(s);
    s.jobs = ex::resolved_jobs(s.jobs);
    cl.variants = ex::variants_of(s, cl.vary_text, vary_labels_text, app.count("--vary") > 0, app.count("--vary-labels") > 0);
    std::set<std::string> known;
    auto add_runs = [&known](const ex::Settings& v, const std::string& prefix) {
        for (const auto& m : v.methods)
            for (int k = 0; k < v.seeds; ++k) known.insert(prefix + m + "/seed" + std::to_string(v.first_seed + k));
    };
    if (cl.variants.empty()) add_runs(s, "");
    for (const auto& v : cl.variants) add_runs(v.s, std::filesystem::path(v.s.out).filename().string() + "/");
    for (const auto& name : fresh_runs) {
        if (name.empty()) throw mpirl::InvalidArgument("--fresh-run: empty run name");
        if (!known.count(name))
            throw mpirl::InvalidArgument("--fresh-run: no run '" + name + "' in this " +
                                         (cl.variants.empty() ? "sweep" : "analysis") + " (runs are named like '" +
                                         *known.begin() + "', as the runner prints them)");
        cl.fresh.names.insert(name);
    }
    return std::nullopt;
}

/// The checks run_sweep and run_analysis make before writing anything:
/// the tasks against the environment, every run's configuration.
void check_before_running(const CommandLine& cl) {
    ex::visit_family(cl.s.env, [&]<class F>() {
        for (const auto& v : cl.variants.empty() ? std::vector<ex::Variant>{{"", cl.s}} : cl.variants) {
            ex::describe_tasks<F>(v.s);
            ex::check_configs<F>(v.s);
        }
    }, Families{});
}

#ifndef MPIRL_RUN_EXPERIMENT_NO_MAIN  // defined by tests/fuzz, which calls parse_command_line
#if MPIRL_WITH_MPI
// Built with MPI: under mpirun the sweep's runs are spread over the ranks
// (mpirl/experiment/mpi.hpp); rank 0 alone prints and writes the outputs.
int main(int argc, char** argv) {
    ex::MpiSession mpi(argc, argv);
    ex::MpiExecutor spread;
    ex::Executor* exec = mpi.size() > 1 ? &spread : nullptr;  // one rank: the local runner
    const bool root = mpi.rank() == 0;
    try {
        CommandLine cl;
        std::ostringstream quiet;  // the other ranks parse the same flags silently
        if (const auto status = parse_command_line(argc, argv, cl, root ? std::cout : quiet, root ? std::cerr : quiet))
            return *status;
        return ex::visit_family(cl.s.env, [&]<class F>() {
            if (cl.variants.empty()) return ex::run_sweep<F>(cl.s, nullptr, "", cl.fresh, exec);
            return ex::run_analysis<F>(cl.s, cl.vary_text, cl.variants, cl.fresh, exec);
        }, Families{});
    } catch (const std::exception& e) {
        if (root || mpi.size() == 1)
            std::fprintf(stderr, "run_experiment: %s\n", e.what());
        else
            std::fprintf(stderr, "run_experiment (rank %d on %s): %s\n", mpi.rank(), ex::host_name().c_str(), e.what());
        std::fflush(stderr);
        // The other ranks may be waiting on this one, unless they know the sweep stops.
        if (mpi.size() > 1 && !spread.failure_shared()) ex::MpiSession::abort(1);
        return 1;
    }
}
#else
int main(int argc, char** argv) try {
    CommandLine cl;
    if (const auto status = parse_command_line(argc, argv, cl, std::cout, std::cerr)) return *status;
    return ex::visit_family(cl.s.env, [&]<class F>() {
        if (cl.variants.empty()) return ex::run_sweep<F>(cl.s, nullptr, "", cl.fresh);
        return ex::run_analysis<F>(cl.s, cl.vary_text, cl.variants, cl.fresh);
    }, Families{});
} catch (const std::exception& e) {
    std::fprintf(stderr, "run_experiment: %s\n", e.what());
    return 1;
}
#endif
#endif
