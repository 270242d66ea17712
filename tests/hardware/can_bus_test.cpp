// Wire time (bit stuffing counted by hand and bounded by the closed form), error-frame decoding,
// and the virtual bus: delivery after the wire time, arbitration by identifier, bus-off.
#include <gtest/gtest.h>

#include <random>

#include "armop/hardware/can.hpp"
#include "armop/hardware/virtual_bus.hpp"
#include "expect_error.hpp"

namespace armop::hardware {
namespace {

TEST(CanWireTime, AllZeroFrameCountedByHand) {
  // id 0, dlc 0: SOF, 11 id bits, RTR, IDE, r0, 4 DLC bits are 19 zeros and the CRC of zeros is
  // 0 (15 more): 34 zeros need a stuff bit after every fifth zero (6), plus 13 unstuffed tail bits.
  CanFrame f;
  EXPECT_EQ(frame_wire_bits(f), 34 + 6 + 13);
}

TEST(CanWireTime, SeededRandomFramesStayWithinTheClosedFormBounds) {
  std::mt19937 rng(11);
  for (int n = 0; n < 2000; ++n) {
    CanFrame f;
    f.id = rng() & kCanSffMask;
    f.dlc = static_cast<std::uint8_t>(rng() % 9);
    for (auto& b : f.data) b = static_cast<std::uint8_t>(rng());
    const int bits = frame_wire_bits(f);
    const int unstuffed = 47 + 8 * f.dlc;
    EXPECT_GE(bits, unstuffed);
    EXPECT_LE(bits, unstuffed + (34 + 8 * f.dlc - 1) / 4);
  }
  CanFrame f;
  f.dlc = 8;
  EXPECT_NEAR(frame_wire_time(f, 250000), frame_wire_bits(f) / 250000.0, 1e-15);
  EXPECT_ERROR((void)frame_wire_time(f, 0), ErrorKind::InvalidRequest, "bitrate");
}

TEST(CanErrorFrames, BusOffAndErrorPassiveDecode) {
  const CanBusError off = decode_error_frame(bus_off_frame());
  EXPECT_TRUE(off.bus_off);
  EXPECT_FALSE(off.error_passive);
  const CanBusError passive = decode_error_frame(error_passive_frame());
  EXPECT_TRUE(passive.error_passive);
  EXPECT_FALSE(passive.bus_off);
  EXPECT_EQ(describe(off), "bus-off");
  CanFrame data;
  data.id = 0x123;
  EXPECT_FALSE(decode_error_frame(data).bus_off);
}

TEST(VirtualBus, DeliversAfterTheWireTimeOfTheFrame) {
  ManualTime time;
  VirtualBus bus(time, 250000);
  CanTransport& a = bus.open_port("a");
  CanTransport& b = bus.open_port("b");
  CanFrame f;
  f.id = 0x0C1;
  f.dlc = 2;
  f.data[0] = 0x0a;
  f.data[1] = 0x62;
  ASSERT_EQ(a.send(f), CanStatus::Ok);
  CanFrame got;
  ASSERT_EQ(b.receive(got, 0.01), CanStatus::Ok);
  EXPECT_EQ(got, f);
  EXPECT_DOUBLE_EQ(got.t, frame_wire_time(f, 250000));
  // The sender does not hear its own frame; nothing else is pending.
  EXPECT_EQ(a.receive(got, 0.001), CanStatus::Timeout);
}

TEST(VirtualBus, LowestIdentifierWinsArbitrationAndFramesQueueBackToBack) {
  ManualTime time;
  VirtualBus bus(time, 125000);
  CanTransport& a = bus.open_port("a");
  CanTransport& b = bus.open_port("b");
  CanFrame hi, lo;
  hi.id = 0x0E2;
  hi.dlc = 6;
  lo.id = 0x0A1;
  lo.dlc = 8;
  ASSERT_EQ(a.send(hi), CanStatus::Ok);
  ASSERT_EQ(a.send(lo), CanStatus::Ok);
  CanFrame first, second;
  ASSERT_EQ(b.receive(first, 0.1), CanStatus::Ok);
  ASSERT_EQ(b.receive(second, 0.1), CanStatus::Ok);
  EXPECT_EQ(first.id, 0x0A1U);
  EXPECT_EQ(second.id, 0x0E2U);
  EXPECT_DOUBLE_EQ(second.t, frame_wire_time(lo, 125000) + frame_wire_time(hi, 125000));
  EXPECT_DOUBLE_EQ(bus.stats().busy_time, second.t);
}

class OffNode final : public BusNode {
 public:
  void on_frame(const CanFrame&, VirtualBus& bus) override { bus.go_bus_off(); }
};

TEST(VirtualBus, BusOffReachesEveryPortAndRefusesSends) {
  ManualTime time;
  VirtualBus bus(time, 250000);
  OffNode node;
  bus.attach(node);
  CanTransport& a = bus.open_port("a");
  CanFrame f;
  f.id = 0x100;
  f.dlc = 1;
  ASSERT_EQ(a.send(f), CanStatus::Ok);
  CanFrame got;
  ASSERT_EQ(a.receive(got, 0.01), CanStatus::Ok);
  EXPECT_TRUE(decode_error_frame(got).bus_off);
  EXPECT_EQ(a.send(f), CanStatus::BusOff);
  bus.recover();
  EXPECT_EQ(a.send(f), CanStatus::Ok);
}

}  // namespace
}  // namespace armop::hardware
