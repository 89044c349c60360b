// Built against the installed package: includes the umbrella header and
// checks a user's environment type against the concept.
#include <mpirl/mpirl.hpp>

#include <cstdio>

struct Line {
    using Scalar = double;
    double x = 0;
    mpirl::Index obs_dim() const { return 1; }
    mpirl::Index act_dim() const { return 1; }
    mpirl::VectorD reset(mpirl::Rng& rng) {
        x = rng.uniform(-1, 1);
        return mpirl::VectorD::Constant(1, x);
    }
    mpirl::StepResult<double> step(const mpirl::VectorD& a) {
        x += 0.1 * a(0);
        return {mpirl::VectorD::Constant(1, x), -x * x, false, false, x * x < 0.01};
    }
};
static_assert(mpirl::Environment<Line>, "Line models mpirl::Environment");

int main() {
    mpirl::Rng rng(7);
    Line env;
    auto obs = env.reset(rng);
    auto r = env.step(mpirl::VectorD::Constant(1, -obs(0)));
    std::printf("mpirl consumer: obs %.3f reward %.3f\n", r.obs(0), r.reward);
    return r.obs.allFinite() ? 0 : 1;
}
