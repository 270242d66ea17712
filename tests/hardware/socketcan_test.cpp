// SocketCAN on a vcan interface where the kernel has PF_CAN; skipped elsewhere (our machines).
#include <gtest/gtest.h>

#include "armop/hardware/socketcan.hpp"
#include "armop/model/error.hpp"

namespace armop::hardware {
namespace {

TEST(SocketCan, FramesAndFiltersOnVcan0) {
  if (!socketcan_available()) GTEST_SKIP() << "skipped: PF_CAN unavailable";
  std::unique_ptr<SocketCanTransport> host, module;
  try {
    host = std::make_unique<SocketCanTransport>("vcan0", 0);
    module = std::make_unique<SocketCanTransport>("vcan0", 0, true);
  } catch (const Error& e) {
    GTEST_SKIP() << "skipped: no vcan0 (" << e.what() << "); ip link add dev vcan0 type vcan";
  }
  CanFrame req;
  req.id = 0x0C1;
  req.dlc = 2;
  req.data = {0x0a, 0x62};
  ASSERT_EQ(host->send(req), CanStatus::Ok);
  CanFrame got;
  ASSERT_EQ(module->receive(got, 0.5), CanStatus::Ok);
  EXPECT_EQ(got, req);
  // The host's filter takes answers (0x0A0 + id) and drops other traffic.
  CanFrame other;
  other.id = 0x123;
  other.dlc = 1;
  ASSERT_EQ(module->send(other), CanStatus::Ok);
  CanFrame answer;
  answer.id = 0x0A1;
  answer.dlc = 1;
  ASSERT_EQ(module->send(answer), CanStatus::Ok);
  ASSERT_EQ(host->receive(got, 0.5), CanStatus::Ok);
  EXPECT_EQ(got.id, 0x0A1U);
  EXPECT_EQ(host->receive(got, 0.05), CanStatus::Timeout);
}

TEST(SocketCan, AMissingInterfaceIsAClearError) {
  if (!socketcan_available()) GTEST_SKIP() << "skipped: PF_CAN unavailable";
  EXPECT_THROW(SocketCanTransport("nosuchcan7", 0), Error);
}

TEST(SocketCan, WithoutPfCanTheErrorSaysSo) {
  if (socketcan_available()) GTEST_SKIP() << "skipped: this kernel has PF_CAN";
  try {
    SocketCanTransport t("can0", 250000);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no SocketCAN"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace armop::hardware
