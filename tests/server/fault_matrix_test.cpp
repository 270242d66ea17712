// Issue 13, "Faults": every fault against a live run, on the simulated plant and on the PowerCube
// modules emulated on the virtual CAN bus, one table row per fault x backend where it applies.
// Each row runs the scene's MPC (scenes/powercube-2dof) through the one LoopRunner on simulated
// time (SimulatedClock; the emulated bus on ManualTime), tick by tick, injects its fault a
// while into the run and asserts
//   * the outcome and the stop reason,
//   * the time to stop, in ticks of the simulated clock: a fault halts the modules in the tick
//     that detected it (0 ticks), a policy stop (deadline-miss streak, joint limit ahead, QP
//     fallback streak) starts its ramp in the next tick (1) and halts after the scene's ramp,
//   * that nothing but the stop sequence reached the robot afterwards: the backend calls (a
//     recording decorator) and, on the emulated modules, the frames the emulator received (its
//     ReceivedFrame ring): after a fault only HALT and GET STATE; during a ramp only the reads,
//     current commands that never grow in magnitude and the watchdog refresh, then HALT.
// The matrix printed as a table goes into the README ("Reliability"). The server-level rows
// (kill -9 mid-run and a restart; the disk full while logging) are at the end of this file.
// Eigen before httplib: <resolv.h> (through httplib) defines _res, a parameter name in Eigen.
#include "armop/control/camera_faults.hpp"

#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstring>
#include <iterator>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "armop/control/camera_faults.hpp"
#include "armop/control/camera_feedback.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/mpc.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/hardware/powercube_protocol.hpp"
#include "armop/server/hardware_run.hpp"
#include "armop/server/scene.hpp"
#include "armop/server/vision_feedback.hpp"
#include "cli_runner.hpp"
#include "http_client.hpp"
#include "serve_process.hpp"
#include "test_trajectories.hpp"

namespace armop::test {
namespace {

namespace pc = hardware::pcube;
using control::LoopStatus;

enum class Backend { Sim, Emulated };
const char* to_string(Backend b) { return b == Backend::Sim ? "sim" : "emulated"; }

enum class Fault {
  CanLost,
  CanLate,
  CanCorrupt,
  ModuleErrorBits,
  BusOff,
  ModuleGone,
  CameraFramesDropped,
  MarkerOccluded,
  AllMarkersLost,
  CameraFrozen,
  QpInfeasible,
  QpIterationLimit,
  DeadlineMisses,
  JointLimitAhead,
};

struct Row {
  std::string name;
  Backend backend;
  Fault fault;
  LoopStatus status;
  std::string reason;  // expected in the stop reason
  std::string emulator_fault = "";  // FaultSpec text (emulated CAN faults), fired kFaultAt into the run
};

constexpr double kDt = 0.02;
constexpr double kFaultAt = 0.6;  // [s] into the run
const std::uint64_t kFaultTick = static_cast<std::uint64_t>(std::lround(kFaultAt / kDt));

Scene the_scene() { return load_scene(std::string(ARMOP_SOURCE_DIR) + "/scenes/powercube-2dof/scene.yaml"); }

// What reached the robot, call by call, with the tick it happened in.
class Recording final : public control::RobotBackend {
 public:
  enum class Kind { Read, Apply, SafeStop };
  struct Call {
    Kind kind;
    std::uint64_t tick;
    Vec2 u;
    bool ok;
    control::JointState meas;  // what a read returned
  };
  explicit Recording(control::RobotBackend& inner) : inner_(inner) { calls.reserve(4096); }
  control::RobotStatus read_state(control::JointState& out) override {
    const control::RobotStatus s = inner_.read_state(out);
    calls.push_back({Kind::Read, tick, Vec2::Zero(), s == control::RobotStatus::Ok, out});
    return s;
  }
  control::RobotStatus apply_currents(const Vec2& u) override {
    const control::RobotStatus s = inner_.apply_currents(u);
    calls.push_back({Kind::Apply, tick, u, s == control::RobotStatus::Ok, {}});
    return s;
  }
  void safe_stop() override {
    inner_.safe_stop();
    calls.push_back({Kind::SafeStop, tick, Vec2::Zero(), true, {}});
  }
  control::RobotStatus release() override { return inner_.release(); }
  const char* fault_reason() const override { return inner_.fault_reason(); }

  std::uint64_t tick = 0;
  std::vector<Call> calls;

