#pragma once
// The Schunk PowerCube (M5) CAN protocol as ../shared/reference/powercube-can-protocol.md states
// it: identifiers, command and parameter bytes, the frames of every exchange armop uses, and the
// state words decoded into names. Pure functions over CanFrame; both the driver and the emulator
// are written against these, and the tests check them byte for byte against frames written out
// by hand from the protocol file.
#include <cstdint>
#include <optional>
#include <string>

#include "armop/hardware/can.hpp"

namespace armop::hardware::pcube {

inline constexpr int kMinModuleId = 1;
inline constexpr int kMaxModuleId = 31;

inline constexpr std::uint32_t kPutBase = 0x0E0;     ///< host -> module: commands, set, motion
inline constexpr std::uint32_t kGetBase = 0x0C0;     ///< host -> module: parameter request
inline constexpr std::uint32_t kAnswerBase = 0x0A0;  ///< module -> host: every answer
inline constexpr std::uint32_t kBroadcastId = 0x100;
inline constexpr std::uint32_t kStateMsgBase = 0x060;  ///< module -> host state message

/// Command byte (data[0]).
namespace cmd {
inline constexpr std::uint8_t kReset = 0x00;
inline constexpr std::uint8_t kHome = 0x01;
inline constexpr std::uint8_t kHalt = 0x02;
inline constexpr std::uint8_t kWatchdog = 0x07;  ///< broadcast refresh
inline constexpr std::uint8_t kSetParam = 0x08;
inline constexpr std::uint8_t kGetParam = 0x0a;
inline constexpr std::uint8_t kSetMove = 0x0b;
}  // namespace cmd

/// Motion ids (data[1] of SETMOVE).
namespace motion {
inline constexpr std::uint8_t kFcur = 0x08;
inline constexpr std::uint8_t kFcurAck = 0x12;
}  // namespace motion

/// Parameter ids (data[1] of GET/SET).
namespace par {
inline constexpr std::uint8_t kHomeOffset = 0x00;
inline constexpr std::uint8_t kGearRatio = 0x01;
inline constexpr std::uint8_t kDefMaxCurrent = 0x0e;
inline constexpr std::uint8_t kSerialNo = 0x1a;
inline constexpr std::uint8_t kVersion = 0x1d;
inline constexpr std::uint8_t kState = 0x27;
inline constexpr std::uint8_t kConfig = 0x39;
inline constexpr std::uint8_t kPosition = 0x3c;
inline constexpr std::uint8_t kFollowingError = 0x3f;
inline constexpr std::uint8_t kVelocity = 0x41;
inline constexpr std::uint8_t kMinPos = 0x45;
inline constexpr std::uint8_t kMaxPos = 0x46;
inline constexpr std::uint8_t kMaxCurrent = 0x4c;
inline constexpr std::uint8_t kCurrent = 0x4d;
inline constexpr std::uint8_t kPosStateDio = 0x62;
}  // namespace par

/// State word (parameter 0x27).
namespace state {
inline constexpr std::uint32_t kError = 0x1;
inline constexpr std::uint32_t kHomeOk = 0x2;
inline constexpr std::uint32_t kHalted = 0x4;
inline constexpr std::uint32_t kPowerFault = 0x8;
inline constexpr std::uint32_t kTowError = 0x10;  ///< following error
inline constexpr std::uint32_t kCommError = 0x20;
inline constexpr std::uint32_t kBrakeActive = 0x200;
inline constexpr std::uint32_t kCurLimit = 0x400;
inline constexpr std::uint32_t kMotion = 0x800;
inline constexpr std::uint32_t kRampEnd = 0x8000;
inline constexpr std::uint32_t kBeyondHard = 0x2000000;
inline constexpr std::uint32_t kBeyondSoft = 0x4000000;
/// Bits that mean the module cannot move (error, halted, a power stage or position fault).
inline constexpr std::uint32_t kFaultMask = 0x1 | 0x8 | 0x10 | 0x20 | 0x400 | 0xFC0000 |
                                            0x1000000 | 0x2000000 | 0x4000000 | 0x8000000;
}  // namespace state

/// Short state byte of extended acks.
namespace short_state {
inline constexpr std::uint8_t kNotOk = 0x01;  ///< error, not homed or halted
inline constexpr std::uint8_t kMotion = 0x10;
inline constexpr std::uint8_t kRampEnd = 0x20;
}  // namespace short_state

/// Config word (parameter 0x39).
namespace config {
inline constexpr std::uint32_t kBrakePresent = 0x08;
inline constexpr std::uint32_t kBrakeAtPowerOn = 0x10;
inline constexpr std::uint32_t kDisableOnHalt = 0x00800000;
inline constexpr std::uint32_t kWatchdogEnable = 0x01000000;
inline constexpr std::uint32_t kDisableAck = 0x04000000;
inline constexpr std::uint32_t kSyncMotion = 0x08000000;
}  // namespace config

// Host -> module frames.
CanFrame get_request(int module, std::uint8_t parameter);                 ///< DLC 2
CanFrame set_float_request(int module, std::uint8_t parameter, float v);  ///< DLC 6
CanFrame set_u32_request(int module, std::uint8_t parameter, std::uint32_t v);  ///< DLC 6
CanFrame command_request(int module, std::uint8_t command);               ///< DLC 1
CanFrame broadcast(std::uint8_t command);                                 ///< DLC 1, id 0x100
CanFrame current_request(int module, float amps, bool extended_ack);      ///< FCUR(_ACK), DLC 6

// Module -> host frames (the emulator's answers).
CanFrame answer_f32(int module, std::uint8_t parameter, float v);          ///< DLC 6
CanFrame answer_u32(int module, std::uint8_t parameter, std::uint32_t v);  ///< DLC 6
CanFrame answer_u16(int module, std::uint8_t parameter, std::uint16_t v);  ///< DLC 4
CanFrame answer_pos_state(int module, float position, std::uint8_t short_state,
                          std::uint8_t dio);  ///< GET 0x62, DLC 8
CanFrame command_ack(int module, std::uint8_t command);                   ///< DLC 1
CanFrame set_ack(int module, std::uint8_t parameter);                     ///< DLC 2
CanFrame motion_ack(int module, std::uint8_t motion_id, float position, std::uint8_t short_state,
                    std::uint8_t dio);  ///< extended ack, DLC 8

/// Module id of a frame with `base` + id, or 0 when it is not one.
int module_of(const CanFrame& f, std::uint32_t base);

float read_f32(const CanFrame& f, int offset);
std::uint32_t read_u32(const CanFrame& f, int offset);
std::uint16_t read_u16(const CanFrame& f, int offset);

/// The short state byte a module reports for its state word.
std::uint8_t short_state_of(std::uint32_t state_word);

/// The state word's set bits in words ("homed, halted, following error"), "" for none.
std::string describe_state(std::uint32_t state_word);
/// The short state byte of an extended ack in words ("ok" when no bit is set).
std::string describe_short_state(std::uint8_t short_state);
/// The first fault bit of the state word in words ("following error", "power fault"...), or
/// nullptr when it has none (halted alone is not a fault).
const char* fault_name(std::uint32_t state_word);

}  // namespace armop::hardware::pcube
