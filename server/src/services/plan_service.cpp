// Plans for the operator server (see plan_service.hpp).
#include "plan_service.hpp"

#include <algorithm>

#include "../http/documents.hpp"
#include "armop/model/error.hpp"
#include "armop/server/planning.hpp"
#include "armop/server/simulation.hpp"

namespace armop {

PlanService::PlanService(const Scene& scene, RunStore& store, EventHub& hub, std::size_t max_queued)
    : scene_(scene), store_(store), hub_(hub), max_queued_(max_queued) {
  thread_ = std::thread([this] { planner_main(); });
}

PlanService::~PlanService() { shutdown(); }

void PlanService::shutdown() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    if (running_ != nullptr) running_->cancel.request_stop();
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

StoredPlan PlanService::stored(const std::string& id) const {
  auto p = RunStore::plausible_id(id) ? store_.plan(id) : std::nullopt;
  if (!p) throw Error(ErrorKind::NotFound, "id", "no plan " + id);
  return std::move(*p);
}

std::string PlanService::submit(const PlanSubmission& submission) {
  PlanRequest req = submission.request;
  req.progress = nullptr;
  if (!submission.path_id.empty()) {
    const std::string& p = submission.path_id;
    const auto path = RunStore::plausible_id(p) ? store_.path(p) : std::nullopt;
    if (!path) throw Error(ErrorKind::NotFound, "path_id", "no path " + p);
    req.svg = path->svg;
    req.svg_name = path->name;
    const std::string& c = submission.candidate;
    // Candidates without an SVG id are named "#<n>" (1-based, document order).
    if (c.size() > 1 && c[0] == '#' && c.find_first_not_of("0123456789", 1) == std::string::npos &&
        c.size() < 8) {
      req.path_index = std::stoul(c.substr(1));
    } else if (!c.empty()) {
      req.path_id = c;
    }
  } else if (!submission.candidate.empty()) {
    throw Error(ErrorKind::InvalidRequest, "candidate", "candidate needs path_id");
  }
  validate_plan_request(req);  // 400 before anything is stored
  std::string id;
  {
    // The bound is checked and the plan stored and queued under one lock: two submissions cannot
    // both take the last place, and a refused one leaves no plan row behind.
    std::lock_guard<std::mutex> lock(mutex_);
    if (queue_.size() >= max_queued_) {
      throw Error(ErrorKind::Unavailable, "",
                  "the plan queue is full: " + std::to_string(queue_.size()) +
                      " plans wait for the planner (armop serve --max-queued-plans " +
                      std::to_string(max_queued_) +
                      "); nothing was stored. Try again when one has finished, or cancel one");
    }
    id = store_.insert_plan(submission.path_id, submission.document);
    queue_.push_back(Job{id, std::move(req), {}});
    progress_[id] = 0.0;
  }
  cv_.notify_one();
  hub_.publish("plan", http::plan_event(id, "queued", 0.0));
  return id;
}

void PlanService::planner_main() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      job = std::move(queue_.front());
      queue_.pop_front();
      running_ = &job;
    }
    run(job);
  }
}

void PlanService::run(Job& job) {
  auto progress = [&](const char* status, double p, const http::ErrorReport* error) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      progress_[job.id] = p;
    }
    hub_.publish("plan", http::plan_event(job.id, status, p, error));
  };
  store_.update_plan(job.id, "running", "", "");
  progress("running", 0.0, nullptr);
  try {
    planner::PlanProgress hook;
    hook.cancel = job.cancel.get_token();
    // Progress events at most every 2 %: the adaptive loop may report often.
    double last_reported = 0.0;
    hook.report = [&](double fraction, std::string_view) {
      if (fraction - last_reported >= 0.02 && fraction < 1.0) {
        last_reported = fraction;
        progress("running", fraction, nullptr);
      }
    };
    job.request.progress = &hook;
    std::string result;
    std::shared_ptr<const Trajectory> trajectory;
    if (job.request.auto_plan) {
      const planner::AutoPlannedTrajectory planned = plan_auto(scene_, job.request);
      result = http::plan_result(planned, scene_);
      trajectory = std::make_shared<const Trajectory>(planned.planned.trajectory);
    } else {
      const planner::PlannedTrajectory planned = ::armop::plan(scene_, job.request);
      result = http::plan_result(planned, scene_, job.request.svg.has_value());
      trajectory = std::make_shared<const Trajectory>(planned.trajectory);
    }
    store_.update_plan(job.id, "done", result, to_trajectory_csv(*trajectory, scene_.robot));
    keep(job.id, std::move(trajectory));
    progress("done", 1.0, nullptr);
  } catch (const std::exception& e) {
    const http::ErrorReport err = http::error_report(e, "planning");
    const auto* typed = dynamic_cast<const Error*>(&e);
    const char* status =
        typed != nullptr && typed->kind() == ErrorKind::Cancelled ? "cancelled" : "failed";
    store_.update_plan(job.id, status, http::plan_failure(err), "");
    progress(status, 1.0, &err);
  }
  job.request.progress = nullptr;
  std::lock_guard<std::mutex> lock(mutex_);
  running_ = nullptr;
}

