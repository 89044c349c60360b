// Evaluation (latched success, returns, errors), CSV logs, SVG figures,
// progress formatting.
#include <catch2/catch.hpp>

#include <mpirl/eval/csv.hpp>
#include <mpirl/eval/evaluate.hpp>
#include <mpirl/eval/plot.hpp>
#include <mpirl/eval/progress.hpp>

#include <filesystem>
#include <fstream>
#include <stack>

using namespace mpirl;
namespace fs = std::filesystem;

namespace {

// Walks right by the action; success while 3 <= x < 5 (so it latches only if
// the policy passes through), truncates at 10 steps; reward = -|x - 4|.
struct Walk {
    using Scalar = double;
    double x = 0;
    int t = 0;
    bool never_ends = false;
    Index obs_dim() const { return 1; }
    Index act_dim() const { return 1; }
    VectorD reset(Rng& rng) {
        x = rng.uniform(0.0, 0.5);
        t = 0;
        return VectorD::Constant(1, x);
    }
    StepResult<double> step(const VectorD& a) {
        check_action(a, 1, "Walk");
        x += a(0);
        ++t;
        return {VectorD::Constant(1, x), -std::abs(x - 4.0), false, !never_ends && t >= 10, x >= 3.0 && x < 5.0};
    }
};
static_assert(Environment<Walk>);

struct ConstantPolicy {
    using Scalar = float;
    float a = 1.0f;
    MatrixF act(const MatrixF& o, Rng&) { return MatrixF::Constant(1, o.cols(), a); }
    MatrixF act_deterministic(const MatrixF& o) { return MatrixF::Constant(1, o.cols(), a); }
};

fs::path tmp(const std::string& name) {
    const fs::path d = fs::temp_directory_path() / "mpirl_test_eval";
    fs::create_directories(d);
    return d / name;
}

// Minimal XML well-formedness: balanced, properly nested elements.
bool well_formed_xml(const std::string& s) {
    std::stack<std::string> open;
    std::size_t i = 0;
    while ((i = s.find('<', i)) != std::string::npos) {
        const std::size_t j = s.find('>', i);
        if (j == std::string::npos) return false;
        std::string tag = s.substr(i + 1, j - i - 1);
        i = j + 1;
        if (tag.empty()) return false;
        if (tag[0] == '?' || tag[0] == '!') continue;
        if (tag.back() == '/') continue;
        if (tag[0] == '/') {
            if (open.empty() || open.top() != tag.substr(1)) return false;
            open.pop();
        } else {
            open.push(tag.substr(0, tag.find_first_of(" \t\n")));
        }
    }
    return open.empty();
}

}  // namespace

TEST_CASE("evaluate: success latches over the episode and returns add up", "[eval]") {
    Walk env;
    Rng rng(1);
    // action 1: x passes through [3, 5) at steps 3-4 and leaves: still a success
    auto r = eval::evaluate(env, [](const VectorD&) { return VectorD::Constant(1, 1.0); }, rng, {5, 1000});
    REQUIRE(r.success_rate == 1.0);
    REQUIRE(r.mean_length == 10.0);
    REQUIRE(r.returns.size() == 5);
    // action 0.1 never reaches x = 3
    r = eval::evaluate(env, [](const VectorD&) { return VectorD::Constant(1, 0.1); }, rng, {4, 1000});
    REQUIRE(r.success_rate == 0.0);
    REQUIRE(r.mean_return < 0.0);
    REQUIRE(r.std_return >= 0.0);
}

TEST_CASE("evaluate_policy uses the deterministic action across scalar types", "[eval]") {
    Walk env;
    ConstantPolicy p;
    Rng a(3), b(3);
    const auto r1 = eval::evaluate_policy(env, p, a);
    REQUIRE(r1.successes.size() == 10);
    REQUIRE(r1.success_rate == 1.0);
    p.a = 0.0f;
    const auto r2 = eval::evaluate_policy(env, p, b);
    REQUIRE(r2.success_rate == 0.0);
}

TEST_CASE("evaluate: bad options and endless episodes raise errors", "[eval]") {
    Walk env;
    Rng rng(1);
    auto act = [](const VectorD&) { return VectorD::Constant(1, 0.0); };
    REQUIRE_THROWS_AS(eval::evaluate(env, act, rng, {0, 10}), InvalidArgument);
    env.never_ends = true;
    REQUIRE_THROWS_WITH(eval::evaluate(env, act, rng, {1, 50}), Catch::Contains("max_episode_steps"));
    env.never_ends = false;
    REQUIRE_THROWS_AS(eval::evaluate(env, [](const VectorD&) { return VectorD::Zero(2); }, rng), ShapeError);
}

