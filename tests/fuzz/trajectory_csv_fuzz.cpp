// The trajectory CSV reader (model/trajectory.hpp) on arbitrary bytes, then what armop does with a
// trajectory it read: the limit check and resampling to a coarser period. Promised: the documented
// errors (TrajectoryFormatError from the reader, armop::Error from the checks), never another
// exception or a crash; a trajectory that parsed has at least one sample, a positive period and
// finite values.
#include <cmath>

#include "armop/model/config_reader.hpp"
#include "armop/model/trajectory.hpp"
#include "fuzz_target.hpp"

namespace {

const armop::RobotParams& scene_model() {
  static const armop::RobotParams p =
      armop::load_robot_params(armop::ConfigNode::load_file(std::string(ARMOP_SOURCE_DIR) +
                                                            "/scenes/powercube-2dof/scene.yaml")
                                   .child("robot"));
  return p;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  (void)scene_model();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  armop::Trajectory traj;
  try {
    traj = armop::parse_trajectory_csv(armop::fuzz::text_of(data, size), "fuzz.csv");
  } catch (const armop::TrajectoryFormatError&) {
    return 0;
  }
  ARMOP_FUZZ_CHECK(!traj.samples.empty());
  ARMOP_FUZZ_CHECK(traj.dt > 0.0 && std::isfinite(traj.dt));
  for (const auto& s : traj.samples) {
    ARMOP_FUZZ_CHECK(std::isfinite(s.t) && s.q.allFinite() && s.qd.allFinite() &&
                     s.qdd.allFinite() && s.u_ff.allFinite());
  }
  (void)traj.state(traj.samples.size());
  try {
    armop::check_trajectory_limits(scene_model(), traj);
  } catch (const armop::Error&) {
  }
  try {
    const armop::Trajectory coarse = armop::resample_to_period(traj, 2.0 * traj.dt);
    ARMOP_FUZZ_CHECK(!coarse.samples.empty());
  } catch (const armop::Error&) {
  }
  return 0;
}
