#pragma once
// Plans for the operator server: submissions are checked and stored, then planned one at a time
// on a planning thread (progress and plan events, cancellable). A done plan's trajectory is kept
// typed for the runs that execute it; its CSV in the store is what GET .../trajectory.csv serves.
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <stop_token>
#include <string>
#include <thread>
#include <vector>

#include "armop/model/trajectory.hpp"
#include "armop/server/event_hub.hpp"
#include "armop/server/operator.hpp"
#include "armop/server/run_store.hpp"
#include "armop/server/scene.hpp"

namespace armop {

class PlanService {
 public:
  /// Starts the planning thread. At most `max_queued` plans wait behind the one being planned.
  PlanService(const Scene& scene, RunStore& store, EventHub& hub, std::size_t max_queued);
  /// shutdown().
  ~PlanService();
  PlanService(const PlanService&) = delete;
  PlanService& operator=(const PlanService&) = delete;

  /// Cancels the plan being made, drops the queue, joins the thread. Idempotent.
  void shutdown();

  /// Checks the request (InvalidRequest naming the field; NotFound for an unknown path), reads
  /// the path's drawing, stores the plan and queues it. Unavailable, storing nothing, while
  /// `max_queued` plans wait.
  std::string submit(const PlanSubmission& submission);
  PlanRecord plan(const std::string& id) const;  ///< NotFound
  std::vector<StoredPlan> plans() const;
  std::string csv(const std::string& id) const;  ///< NotFound, Conflict when not done
  /// A queued or running plan; Conflict for any other.
  void cancel(const std::string& id);
  /// Conflict while it is queued or running.
  void remove(const std::string& id);
  /// A done plan's trajectory: NotFound, Conflict (not done), Io (the stored plan unreadable).
  std::shared_ptr<const Trajectory> trajectory(const std::string& id) const;

 private:
  struct Job {
    std::string id;
    PlanRequest request;  // with the drawing
    std::stop_source cancel;
  };
  void planner_main();
  void run(Job& job);
  StoredPlan stored(const std::string& id) const;  // NotFound
  void keep(const std::string& id, std::shared_ptr<const Trajectory> trajectory) const;

  const Scene& scene_;
  RunStore& store_;
  EventHub& hub_;
  const std::size_t max_queued_;

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Job> queue_;
  std::map<std::string, double> progress_;
  Job* running_ = nullptr;  // the job on the planner thread
  bool stopping_ = false;
  // The trajectories of recent done plans, typed (newest last; a plan beyond is read from the
  // store again): a run starts from these, not from re-parsed CSV text.
  static constexpr std::size_t kKeptTrajectories = 16;
  mutable std::list<std::pair<std::string, std::shared_ptr<const Trajectory>>> kept_;
  std::thread thread_;
};

}  // namespace armop
