#include "feeler/common/check.h"

#include <gtest/gtest.h>

#include <string>

#include "feeler/common/error.h"
#include "feeler/model/quadrature.h"

namespace feeler::common {
namespace {

// Death tests run first and alone (gtest's *DeathTest suite naming).
TEST(CheckDeathTest, FailedCheckPrintsFileLineConditionAndMessageThenAborts) {
  const int x = 0;
  EXPECT_DEATH(FEELER_CHECK(x > 1) << "x is " << x,
               "check_test\\.cc:[0-9]+: check failed: x > 1: x is 0");
}

TEST(CheckDeathTest, FailedCheckWithoutMessagePrintsTheCondition) {
  const bool ready = false;
  EXPECT_DEATH(FEELER_CHECK(ready), "check failed: ready\n");
}

// A library precondition through the macro: GaussLegendre's n.
TEST(CheckDeathTest, GaussLegendreOutsideItsRangeDiesWithTheRange) {
  double nodes[model::kMaxGaussPoints + 1], weights[model::kMaxGaussPoints + 1];
  EXPECT_DEATH(model::GaussLegendre(0, nodes, weights),
               "check failed: .*GaussLegendre: n = 0 outside \\[1, [0-9]+\\]");
}

TEST(Check, PassingCheckDoesNotEvaluateItsMessage) {
  int evaluated = 0;
  auto message = [&evaluated] {
    ++evaluated;
    return "never";
  };
  FEELER_CHECK(1 + 1 == 2) << message();
  EXPECT_EQ(evaluated, 0);
}

TEST(Check, WorksAsTheOnlyStatementOfAnIfWithElse) {
  int branch = 0;
  if (branch == 0)
    FEELER_CHECK(true) << "inside";
  else
    branch = 2;
  EXPECT_EQ(branch, 0);
}

TEST(Fail, SetsTheErrorAndReturnsFalse) {
  std::string error;
  EXPECT_FALSE(Fail(&error, "bad input"));
  EXPECT_EQ(error, "bad input");
  EXPECT_FALSE(Fail(nullptr, "nowhere to write"));  // a null error is allowed
}

}  // namespace
}  // namespace feeler::common
