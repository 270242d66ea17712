// The robot loop's writer thread: the loop's samples into the store and the live stream, run
// ends recorded, the robot's state published at 25 Hz (see robot_loop.hpp).
#include <chrono>

#include "armop/model/kinematics.hpp"
#include "robot_loop.hpp"

namespace armop {
namespace {

using control::RunLogRow;

}  // namespace

void RobotLoop::flush(ActiveRun* run, std::vector<RunLogRow>& rows, control::RunMetrics* m) {
  if (rows.empty() || run == nullptr) return;
  try {
    store_.append_samples(run->id, rows);
  } catch (const std::exception& e) {
    // The log cannot be kept (the disk full, an I/O error): the run stops safely (the loop's
    // stop sequence, as for an operator's stop) and its end says why; the stream goes on.
    if (run->storage_error.empty()) {
      run->storage_error = e.what();
      run->stop.request_stop();
    }
    std::lock_guard<std::mutex> lock(runs_mutex_);
    last_stop_reason_ = std::string("storing samples failed: ") + e.what();
  }
  if (m != nullptr) {
    double max_e = max_e_live_.load(std::memory_order_relaxed);
    for (const RunLogRow& r : rows) {
      m->add(r);
      if (r.phase == control::RunPhase::Trajectory) max_e = std::max(max_e, r.e_ee);
    }
    max_e_live_.store(max_e, std::memory_order_relaxed);
    last_e_live_.store(rows.back().e_ee, std::memory_order_relaxed);
  }
  hub_.publish("samples", http::samples_event(run->id, rows,
                                              run->loop_start_ns.load(std::memory_order_acquire),
                                              run->dt(), wall_ns()));
  rows.clear();
}

http::StopSequence RobotLoop::stop_sequence(const ActiveRun& run) const {
  const control::SafeStopPolicy& p = scene_.safe_stop.policy;
  http::StopSequence s;
  s.hold = p.mode == control::SafeStopPolicy::Mode::Hold;
  s.duration = p.duration;
  s.after_samples = run.stop_after;
  s.ticks = run.stop_ticks;
  s.u.assign(run.stop_currents.begin(),
             run.stop_currents.begin() +
                 static_cast<std::ptrdiff_t>(std::min(run.stop_ticks, run.stop_currents.size())));
  s.halted = run.halted;
  return s;
}

void RobotLoop::record_end(const RunEnd& end, std::vector<RunLogRow>& rows) {
  flush(end.run, rows, &metrics_);
  const control::RunSummary summary = control::finish_summary(metrics_, end.status, end.reason);
  std::string outcome = control::to_string(end.status);
  std::string reason = end.reason != nullptr ? end.reason : "";
  if (!end.run->storage_error.empty()) {
    reason = "storing samples failed (" + end.run->storage_error + "): the run was " + outcome +
             " safely" + (reason.empty() ? "" : " (" + reason + ")");
  }
  const control::CameraFeedback* camera = end.run->session->camera_backend();
  control::CameraFeedbackStats camera_stats;
  if (camera != nullptr) camera_stats = camera->stats();
  std::optional<http::StopSequence> stop;
  if (end.status != control::LoopStatus::Completed) stop = stop_sequence(*end.run);
  const std::string metrics = http::run_metrics(
      summary, camera != nullptr ? &camera_stats : nullptr, stop ? &*stop : nullptr);
  const std::int64_t ended = wall_ms();
  try {
    store_.finish_run(end.run->id, outcome, reason, metrics, ended);
  } catch (const std::exception& e) {
    reason += std::string(reason.empty() ? "" : "; ") + "recording the end failed: " + e.what();
    StoredRun r;
    r.id = end.run->id;
    r.plan_id = end.run->plan_id;
    r.settings_json = end.run->settings_json;
    r.started_ms = end.run->started_ms;
    r.ended_ms = ended;
    r.outcome = outcome;
    r.stop_reason = reason;
    r.metrics_json = metrics;
    std::lock_guard<std::mutex> lock(runs_mutex_);
    unrecorded_ends_[r.id] = std::move(r);
  }
  hub_.publish("run", http::run_ended_event(end.run->id, outcome, reason, metrics));
  std::lock_guard<std::mutex> lock(runs_mutex_);
  if (!reason.empty()) last_stop_reason_ = reason;
  if (current_.get() == end.run) current_.reset();
}

void RobotLoop::writer_main() {
  using Clock = std::chrono::steady_clock;
  std::vector<RunLogRow> batch;
  batch.reserve(1024);
  ActiveRun* batch_run = nullptr;
  auto last_flush = Clock::now();
  auto last_state = Clock::now();
  bool announced_trajectory = false;
  for (;;) {
    const bool loop_done = loop_exited_.load(std::memory_order_acquire);
    RunLogRow row;
    while (samples_.try_pop(row)) {
      if (row.k == 0) {
        // A new run's first sample: the run that the loop published (or the last one, if it
        // already ended within this drain).
        std::lock_guard<std::mutex> lock(runs_mutex_);
        batch_run = current_.get();
        metrics_.reset();
        max_e_live_.store(0.0);
        last_e_live_.store(0.0);
        announced_trajectory = false;
      }
      if (!announced_trajectory && row.phase == control::RunPhase::Trajectory && batch_run) {
        announced_trajectory = true;
        hub_.publish("run", http::run_trajectory_event(batch_run->id));
      }
      batch.push_back(row);
      if (batch.size() >= 500) {
        flush(batch_run, batch, &metrics_);
        last_flush = Clock::now();
      }
    }
    RunEnd end;
    while (ends_.try_pop(end)) {
      // Rows of this run still in the ring were pushed before its end: drain them first.
      while (samples_.try_pop(row)) batch.push_back(row);
      if (end.samples == 0) {
        std::lock_guard<std::mutex> lock(runs_mutex_);
        batch_run = end.run;
        metrics_.reset();
      }
      record_end(end, batch);
      batch_run = nullptr;
    }
    const auto now = Clock::now();
    if (now - last_flush >= std::chrono::milliseconds(100)) {
      flush(batch_run, batch, &metrics_);
      last_flush = now;
    }
    if (now - last_state >= std::chrono::milliseconds(40)) {
      last_state = now;
      const StateSnapshot::Values v = snapshot_.read();
      http::StateEvent st;
      st.t = v[StateSnapshot::T];
      st.mode = v.mode();
      st.q = Vec2(v[StateSnapshot::Q1], v[StateSnapshot::Q2]);
      st.qd = Vec2(v[StateSnapshot::QD1], v[StateSnapshot::QD2]);
      st.u = Vec2(v[StateSnapshot::U1], v[StateSnapshot::U2]);
      st.tool = end_effector(scene_.robot, st.q);
      st.elbow = joint_points(scene_.robot, st.q).elbow;
      st.k = static_cast<std::uint64_t>(v[StateSnapshot::RUN_K]);
      {
        // Under the lock: the writer itself frees an ended run, and only under this lock.
        std::lock_guard<std::mutex> lock(runs_mutex_);
        if (current_) st.run_id = current_->id;
      }
      hub_.publish("state", http::state_event(st));
    }
    if (loop_done && samples_.empty() && ends_.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  flush(batch_run, batch, &metrics_);
}

}  // namespace armop
