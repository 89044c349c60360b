// mpirl/irl/registry.hpp
// Every method by name, for code that picks one at run time (the
// experiment runner, a user's own sweep). The methods are not movable (their
// reward models point into them), so the registry does not build one: it
// hands the method's type to a visitor, which builds it in place.
//
//   irl::visit_method<Env>("gail", [&]<class M>() {
//       typename M::config_type cfg;            // GailConfig
//       cfg.train.total_steps = 100'000;
//       M method(env, demos, target, cfg, irl::default_agent_config<typename M::agent_type>(), seed);
//       method.train();
//   });
//
// A user's own methods join with their own list:
//   irl::visit_method(name, f, irl::MethodList<irl::Gail<Env>, MyMethod<Env>>{});
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "mpirl/core/error.hpp"
#include "mpirl/irl/airl.hpp"
#include "mpirl/irl/bc.hpp"
#include "mpirl/irl/dvd.hpp"
#include "mpirl/irl/gail.hpp"
#include "mpirl/irl/goalpro.hpp"
#include "mpirl/irl/mpirl.hpp"
#include "mpirl/irl/oracle.hpp"
#include "mpirl/irl/sqil.hpp"

namespace mpirl::irl {

/// A list of method types, each naming itself `static constexpr std::string_view name`.
template <class... Methods>
struct MethodList {
    /// The methods' names, in list order.
    static std::vector<std::string_view> names() { return {Methods::name...}; }
};

/// The library's methods over an environment, with their default agents.
template <class Env>
using Methods = MethodList<Mpirl<Env>, Bc<Env>, Gail<Env>, Airl<Env>, Dvd<Env>, Sqil<Env>, GoalPro<Env>, Oracle<Env>>;

namespace detail {
template <class... Ms>
[[noreturn]] void throw_unknown_method(std::string_view name, MethodList<Ms...>) {
    std::string known;
    for (std::string_view n : MethodList<Ms...>::names()) known += (known.empty() ? "" : ", ") + std::string(n);
    throw InvalidArgument("unknown method '" + std::string(name) + "' (known: " + known + ")");
}
}  // namespace detail

/// Whether `name` is a method of the list.
template <class... Ms>
bool has_method(std::string_view name, MethodList<Ms...> = {}) {
    return ((Ms::name == name) || ...);
}

/// Calls `f.template operator()<M>()` for the method M of the list named
/// `name` and returns what it returns (every branch must return the same
/// type); InvalidArgument listing the known names if there is none.
template <class F, class... Ms>
decltype(auto) visit_method(std::string_view name, F&& f, MethodList<Ms...> list) {
    using R = decltype(f.template operator()<typename std::tuple_element<0, std::tuple<Ms...>>::type>());
    if constexpr (std::is_void_v<R>) {
        const bool found = ((Ms::name == name ? (f.template operator()<Ms>(), true) : false) || ...);
        if (!found) detail::throw_unknown_method(name, list);
    } else {
        std::optional<R> out;
        const bool found = ((Ms::name == name ? (out.emplace(f.template operator()<Ms>()), true) : false) || ...);
        if (!found) detail::throw_unknown_method(name, list);
        return R(std::move(*out));
    }
}

/// The same over the library's methods for environment type Env.
template <class Env, class F>
decltype(auto) visit_method(std::string_view name, F&& f) {
    return visit_method(name, std::forward<F>(f), Methods<Env>{});
}


}  // namespace mpirl::irl
