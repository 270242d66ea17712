#pragma once
// `armop run` and `armop emulate` as library calls. A run takes one trajectory through the one
// LoopRunner on any backend: the simulated plant in-process, PowerCube modules emulated on the
// in-process virtual bus, a real SocketCAN interface, or a socketcand server (another machine, or
// `armop emulate`). The run ends with the scene's safe-stop policy (ramp or hold, then halt) on a
// stop request, a fault, lost feedback, a deadline-miss streak, a joint limit ahead or the end of
// the trajectory; a watchdog thread halts the modules if the loop stops ticking.
#include <functional>
#include <memory>
#include <stop_token>
#include <string>
#include <vector>

#include "armop/control/run_log.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/hardware/powercube_driver.hpp"
#include "armop/server/scene.hpp"
#include "armop/server/simulation.hpp"

namespace armop {

/// The robot a loop drives, as `--backend` names it: the simulated plant in-process, or a
/// PowerCube arm on a CAN backend (the in-process emulator, SocketCAN, socketcand) whose modules
/// have been discovered, checked, set up and homed and rest halted (brakes on).
struct BackendParts {
  hardware::BackendSpec spec;
  std::unique_ptr<control::SimulatedRobot> sim;
  std::unique_ptr<control::LoopClock> sim_clock;
  std::unique_ptr<hardware::HardwareBackend> hw;
  control::RobotBackend* robot = nullptr;
  const control::GroundTruth* truth = nullptr;
  control::LoopClock* clock = nullptr;
  std::string description;
};

struct BackendOptions {
  double dt = 0.02;               ///< the loop's period [s]
  Vec2 start_pose = Vec2::Zero();  ///< where an emulated arm rests at start [rad]
  bool virtual_time = false;       ///< sim and emulated: simulated time instead of the wall clock
  bool paced = false;              ///< emulated, virtual_time: paced by the wall clock (PacedTime)
  std::vector<hardware::FaultSpec> faults;  ///< emulated only: faults to inject
};

/// `--fault` texts for the backend `spec`: InvalidRequest "fault" (armop::Error) for faults on a
/// backend other than emulated, or what FaultSpec::parse throws for a malformed one.
std::vector<hardware::FaultSpec> parse_faults(const hardware::BackendSpec& spec,
                                              const std::vector<std::string>& faults);

/// The camera a run on `backend` may close its loop through: the synthetic camera rendering the
/// simulated plant or the emulated modules' plant; none on the other CAN backends.
struct SessionCamera;
SessionCamera session_camera(BackendParts& backend);
/// Builds the backend of `spec`; throws what the driver's start throws.
BackendParts make_backend(const Scene& scene, const hardware::BackendSpec& spec,
                          const BackendOptions& options);

struct RunRequest : ControllerChoice {
  std::string backend = "sim";  ///< sim | emulated | socketcan:IF | socketcand:HOST:PORT[:IF]
  bool virtual_time = false;    ///< sim and emulated: simulated time, as fast as the CPU allows
  std::vector<std::string> faults;  ///< emulated: faults to inject (hardware::FaultSpec text)
  std::stop_token stop;             ///< requests a safe stop
  /// Called about twice a second from another thread with the live status line.
  std::function<void(const std::string&)> on_status;
};

struct RunResult {
  std::string controller;  ///< what ran
  std::string backend;     ///< the backend in words
  control::RunSummary summary;
  std::string outcome;  ///< completed | stopped | faulted
  std::string reason;   ///< why it ended early ("" when completed)
  std::vector<control::RunLogRow> log;
  double dt = 0.0;
  bool approach = false;  ///< an approach move came first (the arm was not at the start)
  std::vector<std::string> warnings;
  std::vector<std::string> notes;  ///< backend notes (scheduling, bitrate, module states)
  hardware::IoStats io;            ///< CAN backends
};

/// Throws armop::Error: InvalidRequest for a bad request (exit 2), Io / Conflict / InvalidInput
/// when the backend cannot be reached or set up (exit 1). A run that starts returns its result,
/// whether it completed, stopped or faulted.
RunResult run_on_backend(const Scene& scene, const Trajectory& planned, const RunRequest& req);

/// One line: backend, outcome, error figures, I/O share.
std::string run_summary(const RunResult& result);

}  // namespace armop