 private:
  control::RobotBackend& inner_;
};

class NullSink final : public control::SampleSink {
 public:
  bool on_sample(const control::RunLogRow&) override {
    ++rows;
    return true;
  }
  std::size_t rows = 0;
};

// The simulated bus time as a "plant" for StarvedClock: a starved loop's stall passes on the bus.
struct BusStall {
  hardware::BusTime& time;
  void advance(double dt) { time.sleep_until(time.now() + dt); }
};

struct Outcome {
  LoopStatus status = LoopStatus::Running;
  std::string reason;
  std::uint64_t detected = 0, halted = 0;
  int ticks_to_stop_sequence = -1;  // detection -> first stop action (halt or ramp command)
};

class FaultMatrix : public ::testing::TestWithParam<Row> {
 protected:
  static void SetUpTestSuite() { std::printf("| fault | backend | outcome | stop reason | ticks fault -> detection | ticks detection -> stop | ticks detection -> halt |\n"); }
};

// The scene's MPC, or the variant a QP row needs.
control::MpcConfig mpc_for(const Scene& scene, Fault f, bool camera) {
  control::MpcConfig cfg = scene.control.mpc;
  if (camera) cfg.estimator = control::camera_estimator(cfg.estimator);
  if (f == Fault::QpIterationLimit) {
    // A pathological pairing: a reference whose currents lie beyond the input box (the arm is
    // asked to hold itself up with 0.3 A) keeps every input constraint active, and a solver
    // allowed one working-set change cannot add them all.
    cfg.input_limit = Vec2(0.3, 0.3);
    cfg.qp_max_iterations = 1;
  }
  return cfg;
}

TEST_P(FaultMatrix, EndsInASafeStopWithTheReasonAndOnlyTheStopSequenceFollows) {
  const Row& row = GetParam();
  Scene scene = the_scene();
  const RobotParams& model = scene.robot;
  control::SafeStopPolicy policy = scene.safe_stop.policy;  // ramp 0.1 s, streaks of 5, 1 deg
  // SimulatedClock's now() is the CPU's clock (step times are real): on the simulated plant a
  // deadline miss is real CPU time (rendering camera frames on a loaded machine takes more than
  // a period), not simulated time. Only the starved-loop row counts them there; its misses come
  // from the starved clock's simulated lateness. The emulated bus's clock is simulated time.
  if (row.backend == Backend::Sim && row.fault != Fault::DeadlineMisses) policy.max_missed_deadlines = 0;

  // Where the arm goes: a 2 s move, or towards beta's +160 deg limit for the joint-limit row.
  Vec2 q0(0.3, -0.6), q1(0.5, -0.5);
  if (row.fault == Fault::JointLimitAhead) {
    q0 = Vec2(0.3, 2.55);
    q1 = Vec2(0.3, 2.95);  // beyond q_max = 2.793 rad
  }
  const Trajectory traj = quintic_move(model, q0, q1, 2.0, kDt, 0.5);
  RobotParams mpc_model = model;
  if (row.fault == Fault::QpInfeasible) {
    // A pathological pairing from the run's first sample on: the MPC's joint box (eq. 26) ends
    // 3 deg behind where the arm stands, so no input brings the predicted angles inside it.
    mpc_model.q_max[1] = q0[1] - 0.05;
  }
  const bool camera = row.fault == Fault::CameraFramesDropped || row.fault == Fault::MarkerOccluded ||
                      row.fault == Fault::AllMarkersLost || row.fault == Fault::CameraFrozen;
  if (row.fault == Fault::MarkerOccluded || row.fault == Fault::AllMarkersLost) {
    if (!scene.camera) scene.camera = CameraSettings{};
    vision::Occlusion occ;
    occ.from = kFaultAt;
    if (row.fault == Fault::MarkerOccluded) {
      occ.marker = 1;  // the elbow marker
    } else {
      const auto& in = scene.camera->setup.model.intrinsics;
      occ.rect = Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(in.width, in.height));
    }
    scene.camera->setup.synthetic.occlusion = occ;
  }