void PlanService::keep(const std::string& id, std::shared_ptr<const Trajectory> trajectory) const {
  std::lock_guard<std::mutex> lock(mutex_);
  kept_.remove_if([&](const auto& e) { return e.first == id; });
  kept_.emplace_back(id, std::move(trajectory));
  while (kept_.size() > kKeptTrajectories) kept_.pop_front();
}

std::shared_ptr<const Trajectory> PlanService::trajectory(const std::string& id) const {
  if (!RunStore::plausible_id(id)) throw Error(ErrorKind::NotFound, "plan_id", "no plan " + id);
  const auto plan = store_.plan(id);  // the store says whether it still exists and is done
  if (!plan) throw Error(ErrorKind::NotFound, "plan_id", "no plan " + id);
  if (plan->status != "done") {
    throw Error(ErrorKind::Conflict, "plan_id",
                "plan " + id + " is " + plan->status + ", not done: it cannot be run");
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [kept_id, traj] : kept_) {
      if (kept_id == id) return traj;
    }
  }
  // Planned before this server started (or long ago): read once from the store.
  std::shared_ptr<const Trajectory> traj;
  try {
    traj = std::make_shared<const Trajectory>(
        parse_trajectory_csv(plan->trajectory_csv, "plan " + id));
  } catch (const std::exception& e) {
    throw Error(ErrorKind::Io, "plan_id",
                std::string("the stored plan is unreadable: ") + e.what());
  }
  keep(id, traj);
  return traj;
}

PlanRecord PlanService::plan(const std::string& id) const {
  PlanRecord r;
  r.stored = stored(id);
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = progress_.find(id);
  r.progress = r.stored.status == "done" || r.stored.status == "failed"
                   ? 1.0
                   : (it != progress_.end() ? it->second : 0.0);
  return r;
}

std::vector<StoredPlan> PlanService::plans() const { return store_.plans(); }

std::string PlanService::csv(const std::string& id) const {
  const StoredPlan p = stored(id);
  if (p.status != "done") {
    throw Error(ErrorKind::Conflict, "id", "plan " + id + " is " + p.status + ", not done");
  }
  return p.trajectory_csv;
}

void PlanService::cancel(const std::string& id) {
  const StoredPlan p = stored(id);
  std::lock_guard<std::mutex> lock(mutex_);
  if (running_ != nullptr && running_->id == id) {
    running_->cancel.request_stop();  // the planner stops at its next progress report
    return;
  }
  const auto it =
      std::find_if(queue_.begin(), queue_.end(), [&](const Job& j) { return j.id == id; });
  if (it == queue_.end()) {
    throw Error(
        ErrorKind::Conflict, "id",
        "plan " + id + " is " + p.status + ": only a queued or running plan can be cancelled");
  }
  queue_.erase(it);
  store_.update_plan(id, "cancelled", "", "");
  hub_.publish("plan", http::plan_event(id, "cancelled", 1.0));
}

void PlanService::remove(const std::string& id) {
  const StoredPlan p = stored(id);
  if (p.status == "queued" || p.status == "running") {
    throw Error(ErrorKind::Conflict, "id", "plan " + id + " is " + p.status);
  }
  store_.delete_plan(id);
  std::lock_guard<std::mutex> lock(mutex_);
  kept_.remove_if([&](const auto& e) { return e.first == id; });
}

}  // namespace armop
