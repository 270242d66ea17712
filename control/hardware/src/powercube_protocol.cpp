#include "armop/hardware/powercube_protocol.hpp"

#include <cstring>

namespace armop::hardware::pcube {
namespace {

CanFrame frame(std::uint32_t id, std::uint8_t dlc) {
  CanFrame f;
  f.id = id;
  f.dlc = dlc;
  return f;
}

void put_u32(CanFrame& f, int offset, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) f.data[static_cast<std::size_t>(offset + i)] = static_cast<std::uint8_t>(v >> (8 * i));
}

void put_f32(CanFrame& f, int offset, float v) {
  std::uint32_t u = 0;
  std::memcpy(&u, &v, 4);
  put_u32(f, offset, u);
}

}  // namespace

CanFrame get_request(int module, std::uint8_t parameter) {
  CanFrame f = frame(kGetBase + static_cast<std::uint32_t>(module), 2);
  f.data[0] = cmd::kGetParam;
  f.data[1] = parameter;
  return f;
}

CanFrame set_float_request(int module, std::uint8_t parameter, float v) {
  CanFrame f = frame(kPutBase + static_cast<std::uint32_t>(module), 6);
  f.data[0] = cmd::kSetParam;
  f.data[1] = parameter;
  put_f32(f, 2, v);
  return f;
}

CanFrame set_u32_request(int module, std::uint8_t parameter, std::uint32_t v) {
  CanFrame f = frame(kPutBase + static_cast<std::uint32_t>(module), 6);
  f.data[0] = cmd::kSetParam;
  f.data[1] = parameter;
  put_u32(f, 2, v);
  return f;
}

CanFrame command_request(int module, std::uint8_t command) {
  CanFrame f = frame(kPutBase + static_cast<std::uint32_t>(module), 1);
  f.data[0] = command;
  return f;
}

CanFrame broadcast(std::uint8_t command) {
  CanFrame f = frame(kBroadcastId, 1);
  f.data[0] = command;
  return f;
}

CanFrame current_request(int module, float amps, bool extended_ack) {
  CanFrame f = frame(kPutBase + static_cast<std::uint32_t>(module), 6);
  f.data[0] = cmd::kSetMove;
  f.data[1] = extended_ack ? motion::kFcurAck : motion::kFcur;
  put_f32(f, 2, amps);
  return f;
}

CanFrame answer_f32(int module, std::uint8_t parameter, float v) {
  CanFrame f = frame(kAnswerBase + static_cast<std::uint32_t>(module), 6);
  f.data[0] = cmd::kGetParam;
  f.data[1] = parameter;
  put_f32(f, 2, v);
  return f;
}

CanFrame answer_u32(int module, std::uint8_t parameter, std::uint32_t v) {
  CanFrame f = frame(kAnswerBase + static_cast<std::uint32_t>(module), 6);
  f.data[0] = cmd::kGetParam;
  f.data[1] = parameter;
  put_u32(f, 2, v);
  return f;
}

CanFrame answer_u16(int module, std::uint8_t parameter, std::uint16_t v) {
  CanFrame f = frame(kAnswerBase + static_cast<std::uint32_t>(module), 4);
  f.data[0] = cmd::kGetParam;
  f.data[1] = parameter;
  f.data[2] = static_cast<std::uint8_t>(v);
  f.data[3] = static_cast<std::uint8_t>(v >> 8);
  return f;
}

CanFrame answer_pos_state(int module, float position, std::uint8_t short_state, std::uint8_t dio) {
  CanFrame f = frame(kAnswerBase + static_cast<std::uint32_t>(module), 8);
  f.data[0] = cmd::kGetParam;
  f.data[1] = par::kPosStateDio;
  put_f32(f, 2, position);
  f.data[6] = short_state;
  f.data[7] = dio;
  return f;
}

CanFrame command_ack(int module, std::uint8_t command) {
  CanFrame f = frame(kAnswerBase + static_cast<std::uint32_t>(module), 1);
  f.data[0] = command;
  return f;
}

CanFrame set_ack(int module, std::uint8_t parameter) {
  CanFrame f = frame(kAnswerBase + static_cast<std::uint32_t>(module), 2);
  f.data[0] = cmd::kSetParam;
  f.data[1] = parameter;
  return f;
}

