#include "armop/control/camera_faults.hpp"

namespace armop::control {

CameraShot FaultyCamera::shoot(const Vec2& q_start, const Vec2& q_end, double t_mid,
                               double exposure, const Vec2* predicted) {
  const bool active = t_mid >= fault_.after &&
                      (fault_.count == 0 || affected_ < static_cast<std::uint64_t>(fault_.count));
  if (active && (fault_.kind == CameraFault::Kind::Drop || have_last_)) {
    if (affected_++ == 0) first_ = t_mid;
    if (fault_.kind == CameraFault::Kind::Drop) {
      CameraShot none;
      none.reason = "frame dropped (camera fault)";
      return none;
    }
    return last_;  // frozen: the last frame again, with its own exposure stamp
  }
  CameraShot shot = inner_.shoot(q_start, q_end, t_mid, exposure, predicted);
  shot.t_frame = t_mid;
  last_ = shot;
  have_last_ = true;
  return shot;
}

void FaultyCamera::reset() {
  inner_.reset();
  have_last_ = false;
  affected_ = 0;
  first_ = -1.0;
}

}  // namespace armop::control
