// The PowerCube driver against the emulated modules over the virtual bus on simulated time:
// discovery, configuration check, the mapping to q, a pipelined cycle at its wire-time floor,
// and every injected fault ending in a safe stop within one cycle with the right reason, after
// which nothing but the stop sequence (HALT, GET STATE) reaches the modules.
#include <gtest/gtest.h>

#include <cmath>

#include "alloc_guard.hpp"
#include "armop/control/baselines.hpp"
#include "armop/control/loop.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/control/watchdog.hpp"
#include "armop/hardware/emulator.hpp"
#include "armop/hardware/powercube_driver.hpp"
#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"
#include "test_trajectories.hpp"

namespace armop::hardware {
namespace {

namespace pc = pcube;

RobotParams scene_model() {
  const ConfigNode root =
      ConfigNode::load_file(std::string(ARMOP_SOURCE_DIR) + "/scenes/powercube-2dof/scene.yaml");
  return load_robot_params(root.child("robot"));
}

class Rows final : public control::SampleSink {
 public:
  bool on_sample(const control::RunLogRow& r) override {
    if (n < rows.size()) rows[n++] = r;
    return true;
  }
  std::vector<control::RunLogRow> rows = std::vector<control::RunLogRow>(2000);
  std::size_t n = 0;
};

// One arm: the plant (placed before the emulator takes over its brakes), the bus on simulated
// time, the emulator and the driver on a port.
inline const Vec2 kQ0(0.3, -0.6);

control::SimulatedRobot placed(const RobotParams& m, const Vec2& q) {
  control::SimulatedRobot r(m, control::PlantConfig::ideal());
  Vec4 x0;
  x0 << q, Vec2::Zero();
  r.reset(x0, 0.0);
  return r;
}

struct Rig {
  explicit Rig(HardwareConfig hw = {}, EmulatorOptions eo = {}, RobotParams emulated = scene_model())
      : model(scene_model()),
        plant(placed(emulated, kQ0)),
        bus(time, hw.bitrate),
        emulator(plant, emulated, hw, std::move(eo), 0.0),
        port(bus.open_port("test")),
        driver(port, hw, model) {
    bus.attach(emulator);
  }
  RobotParams model;
  Vec2 q0 = kQ0;
  ManualTime time;
  control::SimulatedRobot plant;
  VirtualBus bus;
  PowerCubeEmulator emulator;
  CanTransport& port;
  PowerCubeDriver driver;
};

TEST(PowerCubeDriver, DiscoversExactlyTheModulesThatAnswer) {
  EmulatorOptions eo;
  eo.module_ids = {1, 2, 7};
  Rig rig({}, eo);
  EXPECT_EQ(rig.driver.discover(1, 31), (std::vector<int>{1, 2, 7}));
  EXPECT_EQ(rig.driver.modules()[0].version, 0x3520);
}

TEST(PowerCubeDriver, StartChecksConfigurationAndLeavesTheModulesHaltedAndHomed) {
  Rig rig;
  rig.driver.start();
  rig.driver.read_module_states();
  for (const ModuleStatus& m : rig.driver.modules()) {
    EXPECT_NE(m.state & pc::state::kHomeOk, 0U);
    EXPECT_NE(m.state & pc::state::kHalted, 0U);
  }
  for (const auto& m : rig.emulator.modules()) {
    EXPECT_NE(m.config & pc::config::kWatchdogEnable, 0U);
    EXPECT_FLOAT_EQ(m.max_current, 4.0F);
  }
  EXPECT_TRUE(rig.plant.braked());
}

TEST(PowerCubeDriver, ConfigurationCheckRefusesAWrongGearRatio) {
  RobotParams other = scene_model();
  other.gear_ratio = Vec2(100.0, 160.0);
  Rig rig({}, {}, other);
  try {
    rig.driver.start();
    FAIL() << "expected a configuration error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidInput);
    EXPECT_NE(std::string(e.what()).find("gear ratio 100.000"), std::string::npos) << e.what();
  }
}

TEST(PowerCubeDriver, MapsModuleFramesToTheModelAnglesWithDirectionsAndOffsets) {
  HardwareConfig hw;
  hw.directions = Vec2(-1.0, 1.0);
  hw.offsets = Vec2(0.1, -0.2);
  Rig rig(hw);
  rig.driver.start();
  ASSERT_EQ(rig.driver.release(), control::RobotStatus::Ok);
  control::JointState js;
  ASSERT_EQ(rig.driver.read_state(js), control::RobotStatus::Ok);
  // Round trip model -> module frame (emulator) -> model (driver): a wrong sign or offset would
  // be off by 0.2 rad or more.
  EXPECT_NEAR(js.q[0], rig.q0[0], 5e-4);  // the arm sags for the ms between reset and read
  EXPECT_NEAR(js.q[1], rig.q0[1], 5e-4);  // the arm sags for the ms between reset and read
  ASSERT_EQ(rig.driver.apply_currents(Vec2(1.5, -0.5)), control::RobotStatus::Ok);
  // The module frame current is direction * u; the plant sees it back in the model's sign.
  EXPECT_NEAR(rig.plant.applied_current()[0], 1.5, 1e-6);
  EXPECT_NEAR(rig.plant.applied_current()[1], -0.5, 1e-6);
  EXPECT_NEAR(rig.driver.modules()[0].current, -1.5, 1e-12);
}

TEST(PowerCubeDriver, PipelinedCycleTakesExactlyTheWireTimeOfItsFrames) {
  HardwareConfig hw;
  hw.watchdog = false;  // no broadcast in the cycle: the floor is the 12 frames
  Rig rig(hw);
  rig.driver.start();
  ASSERT_EQ(rig.driver.release(), control::RobotStatus::Ok);
  const BusStats before = rig.bus.stats();
  const double t0 = rig.time.now();
  control::JointState js;
  ASSERT_EQ(rig.driver.read_state(js), control::RobotStatus::Ok);
  ASSERT_EQ(rig.driver.apply_currents(Vec2(0.1, 0.1)), control::RobotStatus::Ok);
  const BusStats after = rig.bus.stats();
  EXPECT_EQ(after.frames - before.frames, 12U);  // per module: 3 requests, 3 answers
  // Simulated time: the bus never idles within a half-cycle, so I/O = the frames' wire time.
  EXPECT_NEAR(rig.time.now() - t0, after.busy_time - before.busy_time, 1e-12);
  // Sanity against the protocol file: ~2.5 ms per module per cycle at 250 kbit/s.
  EXPECT_NEAR(rig.time.now() - t0, 5.0e-3, 1.0e-3);
}

TEST(PowerCubeDriver, ACycleAllocatesNothing) {
  Rig rig;
  rig.driver.start();
  ASSERT_EQ(rig.driver.release(), control::RobotStatus::Ok);
  control::JointState js;
  test::AllocationCounter guard;
  for (int k = 0; k < 500; ++k) {
    ASSERT_EQ(rig.driver.read_state(js), control::RobotStatus::Ok);
    ASSERT_EQ(rig.driver.apply_currents(Vec2(0.1, 0.1)), control::RobotStatus::Ok);
    rig.time.sleep_until(rig.time.now() + 0.015);
  }
  EXPECT_EQ(guard.allocations(), 0U);
}

struct FaultCase {
  std::string spec;
  std::string reason;  // expected in the stop reason
  control::LoopStatus status = control::LoopStatus::Faulted;
};

class InjectedFault : public ::testing::TestWithParam<FaultCase> {};

TEST_P(InjectedFault, EndsInASafeStopWithinOneCycleAndOnlyTheStopSequenceFollows) {
  const FaultCase& c = GetParam();
  EmulatorOptions eo;
  eo.faults.push_back(FaultSpec::parse(c.spec));
  Rig rig({}, eo);
  rig.driver.start();
  ASSERT_EQ(rig.driver.release(), control::RobotStatus::Ok);
  const RobotParams& model = rig.model;
  const Trajectory traj = test::quintic_move(model, rig.q0, rig.q0 + Vec2(0.2, 0.1), 2.0, 0.02, 0.5);
  control::PidConfig pid;
  pid.kp = Vec2(25, 8);
  pid.ki = Vec2(60, 20);
  pid.kd = Vec2(3, 0.8);
  control::PidController controller(model, traj, pid);
  control::RunProgram program;
  program.segments.push_back(control::RunSegment::lending(control::RunPhase::Trajectory, traj, controller));
  Rows sink;
  TransportClock clock(rig.port, 0.02);
  control::LoopRunner runner(model, rig.driver, &rig.plant, clock, sink);
  const double t_start = rig.time.now();  // tick 0 of the run
  const control::LoopStatus status = runner.run(program);
  EXPECT_EQ(status, c.status);
  EXPECT_NE(std::string(runner.stop_reason()).find(c.reason), std::string::npos)
      << runner.stop_reason();
  const double fired = rig.emulator.fault_time(0);
  ASSERT_GE(fired, 0.0) << "the fault never fired";
  // Within one cycle: at most the sample of the tick in which the fault fired ran after it.
  int after = 0;
  for (std::size_t k = 0; k < sink.n; ++k) {
    if (t_start + static_cast<double>(k) * clock.period() > fired) ++after;
  }
  EXPECT_LE(after, 1);
  // Halted by the stop sequence, or (bus-off: nothing reaches them) by their own watchdog.
  rig.time.sleep_until(rig.time.now() + 0.2);
  rig.bus.pump();
  EXPECT_TRUE(rig.plant.braked());
  // What reached the modules after the fault: at most the rest of that cycle's frames (3 per
  // module and the watchdog refresh), then HALTs and STATE gets only.
  const long from = rig.emulator.fault_frame(0);
  int before_halt = 0;
  bool halted = false;
  for (const ReceivedFrame& r : rig.emulator.received()) {
    if (r.index < from) continue;
    const CanFrame& f = r.frame;
    const bool halt = pc::module_of(f, pc::kPutBase) != 0 && f.dlc == 1 && f.data[0] == pc::cmd::kHalt;
    const bool state_get = pc::module_of(f, pc::kGetBase) != 0 && f.data[1] == pc::par::kState;
    if (halt) halted = true;
    if (!halted) {
      ++before_halt;
    } else {
      EXPECT_TRUE(halt || state_get) << "frame 0x" << std::hex << f.id << " after the stop";
    }
  }
  EXPECT_LE(before_halt, 7);
}

INSTANTIATE_TEST_SUITE_P(
    EveryFaultKind, InjectedFault,
    ::testing::Values(
        FaultCase{"drop,module=2,after=0.5s", "module 2: no answer"},
        FaultCase{"delay=20ms,module=1,after=0.5s", "module 1: no answer"},
        FaultCase{"corrupt,module=1,after=0.5s", "module 1: malformed answer"},
        FaultCase{"following-error,module=2,after=0.5s", "module 2: following error"},
        FaultCase{"power-fault,module=1,after=0.5s", "module 1: power fault"},
        FaultCase{"current-limit,module=2,after=0.5s", "module 2: current limit"},
        FaultCase{"bus-off,after=0.5s", "bus-off"},
        FaultCase{"silent,module=1,after=300frames", "module 1: no answer"}),
    [](const ::testing::TestParamInfo<FaultCase>& info) {
      std::string n = info.param.spec.substr(0, info.param.spec.find(','));
      for (char& ch : n) {
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      }
      return n;
    });

TEST(FaultSpec, ParsesTheTextFormAndRefusesBadOnes) {
  const FaultSpec d = FaultSpec::parse("delay=5ms,module=2,after=120frames,count=3");
  EXPECT_EQ(d.kind, FaultSpec::Kind::Delay);
  EXPECT_DOUBLE_EQ(d.delay, 0.005);
  EXPECT_EQ(d.module, 2);
  EXPECT_EQ(d.after_frames, 120);
  EXPECT_EQ(d.count, 3);
  const FaultSpec b = FaultSpec::parse("bus-off,after=2s");
  EXPECT_EQ(b.kind, FaultSpec::Kind::BusOff);
  EXPECT_DOUBLE_EQ(b.after_time, 2.0);
  for (const char* bad : {"", "explode", "delay", "drop=3", "drop,module=40", "drop,after=x",
                          "drop,count=-1", "drop,colour=red"}) {
    EXPECT_THROW((void)FaultSpec::parse(bad), Error) << bad;
  }
}

TEST(LoopWatchdog, HaltsTheModulesWhenTheLoopStopsTicking) {
  HardwareConfig hw;
  Rig rig(hw);
  rig.driver.start();
  ASSERT_EQ(rig.driver.release(), control::RobotStatus::Ok);
  control::JointState js;
  ASSERT_EQ(rig.driver.read_state(js), control::RobotStatus::Ok);
  ASSERT_EQ(rig.driver.apply_currents(Vec2::Zero()), control::RobotStatus::Ok);
  {
    control::LoopWatchdog dog(0.05, [&] { rig.driver.watchdog_halt(); });
    dog.arm();
    for (int i = 0; i < 200 && !dog.fired(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    EXPECT_TRUE(dog.fired());
  }
  EXPECT_EQ(rig.driver.read_state(js), control::RobotStatus::Fault);
  EXPECT_EQ(rig.driver.fault().kind, FaultKind::Watchdog);
  rig.time.sleep_until(rig.time.now() + 0.002);  // the HALTs cross the wire
  rig.bus.pump();
  for (const auto& m : rig.emulator.modules()) EXPECT_NE(m.state & pc::state::kHalted, 0U);
  EXPECT_TRUE(rig.plant.braked());
  // The operator's reset brings the modules back.
  EXPECT_EQ(rig.driver.release(), control::RobotStatus::Ok);
  EXPECT_EQ(rig.driver.read_state(js), control::RobotStatus::Ok);
}

TEST(PowerCubeEmulator, ModuleWatchdogHaltsWhenTheHostStopsRefreshing) {
  Rig rig;
  rig.driver.start();
  ASSERT_EQ(rig.driver.release(), control::RobotStatus::Ok);
  control::JointState js;
  ASSERT_EQ(rig.driver.read_state(js), control::RobotStatus::Ok);
  ASSERT_EQ(rig.driver.apply_currents(Vec2::Zero()), control::RobotStatus::Ok);  // refresh
  rig.time.sleep_until(rig.time.now() + 0.5);  // the host goes quiet
  EXPECT_EQ(rig.driver.read_state(js), control::RobotStatus::Fault);
  EXPECT_NE(std::string(rig.driver.fault_reason()).find("not ok"), std::string::npos);
  rig.driver.safe_stop();
  EXPECT_NE(std::string(rig.driver.fault_reason()).find("communication error"), std::string::npos)
      << rig.driver.fault_reason();
}

}  // namespace
}  // namespace armop::hardware
