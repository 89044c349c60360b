// mpirl/core/environment.hpp
// The Environment and MultiTaskEnvironment concepts: the contract a user's
// simulator implements to be trained on by every mpirl algorithm.
// Documented with a minimal model in docs/concepts.md.
#pragma once

#include <concepts>
#include <string>

#include "mpirl/core/error.hpp"
#include "mpirl/core/rng.hpp"
#include "mpirl/core/types.hpp"

namespace mpirl {

/// What one environment step returns (Gymnasium's step tuple).
/// `terminated`: the episode ended in a true terminal state (no bootstrap).
/// `truncated`: the episode was cut by the time limit (bootstrap the value).
/// `success`: the task's success condition holds in the new state; used for
/// evaluation and logging only, never by a learning method.
/// `reward`: the environment's true reward; evaluation and logging only.
template <class Scalar>
struct StepResult {
    Vector<Scalar> obs;
    Scalar reward = 0;
    bool terminated = false;
    bool truncated = false;
    bool success = false;
};

namespace concepts {

template <class E>
concept HasScalar = requires { typename E::Scalar; } && std::floating_point<typename E::Scalar>;

template <class E>
concept HasDims = requires(const E& e) {
    { e.obs_dim() } -> std::convertible_to<Index>;
    { e.act_dim() } -> std::convertible_to<Index>;
};

template <class E>
concept Resettable = HasScalar<E> && requires(E& e, Rng& rng) {
    { e.reset(rng) } -> std::convertible_to<Vector<typename E::Scalar>>;
};

template <class E>
concept Steppable = HasScalar<E> && requires(E& e, const Vector<typename E::Scalar>& action) {
    { e.step(action) } -> std::same_as<StepResult<typename E::Scalar>>;
};

}  // namespace concepts

/// An episodic environment with continuous observations and actions.
///   using Scalar = float|double;
///   Index obs_dim() const;  Index act_dim() const;
///   Vector<Scalar> reset(Rng& rng);             // samples the task variation
///   StepResult<Scalar> step(const Vector<Scalar>& action);
/// Actions are expected in [-1, 1]^act_dim; an environment clips what it is
/// given and throws ShapeError on a wrong-sized action. All randomness comes
/// from the Rng passed to reset (an environment may keep a stream split from
/// it for stochastic dynamics).
template <class E>
concept Environment = std::movable<E> && concepts::HasScalar<E> && concepts::HasDims<E> &&
                      concepts::Resettable<E> && concepts::Steppable<E>;

/// An Environment that can be switched between tasks sharing (S, A, T).
///   Index num_tasks() const;  void set_task(Index task);  Index task() const;
/// set_task takes effect at the next reset.
template <class E>
concept MultiTaskEnvironment = Environment<E> && requires(E& e, const E& ce, Index task) {
    { ce.num_tasks() } -> std::convertible_to<Index>;
    { ce.task() } -> std::convertible_to<Index>;
    e.set_task(task);
};

/// Checks an action's size against an environment's act_dim (helper for
/// environment implementers).
template <class Derived>
void check_action(const Eigen::MatrixBase<Derived>& action, Index act_dim, const char* env_name) {
    if (action.size() != act_dim || action.cols() != 1)
        throw ShapeError(std::string(env_name) + "::step: action must have " + std::to_string(act_dim) +
                         " entries, got " + detail::shape_string(action.rows(), action.cols()));
    if (!action.allFinite()) throw NumericError(std::string(env_name) + "::step: action contains NaN or inf");
}

/// Sets the target task on a multi-task environment (a no-op otherwise).
template <class Env>
Env with_task(Env env, Index task) {
    if constexpr (MultiTaskEnvironment<Env>) {
        if (task < 0 || task >= env.num_tasks())
            throw InvalidArgument("target task " + std::to_string(task) + " outside [0, " +
                                  std::to_string(env.num_tasks()) + ")");
        env.set_task(task);
    }
    return env;
}

}  // namespace mpirl
