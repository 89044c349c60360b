// mpirl/envs/cast.hpp
// ScalarCast<Env, S>: any Environment seen through another scalar type, so a
// double-precision simulator (Block Stacking, a user's physics engine) can be
// trained on by float agents, whose products run on the fast kernels.
// Observations and rewards are converted on the way out, actions on the way
// in; tasks, checkpoints and the wrapped environment stay reachable.
#pragma once

#include <string_view>
#include <utility>

#include "mpirl/core/environment.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/serialize.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl::envs {

template <Environment Inner, class S>
    requires std::floating_point<S>
class ScalarCast {
public:
    using Scalar = S;
    using inner_type = Inner;
    using inner_scalar = typename Inner::Scalar;

    ScalarCast() requires std::default_initializable<Inner> = default;
    explicit ScalarCast(Inner env) : env_(std::move(env)) {}

    Index obs_dim() const { return env_.obs_dim(); }
    Index act_dim() const { return env_.act_dim(); }

    Vector<S> reset(Rng& rng) { return Vector<inner_scalar>(env_.reset(rng)).template cast<S>(); }

    StepResult<S> step(const Vector<S>& action) {
        a_ = action.template cast<inner_scalar>();
        StepResult<inner_scalar> r = env_.step(a_);
        StepResult<S> out;
        out.obs = r.obs.template cast<S>();
        out.reward = static_cast<S>(r.reward);
        out.terminated = r.terminated;
        out.truncated = r.truncated;
        out.success = r.success;
        return out;
    }

    Index num_tasks() const requires MultiTaskEnvironment<Inner> { return env_.num_tasks(); }
    Index task() const requires MultiTaskEnvironment<Inner> { return env_.task(); }
    void set_task(Index task) requires MultiTaskEnvironment<Inner> { env_.set_task(task); }

    void save(ArchiveWriter& w, std::string_view prefix) const
        requires requires(const Inner& e) { e.save(w, prefix); }
    {
        env_.save(w, prefix);
    }
    void load(ArchiveReader& r, std::string_view prefix)
        requires requires(Inner& e) { e.load(r, prefix); }
    {
        env_.load(r, prefix);
    }

    Inner& inner() { return env_; }
    const Inner& inner() const { return env_; }

private:
    Inner env_;
    Vector<inner_scalar> a_;
};

}  // namespace mpirl::envs
