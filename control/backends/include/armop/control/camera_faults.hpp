#pragma once
// Camera faults for the fault matrix (issue 13): a JointCamera decorator that, from a frame time
// on, drops frames (the source delivers none: the tracker gets nothing to measure) or freezes (the
// source keeps delivering its last frame, as a hung driver returning the same buffer does: the
// measurement repeats, stamped with the frozen frame's exposure time). What the loop makes of it
// is CameraFeedback's business: a dropped frame is a lost one (its on_lost policy, max_blind), a
// frozen one is detected by its stamp not advancing (CameraShot::t_frame). Marker occlusion needs
// no decorator: the synthetic camera renders it (vision::Occlusion). Allocation-free.
#include <cstdint>

#include "armop/control/camera_feedback.hpp"

namespace armop::control {

struct CameraFault {
  enum class Kind { Drop, Freeze };
  Kind kind = Kind::Drop;
  double after = 0.0;  ///< frames exposed at or after this time [s] are affected
  int count = 0;       ///< frames affected; 0: every one from then on
};

class FaultyCamera final : public JointCamera {
 public:
  /// `inner` (not owned) must outlive the decorator.
  FaultyCamera(JointCamera& inner, const CameraFault& fault) : inner_(inner), fault_(fault) {}
  CameraShot shoot(const Vec2& q_start, const Vec2& q_end, double t_mid, double exposure,
                   const Vec2* predicted) override;
  void reset() override;
  /// Frames the fault affected so far, and the exposure time of the first (-1 until then).
  std::uint64_t affected() const { return affected_; }
  double first_affected() const { return first_; }

 private:
  JointCamera& inner_;
  CameraFault fault_;
  CameraShot last_;  // the newest frame delivered (Freeze repeats it)
  bool have_last_ = false;
  std::uint64_t affected_ = 0;
  double first_ = -1.0;
};

}  // namespace armop::control