  // The backend.
  std::unique_ptr<control::SimulatedRobot> plant;
  std::unique_ptr<control::LoopClock> sim_clock;
  VisionFeedback vision;
  std::unique_ptr<control::FaultyCamera> faulty;
  std::unique_ptr<control::CameraFeedback> camera_backend;
  BackendParts hw;
  control::RobotBackend* robot = nullptr;
  const control::GroundTruth* truth = nullptr;
  control::LoopClock* clock = nullptr;
  hardware::PowerCubeEmulator* emulator = nullptr;
  std::unique_ptr<BusStall> stall;
  if (row.backend == Backend::Sim) {
    plant = std::make_unique<control::SimulatedRobot>(model, scene.plant);
    Vec4 x0;
    x0 << q0 + scene.plant.joint_offsets, Vec2::Zero();
    plant->reset(x0, 0.0);
    robot = plant.get();
    truth = plant.get();
    if (camera) {
      vision = make_vision_feedback(scene, *plant, control::FeedbackMode::Vision, kDt);
      control::CameraFault cf;
      cf.after = kFaultAt;
      cf.kind = row.fault == Fault::CameraFrozen ? control::CameraFault::Kind::Freeze
                                                 : control::CameraFault::Kind::Drop;
      // Occlusion rows: the decorator never fires (a fault time far away), the scene occludes.
      if (row.fault == Fault::MarkerOccluded || row.fault == Fault::AllMarkersLost) cf.after = 1e9;
      faulty = std::make_unique<control::FaultyCamera>(*vision.camera, cf);
      camera_backend =
          std::make_unique<control::CameraFeedback>(*plant, *faulty, vision.backend->config());
      camera_backend->restart();
      robot = camera_backend.get();
      truth = camera_backend.get();
      sim_clock = std::make_unique<control::SimulatedClock>(*camera_backend, kDt);
    } else {
      sim_clock = std::make_unique<control::SimulatedClock>(*plant, kDt);
    }
    clock = sim_clock.get();
  } else {
    BackendOptions o;
    o.dt = kDt;
    o.start_pose = q0;
    o.virtual_time = true;
    hw = make_backend(scene, hardware::BackendSpec::parse("emulated"), o);
    ASSERT_EQ(hw.robot->release(), control::RobotStatus::Ok) << hw.robot->fault_reason();
    robot = hw.robot;
    truth = hw.truth;
    clock = hw.clock;
    emulator = hw.hw->emulator();
    if (!row.emulator_fault.empty()) {
      hardware::FaultSpec f = hardware::FaultSpec::parse(row.emulator_fault);
      f.after_time = hw.hw->bus()->time().now() + kFaultAt;  // counted from the emulator's start
      emulator->add_fault(f);
    }
    stall = std::make_unique<BusStall>(BusStall{hw.hw->bus()->time()});
    if (camera) {
      // The camera renders the emulated modules' plant; the loop reads and commands the modules
      // through it (as armop run --backend emulated --feedback vision).
      const control::CameraEncoders modules{&hw.hw->driver(), emulator->start_time()};
      vision = make_vision_feedback(scene, *hw.hw->plant(), control::FeedbackMode::Vision, kDt,
                                    false, modules);
      control::CameraFault cf;
      cf.after = hw.hw->plant()->time() + kFaultAt;  // the plant's clock ran through the setup
      faulty = std::make_unique<control::FaultyCamera>(*vision.camera, cf);
      camera_backend = std::make_unique<control::CameraFeedback>(
          *hw.hw->plant(), *faulty, vision.backend->config(), modules);
      hw.hw->bus()->locked([&] { emulator->set_integrator(camera_backend.get()); });
      camera_backend->restart();
      robot = camera_backend.get();
    }
  }
  std::unique_ptr<control::StarvedClock> starved;
  if (row.fault == Fault::DeadlineMisses) {
    // A deliberately starved loop: from the fault's tick on every wake-up is 1.5 periods late.
    if (row.backend == Backend::Sim) {
      starved = std::make_unique<control::StarvedClock>(*clock, kFaultTick, 1.5 * kDt, *plant);
    } else {
      starved = std::make_unique<control::StarvedClock>(*clock, kFaultTick, 1.5 * kDt, *stall);
    }
    clock = starved.get();
  }

  Recording rec(*robot);
  NullSink sink;
  control::MpcController mpc(mpc_model, traj, mpc_for(scene, row.fault, camera));
  control::RunProgram program;
  program.segments.push_back(control::RunSegment::lending(control::RunPhase::Trajectory, traj, mpc));
  control::LoopRunner runner(model, rec, truth, *clock, sink);
  policy.stop_at_end = false;
  runner.set_safe_stop(policy);
  runner.begin(program);
  std::vector<long> frames_at_tick;  // emulator frames received before each tick
  LoopStatus status = LoopStatus::Running;
  while (status == LoopStatus::Running && runner.active()) {
    rec.tick = runner.next_tick();
    frames_at_tick.push_back(emulator != nullptr ? emulator->frames_received() : 0);
    status = runner.tick(nullptr, {});
  }