TEST_CASE("CSV: write, append on resume, read back, malformed files are rejected", "[eval][csv]") {
    const auto p = tmp("curve.csv");
    {
        eval::CsvWriter w(p, {"steps", "success"});
        w.row({1000, 0.25});
        w.row({2000, 0.5});
        REQUIRE_THROWS_AS(w.row({1.0}), ShapeError);
    }
    {
        eval::CsvWriter w(p, {"steps", "success"}, /*append*/ true);
        w.row({3000, 1.0 / 3.0});
    }
    auto t = eval::read_csv(p);
    REQUIRE(t.rows.size() == 3);
    REQUIRE(t.rows[2][t.column("success")] == 1.0 / 3.0);  // exact round trip
    REQUIRE_THROWS_AS(t.column("nope"), InvalidArgument);
    REQUIRE_THROWS_AS(eval::CsvWriter(p, {"steps", "other"}, true), FormatError);
    REQUIRE_THROWS_AS(eval::CsvWriter(p, {"a,b"}), InvalidArgument);
    {
        std::ofstream out(p, std::ios::app);
        out << "4000,0.";  // a row cut short mid-write
        out << "\n5000\n";
    }
    REQUIRE_THROWS_WITH(eval::read_csv(p), Catch::Contains("line 6"));
    {
        std::ofstream out(p, std::ios::trunc);
        out << "steps,success\n1,abc\n";
    }
    REQUIRE_THROWS_WITH(eval::read_csv(p), Catch::Contains("'abc' is not a number"));
    REQUIRE_THROWS_AS(eval::read_csv(tmp("missing.csv")), IoError);
}

TEST_CASE("SVG: line plots with bands and bar charts are well-formed", "[eval][plot]") {
    eval::LinePlot lp;
    lp.title = "Maze2D <few-shot>";
    lp.x_label = "environment steps";
    lp.y_label = "success rate";
    lp.y_min = 0;
    lp.y_max = 1;
    lp.series.push_back({"MPIRL", {0, 1e5, 2e5}, {0.1, 0.5, 0.9}, {0.05, 0.1, 0.05}, false, ""});
    lp.series.push_back({"BC", {0, 2e5}, {0.3, 0.3}, {}, true, ""});
    const std::string svg = eval::to_svg(lp);
    REQUIRE(svg.rfind("<svg", 0) == 0);
    REQUIRE(well_formed_xml(svg));
    REQUIRE(svg.find("&lt;few-shot&gt;") != std::string::npos);
    REQUIRE(svg.find("stroke-dasharray") != std::string::npos);
    REQUIRE(svg.find("<polygon") != std::string::npos);
    const auto p = tmp("plot.svg");
    eval::write_svg(p, lp);
    REQUIRE(fs::file_size(p) == svg.size());

    eval::BarChart bc;
    bc.title = "Ablations";
    bc.series_names = {"final success"};
    bc.groups = {{"MPIRL", {0.8}, {0.1}}, {"D only", {0.4}, {0.2}}, {"P only", {0.3}, {0.1, 0.2}}};
    REQUIRE_THROWS_AS(eval::to_svg(bc), ShapeError);  // two error bars for one value
    bc.groups[2].errors = {};                   // error bars are optional per group
    const std::string bars = eval::to_svg(bc);
    REQUIRE(well_formed_xml(bars));
    REQUIRE(std::count(bars.begin(), bars.end(), '\n') > 10);

    lp.series[0].y[1] = std::nan("");
    REQUIRE_THROWS_AS(eval::to_svg(lp), NumericError);
    lp.series[0].y.pop_back();
    REQUIRE_THROWS_AS(eval::to_svg(lp), ShapeError);
}

TEST_CASE("Progress: durations, counts, the status line and peak memory", "[eval][progress]") {
    REQUIRE(eval::format_duration(42) == "42s");
    REQUIRE(eval::format_duration(187) == "3m07s");
    REQUIRE(eval::format_duration(3720) == "1h02m");
    REQUIRE(eval::format_count(950) == "950");
    REQUIRE(eval::format_count(12345) == "12.3k");
    REQUIRE(eval::format_count(1.5e6) == "1.50M");
    std::FILE* sink = std::tmpfile();
    eval::ProgressLine pl(1000, sink);
    pl.update(500, 0.4, true);
    const std::string line = pl.line(500);
    REQUIRE(line.find("500/1000") != std::string::npos);
    REQUIRE(line.find("( 50%)") != std::string::npos);
    REQUIRE(line.find("success 40%") != std::string::npos);
    std::fclose(sink);
    REQUIRE(eval::peak_rss_mib() > 1.0);
}
