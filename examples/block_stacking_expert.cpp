// Runs the scripted Block Stacking expert on one task, reports its success
// rate over seeded episodes, and writes a filmstrip of one episode (side
// views as the stages begin: lift, descend, grasp, carry, carry over, place,
// retreat, and the final state) as a PNG.
//
//   block_stacking_expert [task] [episodes] [png]
//     task      a name such as purple_on_blue (default) or an index in [0, 20)
//     episodes  number of seeded episodes to evaluate (default 100)
//     png       filmstrip output path (default block_stacking_expert.png)
#include <mpirl/core/image.hpp>
#include <mpirl/envs/block_stacking.hpp>
#include <mpirl/envs/block_stacking_expert.hpp>

#include <cstdio>
#include <exception>
#include <string>
#include <vector>

namespace {

mpirl::Index parse_task(const std::string& s) {
    for (mpirl::Index i = 0; i < mpirl::envs::BlockStacking::num_task_pairs; ++i)
        if (mpirl::envs::BlockStacking::task_name(i) == s) return i;
    std::size_t used = 0;
    const long v = std::stol(s, &used);
    if (used != s.size()) throw mpirl::InvalidArgument("unknown task '" + s + "'");
    return static_cast<mpirl::Index>(v);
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

}  // namespace

int main(int argc, char** argv) try {
    using mpirl::envs::BlockStacking;
    using mpirl::envs::BlockStackingExpert;
    static_assert(mpirl::MultiTaskEnvironment<BlockStacking>);

    const mpirl::Index task = argc > 1 ? parse_task(argv[1]) : BlockStacking::target_task;
    const int episodes = argc > 2 ? std::stoi(argv[2]) : 100;
    const std::string png = argc > 3 ? argv[3] : "block_stacking_expert.png";
    if (episodes < 1) throw mpirl::InvalidArgument("episodes must be >= 1");

    BlockStacking env({}, task);
    BlockStackingExpert expert;
    int successes = 0;
    double first_sum = 0.0;
    std::vector<mpirl::Image> frames;
    for (int e = 0; e < episodes; ++e) {
        mpirl::Rng rng(static_cast<std::uint64_t>(e));
        env.reset(rng);
        expert.reset(env, rng);
        bool success = false;
        auto last_stage = BlockStackingExpert::Stage::Hover;
        for (mpirl::Index t = 0; t < env.horizon(); ++t) {
            const mpirl::VectorD a = expert.act(env, rng);
            // The first episode's filmstrip: the state as each stage begins
            // (MoveOver, Release and Hover look like their neighbours: skipped).
            using Stage = BlockStackingExpert::Stage;
            if (e == 0 && expert.stage() != last_stage) {
                last_stage = expert.stage();
                if (last_stage != Stage::MoveOver && last_stage != Stage::Release && last_stage != Stage::Hover)
                    frames.push_back(env.render(320));
            }
            const auto r = env.step(a);
            if (r.success && !success) first_sum += static_cast<double>(t + 1);
            success = success || r.success;
        }
        if (e == 0) frames.push_back(env.render(320));  // and its final state
        successes += success;
    }
    mpirl::write_png(png, filmstrip(frames));
    std::printf("task %s: expert success %d/%d, mean first success at step %.1f of %ld\n",
                BlockStacking::task_name(task).c_str(), successes, episodes,
                successes > 0 ? first_sum / successes : 0.0, static_cast<long>(env.horizon()));
    std::printf("filmstrip (%zu frames) written to %s\n", frames.size(), png.c_str());
    return 0;
} catch (const std::exception& e) {
    std::fprintf(stderr, "block_stacking_expert: %s\n", e.what());
    return 1;
}
