#include "armop/hardware/can.hpp"

#include <linux/can.h>
#include <linux/can/error.h>

#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>

#include "armop/model/error.hpp"

namespace armop::hardware {

bool operator==(const CanFrame& a, const CanFrame& b) {
  return a.id == b.id && a.dlc == b.dlc &&
         std::equal(a.data.begin(), a.data.begin() + std::min<int>(a.dlc, 8), b.data.begin());
}

namespace {

// Appends `n` bits of `value`, most significant first, to the unstuffed bit string.
struct Bits {
  std::array<std::uint8_t, 160> b{};
  int n = 0;
  void put(std::uint32_t value, int count) {
    for (int i = count - 1; i >= 0; --i) b[n++] = static_cast<std::uint8_t>((value >> i) & 1U);
  }
};

// CAN's CRC-15 (polynomial 0x4599) over the bits from SOF to the end of the data field.
std::uint32_t crc15(const Bits& bits) {
  std::uint32_t crc = 0;
  for (int i = 0; i < bits.n; ++i) {
    const std::uint32_t next = bits.b[i] ^ ((crc >> 14) & 1U);
    crc = (crc << 1) & 0x7FFFU;
    if (next != 0) crc ^= 0x4599U;
  }
  return crc;
}

}  // namespace

int frame_wire_bits(const CanFrame& f) {
  const int dlc = std::min<int>(f.dlc, 8);
  const bool rtr = (f.id & kCanRtrFlag) != 0;
  Bits bits;
  bits.put(0, 1);  // SOF
  if (f.is_extended()) {
    const std::uint32_t id = f.id & kCanEffMask;
    bits.put(id >> 18, 11);
    bits.put(1, 1);  // SRR
    bits.put(1, 1);  // IDE
    bits.put(id & 0x3FFFFU, 18);
    bits.put(rtr ? 1 : 0, 1);
    bits.put(0, 2);  // r1, r0
  } else {
    bits.put(f.id & kCanSffMask, 11);
    bits.put(rtr ? 1 : 0, 1);
    bits.put(0, 2);  // IDE, r0
  }
  bits.put(static_cast<std::uint32_t>(dlc), 4);
  if (!rtr) {
    for (int i = 0; i < dlc; ++i) bits.put(f.data[i], 8);
  }
  bits.put(crc15(bits), 15);
  // Stuffing: after five equal bits the transmitter inserts their complement, which counts
  // towards the next run.
  int stuffed = 0, run = 1;
  std::uint8_t last = bits.b[0];
  for (int i = 1; i < bits.n; ++i) {
    if (bits.b[i] == last) {
      if (++run == 5) {
        ++stuffed;
        last = static_cast<std::uint8_t>(1 - last);
        run = 1;
      }
    } else {
      last = bits.b[i];
      run = 1;
    }
  }
  // CRC delimiter, ACK slot, ACK delimiter, 7 EOF bits, 3 intermission bits: never stuffed.
  return bits.n + stuffed + 13;
}

double frame_wire_time(const CanFrame& f, int bitrate) {
  if (bitrate <= 0)
    throw Error(ErrorKind::InvalidRequest, "bitrate",
                "CAN wire time: expected a bitrate > 0 bit/s");
  return static_cast<double>(frame_wire_bits(f)) / static_cast<double>(bitrate);
}

CanBusError decode_error_frame(const CanFrame& f) {
  CanBusError e;
  if (!f.is_error()) return e;
  const std::uint32_t cls = f.id & CAN_ERR_MASK;
  e.tx_timeout = (cls & CAN_ERR_TX_TIMEOUT) != 0;
  e.lost_arbitration = (cls & CAN_ERR_LOSTARB) != 0;
  e.bus_off = (cls & CAN_ERR_BUSOFF) != 0;
  e.bus_error = (cls & (CAN_ERR_PROT | CAN_ERR_BUSERROR)) != 0;
  e.no_ack = (cls & CAN_ERR_ACK) != 0;
  e.restarted = (cls & CAN_ERR_RESTARTED) != 0;
  if ((cls & CAN_ERR_CRTL) != 0 && f.dlc >= 2) {
    const std::uint8_t c = f.data[1];
    e.error_passive = (c & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0;
    e.error_warning = (c & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0;
    e.active_again = (c & CAN_ERR_CRTL_ACTIVE) != 0;
  }
  return e;
}

CanFrame bus_off_frame() {
  CanFrame f;
  f.id = kCanErrFlag | CAN_ERR_BUSOFF;
  f.dlc = CAN_ERR_DLC;
  return f;
}

CanFrame error_passive_frame() {
  CanFrame f;
  f.id = kCanErrFlag | CAN_ERR_CRTL;
  f.dlc = CAN_ERR_DLC;
  f.data[1] = CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE;
  return f;
}

std::string describe(const CanBusError& e) {
  std::string s;
  auto add = [&s](const char* w) {
    if (!s.empty()) s += ", ";
    s += w;
  };
  if (e.bus_off) add("bus-off");
  if (e.error_passive) add("error-passive");
  if (e.error_warning) add("error warning");
  if (e.lost_arbitration) add("lost arbitration");
  if (e.bus_error) add("bus error (protocol violation)");
  if (e.no_ack) add("no acknowledgement");
  if (e.tx_timeout) add("transmit timeout");
  if (e.restarted) add("controller restarted");
  if (e.active_again) add("error-active again");
  return s.empty() ? "unspecified bus error" : s;
}

double monotonic_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void sleep_until_monotonic(double t) {
  if (!std::isfinite(t)) return;
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(std::floor(t));
  ts.tv_nsec = static_cast<long>((t - std::floor(t)) * 1e9);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

const char* to_string(CanStatus s) {
  switch (s) {
    case CanStatus::Ok:
      return "ok";
    case CanStatus::Timeout:
      return "timeout";
    case CanStatus::BusOff:
      return "bus-off";
    case CanStatus::Closed:
      return "closed";
    case CanStatus::IoError:
      return "I/O error";
  }
  return "?";
}

}  // namespace armop::hardware
