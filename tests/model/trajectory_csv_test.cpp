#include <gtest/gtest.h>

#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"

namespace armop {
namespace {

Trajectory sample_trajectory() {
  Trajectory t;
  t.dt = 0.02;
  for (int k = 0; k < 5; ++k) {
    TrajectorySample s;
    s.t = 0.02 * k;
    s.q = Vec2(0.1 * k, -0.2 * k);
    s.qd = Vec2(1.0 / 3.0, -k);
    s.qdd = Vec2(k * 1e-3, 2.0);
    s.u_ff = Vec2(0.5, -1.25 * k);
    t.samples.push_back(s);
  }
  return t;
}

TEST(TrajectoryCsv, HeaderIsTheContract) {
  EXPECT_EQ(trajectory_csv_header(), "t,q1,q2,qd1,qd2,qdd1,qdd2,u1_ff,u2_ff,x_ee,y_ee");
}

TEST(TrajectoryCsv, WriteThenParseRoundTripsExactly) {
  const RobotParams p;
  const Trajectory t = sample_trajectory();
  const std::string csv = to_trajectory_csv(t, p);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), trajectory_csv_header());
  const Trajectory back = parse_trajectory_csv(csv, "t.csv");
  ASSERT_EQ(back.samples.size(), t.samples.size());
  EXPECT_NEAR(back.dt, 0.02, 1e-12);
  for (std::size_t k = 0; k < t.samples.size(); ++k) {
    EXPECT_EQ(back.samples[k].q, t.samples[k].q);
    EXPECT_EQ(back.samples[k].qd, t.samples[k].qd);
    EXPECT_EQ(back.samples[k].u_ff, t.samples[k].u_ff);
  }
  // x_ee, y_ee columns are the forward kinematics of q.
  const std::string row = csv.substr(csv.find('\n') + 1);
  EXPECT_NE(row.find(std::to_string(end_effector(p, t.samples[0].q).y()).substr(0, 5)),
            std::string::npos);
}

TEST(TrajectoryCsv, MalformedFilesAreRejectedWithTheLine) {
  auto error = [](const std::string& text) {
    try {
      parse_trajectory_csv(text, "t.csv");
    } catch (const TrajectoryFormatError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error("").find("t.csv:1: empty"), std::string::npos);
  try {
    parse_trajectory_csv("t,q1\n0,1\n", "t.csv");
    ADD_FAILURE() << "expected a TrajectoryFormatError";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidInput);
    EXPECT_EQ(e.field(), "trajectory");
  }
  try {
    (void)load_trajectory_csv("/nonexistent/t.csv");
    ADD_FAILURE() << "expected a TrajectoryFormatError";
  } catch (const TrajectoryFormatError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_NE(std::string(e.what()).find("/nonexistent/t.csv"), std::string::npos);
  }
  EXPECT_NE(error("t,q1\n0,1\n").find("missing column 'q2'"), std::string::npos);
  const std::string h = std::string(trajectory_csv_header()) + "\n";
  EXPECT_NE(
      error(h + "0,0,0,0,0,0,0,0,0,0,0\n0.02,0,0,0,0,0,0,0,x,0,0\n").find("t.csv:3: column u2_ff"),
      std::string::npos);
  EXPECT_NE(error(h + "0,0,0,0,0,0,0,0,0,0,0\n0.02,0,0\n").find("t.csv:3: expected 11 values"),
            std::string::npos);
  EXPECT_NE(error(h + "0,0,0,0,0,0,0,0,0,0,0\n").find("at least two rows"), std::string::npos);
  EXPECT_NE(error(h + "0,0,0,0,0,0,0,0,0,0,0\n0.02,0,0,0,0,0,0,0,0,0,0\n0.05,0,0,0,0,0,0,0,0,0,0\n")
                .find("uniformly spaced"),
            std::string::npos);
}

}  // namespace
}  // namespace armop
