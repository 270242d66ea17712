// Every exchange of the PowerCube protocol against frames written out by hand from
// ../shared/reference/powercube-can-protocol.md (ids, command bytes, little-endian float32 from
// data[2]), and the state words decoded into names.
#include <gtest/gtest.h>

#include "armop/hardware/powercube_protocol.hpp"

namespace armop::hardware {
namespace {

namespace pc = pcube;

CanFrame hand(std::uint32_t id, std::initializer_list<int> bytes) {
  CanFrame f;
  f.id = id;
  f.dlc = static_cast<std::uint8_t>(bytes.size());
  int i = 0;
  for (int b : bytes) f.data[static_cast<std::size_t>(i++)] = static_cast<std::uint8_t>(b);
  return f;
}

TEST(PowerCubeProtocol, GetRequestsAreByteExactHandWrittenFrames) {
  // GET: 0x0C0 + id, DLC 2, [0x0a, par].
  EXPECT_EQ(pc::get_request(1, pc::par::kVersion), hand(0x0C1, {0x0a, 0x1d}));
  EXPECT_EQ(pc::get_request(2, pc::par::kPosStateDio), hand(0x0C2, {0x0a, 0x62}));
  EXPECT_EQ(pc::get_request(3, pc::par::kVelocity), hand(0x0C3, {0x0a, 0x41}));
  EXPECT_EQ(pc::get_request(31, pc::par::kState), hand(0x0DF, {0x0a, 0x27}));
}

TEST(PowerCubeProtocol, CurrentCommandWithExtendedAckIsByteExact) {
  // FCUR_ACK 1.0 A to module 1: [0x0b, 0x12, 00 00 80 3F] (1.0f = 0x3F800000, little-endian).
  EXPECT_EQ(pc::current_request(1, 1.0F, true), hand(0x0E1, {0x0b, 0x12, 0x00, 0x00, 0x80, 0x3F}));
  // FCUR -2.5 A to module 2: -2.5f = 0xC0200000.
  EXPECT_EQ(pc::current_request(2, -2.5F, false), hand(0x0E2, {0x0b, 0x08, 0x00, 0x00, 0x20, 0xC0}));
}

TEST(PowerCubeProtocol, SetParameterCommandsAndBroadcastAreByteExact) {
  // SET MAXCUR 4.0 A (0x40800000) on module 2.
  EXPECT_EQ(pc::set_float_request(2, pc::par::kMaxCurrent, 4.0F),
            hand(0x0E2, {0x08, 0x4c, 0x00, 0x00, 0x80, 0x40}));
  EXPECT_EQ(pc::set_u32_request(1, pc::par::kConfig, 0x01000008U),
            hand(0x0E1, {0x08, 0x39, 0x08, 0x00, 0x00, 0x01}));
  EXPECT_EQ(pc::command_request(1, pc::cmd::kReset), hand(0x0E1, {0x00}));
  EXPECT_EQ(pc::command_request(2, pc::cmd::kHome), hand(0x0E2, {0x01}));
  EXPECT_EQ(pc::command_request(2, pc::cmd::kHalt), hand(0x0E2, {0x02}));
  EXPECT_EQ(pc::broadcast(pc::cmd::kWatchdog), hand(0x100, {0x07}));
}

TEST(PowerCubeProtocol, AnswersAreByteExactAndDecodeBack) {
  // Extended ack of FCUR_ACK: [0x0b, 0x12, position f32, short state, dio], DLC 8.
  const CanFrame ack = pc::motion_ack(1, pc::motion::kFcurAck, 1.0F, 0x20, 0x00);
  EXPECT_EQ(ack, hand(0x0A1, {0x0b, 0x12, 0x00, 0x00, 0x80, 0x3F, 0x20, 0x00}));
  EXPECT_EQ(pc::read_f32(ack, 2), 1.0F);
  // POS+STATE+DIO: [0x0a, 0x62, f32, u8, u8]; 0.5 rad = 0x3F000000.
  EXPECT_EQ(pc::answer_pos_state(2, 0.5F, 0x01, 0x00),
            hand(0x0A2, {0x0a, 0x62, 0x00, 0x00, 0x00, 0x3F, 0x01, 0x00}));
  // VERSION u16 0x3520 and STATE u32 0x00000013, little-endian.
  const CanFrame v = pc::answer_u16(1, pc::par::kVersion, 0x3520);
  EXPECT_EQ(v, hand(0x0A1, {0x0a, 0x1d, 0x20, 0x35}));
  EXPECT_EQ(pc::read_u16(v, 2), 0x3520);
  const CanFrame s = pc::answer_u32(2, pc::par::kState, 0x13);
  EXPECT_EQ(s, hand(0x0A2, {0x0a, 0x27, 0x13, 0x00, 0x00, 0x00}));
  EXPECT_EQ(pc::read_u32(s, 2), 0x13U);
  EXPECT_EQ(pc::command_ack(1, pc::cmd::kHalt), hand(0x0A1, {0x02}));
  EXPECT_EQ(pc::set_ack(1, pc::par::kMaxCurrent), hand(0x0A1, {0x08, 0x4c}));
}

TEST(PowerCubeProtocol, FloatRoundTripThroughFramesIsExact) {
  for (float v : {0.0F, -0.0F, 3.14159265F, -1e-7F, 123456.78F}) {
    EXPECT_EQ(pc::read_f32(pc::answer_f32(5, pc::par::kPosition, v), 2), v);
  }
}

TEST(PowerCubeProtocol, ModuleIdsOfFramesAndForeignFrames) {
  EXPECT_EQ(pc::module_of(hand(0x0A7, {0x0a}), pc::kAnswerBase), 7);
  EXPECT_EQ(pc::module_of(hand(0x0A0, {0x0a}), pc::kAnswerBase), 0);  // id 0 is no module
  EXPECT_EQ(pc::module_of(hand(0x0C1, {0x0a}), pc::kAnswerBase), 0);
  CanFrame ext = hand(0x0A1, {0x0a});
  ext.id |= kCanEffFlag;
  EXPECT_EQ(pc::module_of(ext, pc::kAnswerBase), 0);
}

TEST(PowerCubeProtocol, StateWordsDecodeIntoNamedFaults) {
  EXPECT_STREQ(pc::fault_name(0x1 | 0x2 | 0x10), "following error");
  EXPECT_STREQ(pc::fault_name(0x1 | 0x8), "power fault");
  EXPECT_STREQ(pc::fault_name(0x1 | 0x400), "current limit");
  EXPECT_STREQ(pc::fault_name(0x1), "error");
  EXPECT_EQ(pc::fault_name(0x2 | 0x4 | 0x200), nullptr);  // homed, halted, braked: no fault
  EXPECT_EQ(pc::describe_state(0x2 | 0x4 | 0x200), "homed, halted, brake active");
  EXPECT_EQ(pc::describe_state(0x0), "not homed");
  // Short state: NOT_OK for error, halted or not homed; motion and ramp end pass through.
  EXPECT_EQ(pc::short_state_of(0x2), 0x00);
  EXPECT_EQ(pc::short_state_of(0x2 | 0x4), 0x01);
  EXPECT_EQ(pc::short_state_of(0x0), 0x01);
  EXPECT_EQ(pc::short_state_of(0x2 | 0x800 | 0x8000), 0x10 | 0x20);
}

}  // namespace
}  // namespace armop::hardware