  Outcome out;
  out.status = status;
  out.reason = runner.stop_reason();
  out.detected = runner.stop_detected_tick();
  out.halted = runner.halt_tick();
  EXPECT_EQ(status, row.status) << out.reason;
  EXPECT_NE(out.reason.find(row.reason), std::string::npos) << "stop reason: " << out.reason;
  ASSERT_NE(out.detected, UINT64_MAX) << "no stop was detected";
  ASSERT_NE(out.halted, UINT64_MAX) << "the robot was never halted";
  // Not before the fault (the run was healthy until then), and soon after it. The QP rows'
  // pathological settings act from the first sample: their streak ends in its 5th tick.
  const bool qp = row.fault == Fault::QpInfeasible || row.fault == Fault::QpIterationLimit;
  if (qp) {
    EXPECT_GE(out.detected, static_cast<std::uint64_t>(policy.max_fallbacks - 1));
  } else if (row.fault == Fault::JointLimitAhead) {
    // Where the arm was when the stop was detected: one period from the limit's margin.
    const control::JointState* m = nullptr;
    for (const auto& c : rec.calls) {
      if (c.kind == Recording::Kind::Read && c.tick == out.detected) m = &c.meas;
    }
    ASSERT_NE(m, nullptr);
    EXPECT_GT(m->q[1] + m->qd[1] * (m->age + kDt), model.q_max[1] - policy.joint_limit_margin - 1e-9);
    EXPECT_LT(m->q[1], model.q_max[1]) << "the limit was crossed";
  } else {
    EXPECT_GE(out.detected + 1, kFaultTick) << "detected before the fault";
    EXPECT_LE(out.detected, kFaultTick + 20) << "detected late";
  }

  // The calls after detection: the stop sequence only.
  const std::uint64_t D = out.detected;
  std::size_t first_after = rec.calls.size();
  for (std::size_t i = 0; i < rec.calls.size(); ++i) {
    if (rec.calls[i].tick > D || (rec.calls[i].tick == D && !rec.calls[i].ok)) {
      first_after = i;
      break;
    }
  }
  const int ramp_ticks = static_cast<int>(std::ceil(policy.duration / kDt - 1e-9));
  ASSERT_FALSE(rec.calls.empty());
  EXPECT_EQ(rec.calls.back().kind, Recording::Kind::SafeStop) << "the last call must be the halt";
  int safe_stops = 0;
  for (const auto& c : rec.calls) safe_stops += c.kind == Recording::Kind::SafeStop ? 1 : 0;
  EXPECT_EQ(safe_stops, 1);
  if (out.halted == D) {
    // A fault: halted in the tick that detected it; nothing but the halt after the failing call.
    out.ticks_to_stop_sequence = 0;
    for (std::size_t i = first_after; i < rec.calls.size(); ++i) {
      if (rec.calls[i].kind == Recording::Kind::SafeStop) continue;
      if (i > first_after) ADD_FAILURE() << "a backend call after the fault other than the halt";
    }
  } else {
    // A policy stop: the ramp from the next tick on, then the halt.
    Vec2 last_u = Vec2::Zero();
    for (const auto& c : rec.calls) {
      if (c.kind == Recording::Kind::Apply && c.tick <= D) last_u = c.u;
    }
    int first_stop_tick = -1;
    for (std::size_t i = 0; i < rec.calls.size(); ++i) {
      const auto& c = rec.calls[i];
      if (c.tick <= D || c.kind != Recording::Kind::Apply) continue;
      if (first_stop_tick < 0) first_stop_tick = static_cast<int>(c.tick);
      for (int j = 0; j < 2; ++j) {
        EXPECT_LE(std::abs(c.u[j]), std::abs(last_u[j]) + 1e-12) << "a ramp command grew, tick " << c.tick;
        EXPECT_GE(c.u[j] * last_u[j], 0.0) << "a ramp command changed sign, tick " << c.tick;
      }
      last_u = c.u;
    }
    out.ticks_to_stop_sequence = first_stop_tick < 0 ? static_cast<int>(out.halted - D)
                                                     : static_cast<int>(first_stop_tick - static_cast<int>(D));
    EXPECT_LE(out.halted - D, static_cast<std::uint64_t>(ramp_ticks) + 1) << "the ramp took too long";
  }
  EXPECT_LE(out.ticks_to_stop_sequence, 1) << "more than one control period from detection to the stop";