CanFrame motion_ack(int module, std::uint8_t motion_id, float position, std::uint8_t short_state,
                    std::uint8_t dio) {
  CanFrame f = frame(kAnswerBase + static_cast<std::uint32_t>(module), 8);
  f.data[0] = cmd::kSetMove;
  f.data[1] = motion_id;
  put_f32(f, 2, position);
  f.data[6] = short_state;
  f.data[7] = dio;
  return f;
}

int module_of(const CanFrame& f, std::uint32_t base) {
  if (f.is_error() || f.is_extended()) return 0;
  const std::uint32_t id = f.ident();
  if (id <= base || id > base + kMaxModuleId) return 0;
  return static_cast<int>(id - base);
}

std::uint32_t read_u32(const CanFrame& f, int offset) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | f.data[static_cast<std::size_t>(offset + i)];
  return v;
}

float read_f32(const CanFrame& f, int offset) {
  const std::uint32_t u = read_u32(f, offset);
  float v = 0.0F;
  std::memcpy(&v, &u, 4);
  return v;
}

std::uint16_t read_u16(const CanFrame& f, int offset) {
  return static_cast<std::uint16_t>(f.data[static_cast<std::size_t>(offset)] |
                                    (f.data[static_cast<std::size_t>(offset + 1)] << 8));
}

std::uint8_t short_state_of(std::uint32_t s) {
  std::uint8_t b = 0;
  if ((s & state::kError) != 0 || (s & state::kHomeOk) == 0 || (s & state::kHalted) != 0)
    b |= short_state::kNotOk;
  if ((s & 0x40) != 0) b |= 0x02;     // SWR
  if ((s & 0x80) != 0) b |= 0x04;     // SW1
  if ((s & 0x100) != 0) b |= 0x08;    // SW2
  if ((s & state::kMotion) != 0) b |= short_state::kMotion;
  if ((s & state::kRampEnd) != 0) b |= short_state::kRampEnd;
  if ((s & 0x10000) != 0) b |= 0x40;  // INPROGRESS
  if ((s & 0x20000) != 0) b |= 0x80;  // FULLBUFFER
  return b;
}

namespace {

struct BitName {
  std::uint32_t bit;
  const char* name;
  bool fault;
};

// In the order of the protocol file; fault_name() reports the most specific fault first, so
// ERROR (which accompanies every fault) comes last among the faults.
constexpr BitName kBits[] = {
    {0x8, "power fault", true},
    {0x10, "following error", true},
    {0x20, "communication error (watchdog)", true},
    {0x400, "current limit", true},
    {0x40000, "power: voltage error", true},
    {0x80000, "power: FET temperature", true},
    {0x100000, "power: watchdog temperature", true},
    {0x200000, "power: short circuit", true},
    {0x400000, "power: Hall sensor error", true},
    {0x800000, "power: integral error", true},
    {0x1000000, "CPU overload", true},
    {0x2000000, "beyond hard limit", true},
    {0x4000000, "beyond soft limit", true},
    {0x8000000, "logic voltage / power setup error", true},
    {0x1, "error", true},
    {0x2, "homed", false},
    {0x4, "halted", false},
    {0x40, "SWR", false},
    {0x80, "SW1", false},
    {0x100, "SW2", false},
    {0x200, "brake active", false},
    {0x800, "in motion", false},
    {0x1000, "ramp accelerating", false},
    {0x2000, "ramp steady", false},
    {0x4000, "ramp decelerating", false},
    {0x8000, "ramp end", false},
    {0x10000, "in progress", false},
    {0x20000, "full buffer", false},
};

}  // namespace

std::string describe_state(std::uint32_t s) {
  std::string out;
  for (const BitName& b : kBits) {
    if ((s & b.bit) == 0) continue;
    if (!out.empty()) out += ", ";
    out += b.name;
  }
  if ((s & state::kHomeOk) == 0) out += out.empty() ? "not homed" : ", not homed";
  return out;
}

std::string describe_short_state(std::uint8_t s) {
  std::string out = (s & short_state::kNotOk) != 0 ? "not ok (error, not homed or halted)" : "ok";
  if ((s & short_state::kMotion) != 0) out += ", moving";
  if ((s & short_state::kRampEnd) != 0) out += ", ramp end";
  return out;
}

const char* fault_name(std::uint32_t s) {
  for (const BitName& b : kBits) {
    if (b.fault && (s & b.bit) != 0) return b.name;
  }
  return nullptr;
}

}  // namespace armop::hardware::pcube
