// The one trajectory limit check (planner output and trajectory files alike): what it lets pass,
// what it refuses, and how it names the offending row for the operator.
#include <gtest/gtest.h>

#include <string>

#include "armop/model/error.hpp"
#include "armop/model/trajectory.hpp"

namespace armop {
namespace {

// Five samples well inside the default robot's limits.
Trajectory inside() {
  Trajectory t;
  t.dt = 0.02;
  for (int k = 0; k < 5; ++k) {
    TrajectorySample s;
    s.t = 0.02 * k;
    s.q = Vec2(0.1 * k, -0.2 * k);
    s.qd = Vec2(0.1, -0.1);
    t.samples.push_back(s);
  }
  return t;
}

Error error_of(const RobotParams& p, const Trajectory& t) {
  try {
    check_trajectory_limits(p, t);
  } catch (const Error& e) {
    return e;
  }
  ADD_FAILURE() << "expected an armop::Error";
  return Error(ErrorKind::InvalidInput, "", "");
}

TEST(TrajectoryLimits, PassesWithinTheLimitsAndTheirCsvRoundOff) {
  const RobotParams p;
  EXPECT_NO_THROW(check_trajectory_limits(p, inside()));
  Trajectory at = inside();
  at.samples[2].q = p.q_max + Vec2::Constant(0.9e-6);
  at.samples[3].q = p.q_min - Vec2::Constant(0.9e-6);
  at.samples[4].qd = -p.qd_max * (1 + 0.9e-6);
  EXPECT_NO_THROW(check_trajectory_limits(p, at));
}

TEST(TrajectoryLimits, NamesRowTimeAndJointOfTheFirstViolation) {
  const RobotParams p;
  Trajectory t = inside();
  t.samples[3].q[1] = p.q_max[1] + 2e-6;
  t.samples[4].q[0] = p.q_min[0] - 1.0;  // later: not the one reported
  const Error position = error_of(p, t);
  EXPECT_EQ(position.kind(), ErrorKind::Infeasible);
  EXPECT_EQ(position.field(), "trajectory");
  // Row 5 of the CSV: the header is row 1, sample 3 is row 5.
  const std::string m = position.what();
  EXPECT_EQ(m.rfind("trajectory row 5 (t = 0.060 s) leaves the joint position limits of the "
                    "scene's robot",
                    0),
            0u)
      << m;
  EXPECT_NE(m.find("joint 2 (beta)"), std::string::npos) << m;

  Trajectory fast = inside();
  fast.samples[1].qd[0] = -p.qd_max[0] * 1.01;
  const Error velocity = error_of(p, fast);
  EXPECT_EQ(velocity.kind(), ErrorKind::Infeasible);
  const std::string v = velocity.what();
  EXPECT_EQ(
      v.rfind("trajectory row 3 (t = 0.020 s) exceeds the joint velocity limits of the scene's "
              "robot",
              0),
      0u)
      << v;
  EXPECT_NE(v.find("joint 1 (alpha)"), std::string::npos) << v;

  // Outside both in one row: the position is what is reported.
  Trajectory both = inside();
  both.samples[0].q[0] = p.q_max[0] + 0.1;
  both.samples[0].qd[1] = p.qd_max[1] * 2;
  EXPECT_NE(std::string(error_of(p, both).what()).find("row 2 (t = 0.000 s) leaves"),
            std::string::npos);
}

TEST(TrajectoryLimits, ResamplingToAnOddPeriodIsABadRequestForTheDt) {
  try {
    (void)resample_to_period(inside(), 0.03);
    FAIL() << "expected an armop::Error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest);
    EXPECT_EQ(e.field(), "dt");
    EXPECT_EQ(std::string(e.what()).find("--"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace armop