  if (emulator != nullptr) {
    // What reached the modules from the tick of detection on.
    const long from = row.fault == Fault::BusOff ? emulator->fault_frame(0)
                                                 : frames_at_tick[static_cast<std::size_t>(D)];
    bool halted = false;
    int before_halt = 0;
    float last_amps[2] = {1e9F, 1e9F};
    for (const hardware::ReceivedFrame& r : emulator->received()) {
      if (r.index < from) continue;
      const hardware::CanFrame& f = r.frame;
      const int put = pc::module_of(f, pc::kPutBase), get = pc::module_of(f, pc::kGetBase);
      const bool halt = put != 0 && f.dlc == 1 && f.data[0] == pc::cmd::kHalt;
      const bool state_get = get != 0 && f.data[1] == pc::par::kState;
      const bool cycle_get = get != 0 && (f.data[1] == pc::par::kPosStateDio || f.data[1] == pc::par::kVelocity);
      const bool watchdog = f.ident() == pc::kBroadcastId && f.data[0] == pc::cmd::kWatchdog;
      const bool current = put != 0 && f.data[0] == pc::cmd::kSetMove;
      if (row.fault == Fault::BusOff) {
        // Nothing reaches the modules on a bus that is off (their own watchdog halts them).
        ADD_FAILURE() << "frame 0x" << std::hex << f.ident() << " reached the modules after bus-off";
        continue;
      }
      if (halt) halted = true;
      if (halted) {
        EXPECT_TRUE(halt || state_get) << "frame 0x" << std::hex << f.ident() << " after the halt";
        continue;
      }
      ++before_halt;
      if (out.halted == D) continue;  // a fault's own cycle: checked by the count below
      EXPECT_TRUE(cycle_get || watchdog || current) << "frame 0x" << std::hex << f.ident() << " during the ramp";
      if (current && r.index >= frames_at_tick[std::min(frames_at_tick.size() - 1, static_cast<std::size_t>(D + 1))]) {
        const int m = put == hw.hw->driver().modules()[0].id ? 0 : 1;
        const float amps = std::abs(pc::read_f32(f, 2));
        EXPECT_LE(amps, last_amps[m] + 1e-6F) << "a ramp current grew";
        last_amps[m] = amps;
      }
    }
    if (row.fault != Fault::BusOff) {
      EXPECT_TRUE(halted) << "no HALT reached the modules";
    }
    // A fault's cycle: at most that cycle's own frames (3 per module and the watchdog) came first.
    if (out.halted == D) {
      EXPECT_LE(before_halt, 7);
    }
    // And the arm is on its brakes.
    hw.hw->bus()->time().sleep_until(hw.hw->bus()->time().now() + 0.2);
    hw.hw->bus()->pump();
    if (emulator->plant().braked() == false) ADD_FAILURE() << "the emulated arm is not braked";
  } else {
    EXPECT_TRUE(plant->braked());
  }
  // Injected a while into the run (CAN, camera, starved loop): how long until the loop saw it.
  const bool timed = !qp && row.fault != Fault::JointLimitAhead;
  const std::string to_detect =
      timed ? std::to_string(static_cast<long long>(D) - static_cast<long long>(kFaultTick)) : "-";
  std::printf("| %s | %s | %s | %s | %s | %d | %llu |\n", row.name.c_str(), to_string(row.backend),
              control::to_string(status), out.reason.c_str(), to_detect.c_str(),
              out.ticks_to_stop_sequence, static_cast<unsigned long long>(out.halted - D));
}

std::vector<Row> rows() {
  std::vector<Row> r;
  const LoopStatus F = LoopStatus::Faulted, S = LoopStatus::Stopped;
  // CAN faults: the emulated modules only (the simulated plant has no bus).
  r.push_back({"CanAnswerLost", Backend::Emulated, Fault::CanLost, F, "module 2: no answer", "drop,module=2"});
  r.push_back({"CanAnswerLate", Backend::Emulated, Fault::CanLate, F, "module 1: no answer", "delay=20ms,module=1"});
  r.push_back({"CanAnswerCorrupted", Backend::Emulated, Fault::CanCorrupt, F, "module 1: malformed answer", "corrupt,module=1"});
  r.push_back({"ModuleErrorBits", Backend::Emulated, Fault::ModuleErrorBits, F, "module 2: following error", "following-error,module=2"});
  r.push_back({"BusOff", Backend::Emulated, Fault::BusOff, F, "bus-off", "bus-off"});
  r.push_back({"ModuleDisappears", Backend::Emulated, Fault::ModuleGone, F, "module 1: no answer", "silent,module=1"});
  // Camera faults: camera feedback runs on the simulated plant.
  r.push_back({"CameraFramesDropped", Backend::Sim, Fault::CameraFramesDropped, F, "frame dropped"});
  r.push_back({"MarkerOccluded", Backend::Sim, Fault::MarkerOccluded, F, "camera: blind"});
  r.push_back({"AllMarkersLost", Backend::Sim, Fault::AllMarkersLost, F, "camera: blind"});
  r.push_back({"CameraFrozen", Backend::Sim, Fault::CameraFrozen, F, "camera frozen (no new frame)"});
  // A camera that stops delivering while the loop runs through the emulated modules.
  r.push_back({"CameraFramesDroppedEmulated", Backend::Emulated, Fault::CameraFramesDropped, F, "frame dropped"});
  for (Backend b : {Backend::Sim, Backend::Emulated}) {
    const std::string s = b == Backend::Sim ? "Sim" : "Emulated";
    r.push_back({"QpInfeasible" + s, b, Fault::QpInfeasible, S, "the QP was infeasible"});
    r.push_back({"QpIterationLimit" + s, b, Fault::QpIterationLimit, S, "the QP hit its iteration limit"});
    r.push_back({"DeadlineMisses" + s, b, Fault::DeadlineMisses, S, "deadline-miss streak"});
    r.push_back({"JointLimitAhead" + s, b, Fault::JointLimitAhead, S, "a joint limit is about to be crossed"});
  }
  return r;
}

INSTANTIATE_TEST_SUITE_P(EveryFault, FaultMatrix, ::testing::ValuesIn(rows()),
                         [](const ::testing::TestParamInfo<Row>& info) { return info.param.name; });

// The modules' own watchdog (100 ms) must not fire for one late loop wake-up of 45 ms: the driver
// refreshes it at most watchdog_refresh (40 ms) apart. It used to wait for the first cycle after
// 40 ms had passed, i.e. up to 60 ms at 20 ms with a little jitter, leaving 40 ms for a late tick
// (the cause of HttpHardware's fault tests failing with "communication error (watchdog)" under load).
TEST(ModuleWatchdogRefresh, ComesAtMostWatchdogRefreshApartSoALateTickDoesNotTripTheModules) {
  Scene scene = the_scene();
  for (int phase = 0; phase < 3; ++phase) {
    BackendOptions o;
    o.dt = kDt;
    o.start_pose = Vec2(0.3, -0.6);
    o.virtual_time = true;
    BackendParts b = make_backend(scene, hardware::BackendSpec::parse("emulated"), o);
    hardware::PowerCubeDriver& d = b.hw->driver();
    hardware::BusTime& time = b.hw->bus()->time();
    ASSERT_EQ(d.release(), control::RobotStatus::Ok);
    const long from = b.hw->emulator()->frames_received();
    control::JointState js;
    double t = time.now();
    for (int k = 0; k < 40; ++k) {
      // Wake-ups jitter by +-0.5 ms around the 20 ms period; one comes 45 ms late.
      t += kDt + (k % 2 == 0 ? 5e-4 : -5e-4) + (k == 20 + phase ? 0.045 : 0.0);
      time.sleep_until(t);
      ASSERT_EQ(d.read_state(js), control::RobotStatus::Ok) << "phase " << phase << ", cycle " << k << ": " << d.fault_reason();
      ASSERT_EQ(d.apply_currents(Vec2(0.3, 0.1)), control::RobotStatus::Ok) << d.fault_reason();
    }
    // The refreshes that reached the modules: never more than 40 ms apart in regular cycles.
    double last = -1.0, max_gap = 0.0;
    for (const hardware::ReceivedFrame& r : b.hw->emulator()->received()) {
      if (r.index < from || r.frame.ident() != pc::kBroadcastId || r.frame.data[0] != pc::cmd::kWatchdog) continue;
      if (last >= 0.0 && !(r.frame.t - last > 0.06)) max_gap = std::max(max_gap, r.frame.t - last);
      last = r.frame.t;
    }
    EXPECT_LE(max_gap, scene.hardware.watchdog_refresh + 1e-3) << "phase " << phase;
  }
}

// --- the server rows ----------------------------------------------------------------------------
// `armop serve` on the simulated plant over real HTTP on loopback. Waits are generous bounds that
// only keep a broken server from hanging the suite; nothing asserts how fast anything is.

namespace srv {

using nlohmann::json;
using namespace std::chrono_literals;

struct Client {
  int port;
  httplib::Headers op;
  httplib::Client http() const { return loopback_client(port); }
  json get(const std::string& path) const {
    auto r = http().Get(path, op);
    return r && r->status == 200 ? body_of(r) : json();
  }
  std::string plan(double duration) const {
    const json req{{"from", {0.6, 0.2}}, {"to", {0.0, 1.0636}}, {"duration", duration}};
    auto r = http().Post("/api/plans", op, req.dump(), "application/json");
    if (!r || r->status != 202) return "";
    const std::string id = body_of(r).value("id", "");
    for (int i = 0; i < 1200; ++i) {
      const std::string st = get("/api/plans/" + id).value("status", "");
      if (st == "done") return id;
      if (st != "queued" && st != "running") return "";
      std::this_thread::sleep_for(100ms);
    }
    return "";
  }
  std::string start_run(const std::string& plan_id) const {
    auto r = http().Post("/api/runs", op, json{{"plan_id", plan_id}}.dump(), "application/json");
    return r && r->status == 201 ? body_of(r).value("id", "") : "";
  }
  // The run's live sample index once it is at least `k` (or -1 when the run ended first).
  long wait_for_k(long k) const {
    for (int i = 0; i < 2400; ++i) {
      const json st = get("/api/status");
      if (st.contains("run") && st["run"].is_object()) {
        const long now = st["run"].value("k", 0L);
        if (now >= k) return now;
      }
      std::this_thread::sleep_for(50ms);
    }
    return -1;
  }
};

TEST(FaultMatrixServer, KilledMidRunAndRestartedTheRunShowsAbortedWithItsSamplesUpToTheLastSecond) {
  const auto dir = scratch_dir("fault_matrix_kill9");
  const auto data = dir / "data";
  std::string run_id;
  long k_seen = -1;
  {
    ServeProcess server(ARMOP_EXE, data);
    const Client c{server.port(), bearer(server.operator_token())};
    const std::string plan_id = c.plan(20.0);
    ASSERT_FALSE(plan_id.empty());
    run_id = c.start_run(plan_id);
    ASSERT_FALSE(run_id.empty());
    // Well into the run (5 s at 20 ms), then the last sample index the server reported.
    ASSERT_GE(c.wait_for_k(250), 250) << "the run did not get going";
    k_seen = c.get("/api/status")["run"].value("k", 0L);
    server.kill9();  // SIGKILL: no shutdown, no stop, no flush
  }
  ServeProcess again(ARMOP_EXE, data);
  const Client c{again.port(), bearer(again.operator_token())};
  const json run = c.get("/api/runs/" + run_id);
  EXPECT_EQ(run.value("outcome", ""), "aborted") << run.dump();
  // Its samples up to the last second before the kill: the writer stores a batch every 100 ms.
  const long stored = run.value("samples", 0L);
  const long per_second = std::lround(1.0 / kDt);
  EXPECT_GE(stored, k_seen - per_second) << "stored " << stored << ", the server had run " << k_seen;
  const json s = c.get("/api/runs/" + run_id + "/samples?limit=100000");
  ASSERT_TRUE(s.contains("rows")) << s.dump().substr(0, 300);
  EXPECT_EQ(static_cast<long>(s["rows"].size()), stored);
  // Numbered without gaps from 0.
  std::size_t kcol = 0;
  for (std::size_t i = 0; i < s["columns"].size(); ++i) {
    if (s["columns"][i] == "k") kcol = i;
  }
  for (std::size_t i = 0; i < s["rows"].size(); ++i) {
    ASSERT_EQ(s["rows"][i][kcol].get<long>(), static_cast<long>(i));
  }
  // The server answers and the arm is free for the next run.
  EXPECT_EQ(c.get("/api/status")["robot"].value("mode", ""), "holding");
  std::printf("| server killed (kill -9) mid-run, restarted | sim | aborted | %ld of %ld samples kept | - | - | - |\n",
              stored, k_seen);
}

// The server's child process (the ServeProcess this test started on `data`).
pid_t child_serving(const std::filesystem::path& data) {
  for (const auto& e : std::filesystem::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream stat(e.path() / "stat");
    std::string line;
    std::getline(stat, line);
    const auto close = line.rfind(')');
    if (close == std::string::npos) continue;
    char state = 0;
    int ppid = 0;
    if (std::sscanf(line.c_str() + close + 1, " %c %d", &state, &ppid) != 2 || ppid != getpid()) continue;
    std::ifstream cmd(e.path() / "cmdline");
    std::string args((std::istreambuf_iterator<char>(cmd)), std::istreambuf_iterator<char>());
    if (args.find(data.string()) != std::string::npos) return static_cast<pid_t>(std::stol(name));
  }
  return -1;
}

TEST(FaultMatrixServer, TheDiskFullWhileLoggingStopsTheRunSafelyWithTheReasonAndTheServerGoesOn) {
  // The disk fills up while the run logs. Where the test may mount (root), the data directory
  // lives on a small tmpfs that the test fills to the last byte once the run goes: a real ENOSPC.
  // Elsewhere RLIMIT_FSIZE is set on the running server (prlimit) at the size its database files
  // have then, with SIGXFSZ ignored (inherited across exec), so that a growing write fails with
  // EFBIG as on a full disk instead of killing the process.
  const auto dir = scratch_dir("fault_matrix_disk_full");
  const auto disk = dir / "disk";
  std::filesystem::create_directories(disk);
  const bool tmpfs =
      geteuid() == 0 && ::mount("tmpfs", disk.c_str(), "tmpfs", 0, "size=32m,mode=0700") == 0;
  struct Unmount {  // after the server (declared before it, destroyed after it)
    std::filesystem::path path;
    bool mounted;
    ~Unmount() {
      if (mounted) ::umount2(path.c_str(), MNT_DETACH);
    }
  } unmount{disk, tmpfs};
  const auto data = tmpfs ? disk / "data" : dir / "data";
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  ServeProcess server(ARMOP_EXE, data);
  std::signal(SIGXFSZ, old_handler);
  const Client c{server.port(), bearer(server.operator_token())};
  const std::string plan_id = c.plan(20.0);
  ASSERT_FALSE(plan_id.empty());
  const std::string run_id = c.start_run(plan_id);
  ASSERT_FALSE(run_id.empty());
  ASSERT_GE(c.wait_for_k(100), 100) << "the run did not get going";
  if (tmpfs) {
    // Fill the disk: a file that takes every byte left.
    std::FILE* f = std::fopen((disk / "filler").c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::setvbuf(f, nullptr, _IONBF, 0);
    const std::vector<char> block(1 << 16, 'x');
    std::size_t filled = 0;
    for (std::size_t n = block.size(); n > 0;) {
      const std::size_t w = std::fwrite(block.data(), 1, n, f);
      filled += w;
      if (w < n) n /= 2;  // the last blocks, smaller and smaller, until nothing fits
    }
    std::fclose(f);
    ASSERT_GT(filled, 0U);
  } else {
    const pid_t pid = child_serving(data);
    ASSERT_GT(pid, 0) << "the server's process was not found";
    std::uintmax_t biggest = 0;
    for (const char* name : {"armop.db", "armop.db-wal"}) {
      std::error_code ec;
      const auto n = std::filesystem::file_size(data / name, ec);
      if (!ec) biggest = std::max(biggest, n);
    }
    rlimit full{};
    ASSERT_EQ(prlimit(pid, RLIMIT_FSIZE, nullptr, &full), 0);
    full.rlim_cur = biggest;  // no file may grow any more
    ASSERT_EQ(prlimit(pid, RLIMIT_FSIZE, &full, nullptr), 0) << std::strerror(errno);
  }

  json run;
  for (int i = 0; i < 1200; ++i) {
    run = c.get("/api/runs/" + run_id);
    if (run.value("outcome", "running") != "running") break;
    std::this_thread::sleep_for(100ms);
  }
  // Stopped safely (the loop's stop sequence, as for an operator's stop), saying why, long before
  // its 20 s trajectory would have ended.
  EXPECT_EQ(run.value("outcome", ""), "stopped") << run.dump();
  const std::string reason = run.value("stop_reason", "");
  EXPECT_NE(reason.find("storing samples failed"), std::string::npos) << reason;
  const json st = c.get("/api/status");
  EXPECT_TRUE(st.contains("robot")) << "the server does not answer";
  // A stopped run leaves the arm on its brakes (as an operator's stop does).
  EXPECT_EQ(st["robot"].value("mode", ""), "braked") << st.dump().substr(0, 400);
  EXPECT_TRUE(st["run"].is_null()) << st["run"].dump();
  EXPECT_LT(run.value("samples", 0L), 900L) << "the run went on";
  std::printf("| disk full while logging (%s) | sim | %s | %s | - | - | - |\n",
              tmpfs ? "a full tmpfs" : "RLIMIT_FSIZE", run.value("outcome", "").c_str(), reason.c_str());
}

}  // namespace srv
}  // namespace
}  // namespace armop::test
