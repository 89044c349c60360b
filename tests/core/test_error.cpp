// ConfigCheck: the checks of an options struct's validate() name the
// options, the one field at fault and its value.
#include <catch2/catch.hpp>

#include <mpirl/core/error.hpp>

using namespace mpirl;

TEST_CASE("ConfigCheck: a failed check names the options, the field and its value", "[core][error]") {
    const ConfigCheck c{"MyConfig"};
    CHECK_NOTHROW(c.require(true, "rate must be > 0", -1.0).at_least(1, {{"batch", 1}, {"epochs", 7}}));
    CHECK_THROWS_AS(c.require(false, "rate must be > 0", -0.25), InvalidArgument);
    CHECK_THROWS_WITH(c.require(false, "rate must be > 0", -0.25), "MyConfig: rate must be > 0 (got -0.25)");
    // The first listed field below the bound is the one named.
    CHECK_THROWS_WITH(c.at_least(1, {{"batch", 4}, {"epochs", 0}, {"steps", -1}}),
                      "MyConfig: epochs must be >= 1 (got 0)");
    CHECK_THROWS_WITH(c.at_least(0, {{"steps", -1}}), "MyConfig: steps must be >= 0 (got -1)");
    // Chained checks stop at the first failure.
    CHECK_THROWS_WITH(c.at_least(0, {{"steps", 3}}).require(false, "mode must be known", "fast"),
                      "MyConfig: mode must be known (got fast)");
}
