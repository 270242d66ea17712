// socketcand: the ASCII frames both ways, and the driver against the emulator across two
// processes on loopback (the emulator served by a forked child, the driver in this process).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "armop/hardware/backend.hpp"
#include "armop/hardware/socketcand.hpp"
#include "armop/model/config_reader.hpp"
#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"

namespace armop::hardware {
namespace {

TEST(SocketcandAscii, SendAndFrameLinesAsTheProtocolWritesThem) {
  CanFrame f;
  f.id = 0x0E1;
  f.dlc = 6;
  f.data = {0x0B, 0x12, 0x00, 0x00, 0x80, 0x3F};
  EXPECT_EQ(socketcand_send_line(f), "< send 0E1 6 0B 12 00 00 80 3F >");
  CanFrame a;
  a.id = 0x0A1;
  a.dlc = 8;
  a.data = {0x0B, 0x12, 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00};
  EXPECT_EQ(socketcand_frame_line(a, 1700000000.000123), "< frame 0A1 1700000000.000123 0B 12 00 00 80 3F 00 00 >");
  // Round trips, including an extended id and an error frame.
  auto back = parse_socketcand_frame("0A1 1700000000.000123 0B 12 00 00 80 3F 00 00", true);
  ASSERT_TRUE(back);
  EXPECT_EQ(*back, a);
  auto sent = parse_socketcand_frame("0E1 6 0B 12 00 00 80 3F", false);
  ASSERT_TRUE(sent);
  EXPECT_EQ(*sent, f);
  const CanFrame err = bus_off_frame();
  const std::string line = socketcand_frame_line(err, 1.5);
  ASSERT_EQ(line.substr(0, 17), "< frame 20000040 ");
  auto e = parse_socketcand_frame(line.substr(8, line.size() - 10), true);
  ASSERT_TRUE(e);
  EXPECT_TRUE(decode_error_frame(*e).bus_off);
  auto ext = parse_socketcand_frame("12345678 1.0 01", true);
  ASSERT_TRUE(ext);
  EXPECT_TRUE(ext->is_extended());
  EXPECT_EQ(ext->ident(), 0x12345678U);
  for (const char* bad : {"", "0A1", "XYZ 1.0", "0A1 1.0 1", "0A1 1.0 00 00 00 00 00 00 00 00 00",
                          "0E1 3 00 00", "0E1 9 00"}) {
    EXPECT_FALSE(parse_socketcand_frame(bad, std::string(bad).find('.') != std::string::npos)) << bad;
  }
}

TEST(SocketcandAscii, ReaderSplitsElementsAcrossReads) {
  SocketcandReader r;
  r.feed("< hi >< o", 9);
  EXPECT_EQ(r.next(), "hi");
  EXPECT_FALSE(r.next());
  r.feed("k >", 3);
  EXPECT_EQ(r.next(), "ok");
}

TEST(SocketcandAscii, ErrorFrameIdsCarryOnlyTheErrorFlagAndClass) {
  const auto bus_off = parse_socketcand_frame("20000040 1.5 00 00 00 00 00 00 00 00", true);
  ASSERT_TRUE(bus_off);
  EXPECT_TRUE(bus_off->is_error());
  EXPECT_EQ(bus_off->id, 0x20000040U);
  // The fuzzer's find: EFF and RTR flags beside the error flag made a frame that did not survive
  // its own line format.
  for (const char* bad : {"BBBBBBB0 1 07", "60000004 0", "A0000004 0"}) {
    EXPECT_FALSE(parse_socketcand_frame(bad, false)) << bad;
  }
}

TEST(SocketcandAscii, ReaderBoundsWhatAPeerThatNeverClosesAnElementSends) {
  SocketcandReader r;
  const std::string junk(1000, 'x');
  r.feed("<", 1);
  for (int i = 0; i < 100; ++i) {  // 100 kB inside one element
    r.feed(junk.data(), junk.size());
    EXPECT_FALSE(r.next());
    EXPECT_LE(r.buffered(), SocketcandReader::kMaxBuffered);
  }
  const std::string whole = "<" + std::string(SocketcandReader::kMaxBuffered + 1, 'y') + "> < ok >";
  r.feed(whole.data(), whole.size());
  EXPECT_EQ(r.next(), "ok") << "the oversized element is dropped, the stream resumes after it";
}

RobotParams scene_model() {
  const ConfigNode root =
      ConfigNode::load_file(std::string(ARMOP_SOURCE_DIR) + "/scenes/powercube-2dof/scene.yaml");
  return load_robot_params(root.child("robot"));
}

// Two processes on a shared 2-core machine: answers may wait for the other process's turn.
HardwareConfig loopback_config() {
  HardwareConfig hw;
  hw.answer_timeout = 0.05;
  return hw;
}

// The emulator in a child process; its port comes back through a pipe.
struct EmulatorProcess {
  explicit EmulatorProcess(std::vector<FaultSpec> faults = {}) {
    int fds[2];
    EXPECT_EQ(::pipe(fds), 0);
    pid = ::fork();
    if (pid == 0) {
      ::close(fds[0]);
      EmulatorOptions eo;
      eo.faults = faults;
      EmulatorService service(scene_model(), control::PlantConfig{}, HardwareConfig{}, eo,
                              Vec2(0.3, -0.6), "127.0.0.1", 0);
      const int port = service.port();
      (void)!::write(fds[1], &port, sizeof port);
      ::close(fds[1]);
      for (;;) ::pause();
    }
    ::close(fds[1]);
    EXPECT_EQ(::read(fds[0], &port, sizeof port), static_cast<ssize_t>(sizeof port));
    ::close(fds[0]);
  }
  ~EmulatorProcess() {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
  }
  pid_t pid = -1;
  int port = 0;
};

TEST(SocketcandTwoProcesses, DriverRunsCyclesAgainstTheEmulatorOnLoopback) {
  EmulatorProcess emu;
  SocketcandClient client("127.0.0.1", emu.port, "can0", 250000);
  const RobotParams model = scene_model();
  PowerCubeDriver driver(client, loopback_config(), model);
  driver.start();
  ASSERT_EQ(driver.release(), control::RobotStatus::Ok);
  control::JointState js;
  for (int k = 0; k < 50; ++k) {
    ASSERT_EQ(driver.read_state(js), control::RobotStatus::Ok) << driver.fault_reason();
    const Vec2 u = inverse_dynamics(model, js.q, Vec2::Zero(), Vec2::Zero());  // hold against gravity
    ASSERT_EQ(driver.apply_currents(u), control::RobotStatus::Ok) << driver.fault_reason();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_NEAR(js.q[0], 0.3, 0.05);
  EXPECT_NEAR(js.q[1], -0.6, 0.05);
  driver.safe_stop();
  for (const ModuleStatus& m : driver.modules()) {
    EXPECT_TRUE(m.state_known);
    EXPECT_NE(m.state & 0x4U, 0U);  // halted
  }
}

TEST(SocketcandTwoProcesses, AnInjectedFollowingErrorStopsTheDriverWithItsName) {
  EmulatorProcess emu({FaultSpec::parse("following-error,module=2,after=60frames")});
  SocketcandClient client("127.0.0.1", emu.port, "can0", 250000);
  const RobotParams model = scene_model();
  PowerCubeDriver driver(client, loopback_config(), model);
  driver.start();
  ASSERT_EQ(driver.release(), control::RobotStatus::Ok);
  control::JointState js;
  bool faulted = false;
  for (int k = 0; k < 100 && !faulted; ++k) {
    faulted = driver.read_state(js) != control::RobotStatus::Ok ||
              driver.apply_currents(inverse_dynamics(model, js.q, Vec2::Zero(), Vec2::Zero())) !=
                  control::RobotStatus::Ok;
  }
  ASSERT_TRUE(faulted);
  driver.safe_stop();
  EXPECT_NE(std::string(driver.fault_reason()).find("module 2: following error"), std::string::npos)
      << driver.fault_reason();
}

TEST(SocketcandClient, ARefusedConnectionIsAClearError) {
  try {
    SocketcandClient c("127.0.0.1", 1, "can0", 250000);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot connect"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace armop::hardware
