// Runs the scripted Block Stacking expert, reports its success rate over
// seeded episodes next to the no-skill floors (uniform random actions, best
// constant action), and writes a filmstrip of one episode as a PNG.
//
//   block_stacking_expert [task|all] [episodes] [noise_std] [png]
//     task       a name such as purple_on_blue (default), an index in [0, 20),
//                or "all" for every task (no floors, no filmstrip)
//     episodes   seeded episodes per task (default 100); episode e of task i
//                is reset from Rng(1000 i + e)
//     noise_std  the expert's action noise (default 0)
//     png        filmstrip path (default block_stacking_expert.png): side views
//                as the stages begin (lift, descend, grasp, carry, carry over,
//                place, retreat) and the final state
#include <mpirl/core/image.hpp>
#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

namespace {

using mpirl::Index;
using mpirl::envs::BlockStacking;
using mpirl::envs::BlockStackingExpert;
using Stage = BlockStackingExpert::Stage;

Index parse_task(const std::string& s) {
    for (Index i = 0; i < BlockStacking::num_task_pairs; ++i)
        if (BlockStacking::task_name(i) == s) return i;
    std::size_t used = 0;
    const long v = std::stol(s, &used);
    if (used != s.size()) throw mpirl::InvalidArgument("unknown task '" + s + "'");
    return static_cast<Index>(v);
}

// Frames in rows of four, separated by thin gaps.
mpirl::Image filmstrip(const std::vector<mpirl::Image>& frames) {
    const int gap = 4, per_row = 4;
    const int w = frames.front().width(), h = frames.front().height();
    const int rows = (static_cast<int>(frames.size()) + per_row - 1) / per_row;
    mpirl::Image out(per_row * (w + gap) - gap, rows * (h + gap) - gap, mpirl::colors::white);
    for (std::size_t f = 0; f < frames.size(); ++f) {
        const int x0 = static_cast<int>(f) % per_row * (w + gap), y0 = static_cast<int>(f) / per_row * (h + gap);
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) out.set(x0 + x, y0 + y, frames[f].pixel(x, y));
    }
    return out;
}

struct ExpertResult {
    int successes = 0;
    std::vector<Index> first_success;  // step of the first success, per successful episode
};

// The expert on `episodes` seeded episodes of `task`; frames of episode 0 if asked.
ExpertResult run_expert(Index task, int episodes, double noise, std::vector<mpirl::Image>* frames) {
    BlockStacking env({}, task);
    mpirl::envs::BlockStackingExpertOptions eo;
    eo.noise_std = noise;
    BlockStackingExpert expert(eo);
    ExpertResult out;
    for (int e = 0; e < episodes; ++e) {
        mpirl::Rng rng(static_cast<std::uint64_t>(1000 * task + e));
        env.reset(rng);
        expert.reset(env, rng);
        bool success = false;
        Stage last = Stage::Hover;
        while (!env.episode_over()) {
            const mpirl::VectorD a = expert.act(env, rng);
            // MoveOver, Release and Hover look like their neighbours: skipped.
            if (frames && e == 0 && expert.stage() != last) {
                last = expert.stage();
                if (last != Stage::MoveOver && last != Stage::Release && last != Stage::Hover)
                    frames->push_back(env.render(320));
            }
            const bool now = env.step(a).success;
            if (now && !success) out.first_success.push_back(env.state().t);
            success = success || now;
        }
        if (frames && e == 0) frames->push_back(env.render(320));
        out.successes += success;
    }
    return out;
}

// Success of one fixed action policy (nullptr: uniform random actions).
int run_fixed(Index task, int episodes, const mpirl::VectorD* action) {
    BlockStacking env({}, task);
    mpirl::VectorD obs(env.obs_dim()), a(3);
    mpirl::Rng rng(7);
    int wins = 0;
    for (int e = 0; e < episodes; ++e) {
        env.reset(rng);
        bool win = false;
        while (!env.episode_over()) {
            if (action) {
                a = *action;
            } else {
                for (Index i = 0; i < 3; ++i) a(i) = rng.uniform(-1.0, 1.0);
            }
            win = env.step_into(a, obs).success || win;
        }
        wins += win;
    }
    return wins;
}

void print_expert(Index task, int episodes, double noise, const ExpertResult& r) {
    std::vector<Index> f = r.first_success;
    std::sort(f.begin(), f.end());
    std::printf("%-16s expert (noise %.2f): %3d/%d, first success at step median %ld, max %ld\n",
                BlockStacking::task_name(task).c_str(), noise, r.successes, episodes,
                f.empty() ? -1L : static_cast<long>(f[f.size() / 2]), f.empty() ? -1L : static_cast<long>(f.back()));
}

}  // namespace

int main(int argc, char** argv) try {
    static_assert(mpirl::MultiTaskEnvironment<BlockStacking>);
    const std::string which = argc > 1 ? argv[1] : "purple_on_blue";
    const int episodes = argc > 2 ? std::stoi(argv[2]) : 100;
    const double noise = argc > 3 ? std::stod(argv[3]) : 0.0;
    const std::string png = argc > 4 ? argv[4] : "block_stacking_expert.png";
    if (episodes < 1) throw mpirl::InvalidArgument("episodes must be >= 1");

    if (which == "all") {
        int total = 0;
        for (Index task = 0; task < BlockStacking::num_task_pairs; ++task) {
            const ExpertResult r = run_expert(task, episodes, noise, nullptr);
            print_expert(task, episodes, noise, r);
            total += r.successes;
        }
        std::printf("all tasks: %d/%ld\n", total, static_cast<long>(episodes * BlockStacking::num_task_pairs));
        return 0;
    }

    const Index task = parse_task(which);
    std::vector<mpirl::Image> frames;
    print_expert(task, episodes, noise, run_expert(task, episodes, noise, &frames));
    const int random = run_fixed(task, episodes, nullptr);
    int best = -1;
    mpirl::VectorD best_action(3);
    for (int i = 0; i < 27; ++i) {  // every action in {-1, 0, 1}^3
        mpirl::VectorD a(3);
        a << i % 3 - 1, (i / 3) % 3 - 1, i / 9 - 1;
        const int wins = run_fixed(task, episodes, &a);
        if (wins > best) {
            best = wins;
            best_action = a;
        }
    }
    std::printf("%-16s random actions: %d/%d; best constant action (%+.0f, %+.0f, %+.0f): %d/%d\n",
                BlockStacking::task_name(task).c_str(), random, episodes, best_action(0), best_action(1),
                best_action(2), best, episodes);
    mpirl::write_png(png, filmstrip(frames));
    std::printf("filmstrip (%zu frames) written to %s\n", frames.size(), png.c_str());
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "block_stacking_expert: %s\n", e.what());
    return 1;
}
