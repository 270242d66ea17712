#include "armop/hardware/socketcan.hpp"

#include <libsocketcan.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/error.hpp"

namespace armop::hardware {

bool socketcan_available() {
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) return false;
  ::close(fd);
  return true;
}

SocketCanTransport::SocketCanTransport(const std::string& interface, int bitrate, bool accept_all)
    : bitrate_(bitrate), name_("socketcan:" + interface) {
  if (interface.empty() || interface.size() >= IFNAMSIZ) {
    throw Error(ErrorKind::InvalidRequest, "backend", "socketcan: bad interface name '" + interface + "'");
  }
  // The bitrate first: libsocketcan needs the interface down, and the socket may be opened on it
  // afterwards either way.
  if (bitrate > 0) {
    if (can_do_stop(interface.c_str()) == 0 &&
        can_set_bitrate(interface.c_str(), static_cast<__u32>(bitrate)) == 0 &&
        can_do_start(interface.c_str()) == 0) {
      bitrate_note_ = "bitrate set to " + std::to_string(bitrate) + " bit/s";
    } else {
      bitrate_note_ = "could not set the bitrate (needs CAP_NET_ADMIN and a real CAN interface); run: "
                      "ip link set " + interface + " type can bitrate " + std::to_string(bitrate) +
                      " && ip link set " + interface + " up";
    }
  }
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC | SOCK_NONBLOCK, CAN_RAW);
  if (fd_ < 0) {
    throw Error(ErrorKind::Io, "backend",
                name_ + ": cannot open a PF_CAN socket: " + std::strerror(errno) +
                    (errno == EAFNOSUPPORT ? " (this kernel has no SocketCAN)" : ""));
  }
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, interface.c_str(), IFNAMSIZ - 1);
  if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) {
    const std::string why = std::strerror(errno);
    ::close(fd_);
    throw Error(ErrorKind::Io, "backend", name_ + ": no such CAN interface (" + why + ")");
  }
  if (!accept_all) {
    can_filter filters[2];
    filters[0].can_id = pcube::kAnswerBase;   // 0x0A0..0x0BF
    filters[0].can_mask = CAN_SFF_MASK & ~0x1FU;
    filters[1].can_id = pcube::kStateMsgBase;  // 0x060..0x07F
    filters[1].can_mask = CAN_SFF_MASK & ~0x1FU;
    ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, filters, sizeof filters);
  }
  can_err_mask_t err_mask = CAN_ERR_TX_TIMEOUT | CAN_ERR_LOSTARB | CAN_ERR_CRTL | CAN_ERR_PROT |
                            CAN_ERR_ACK | CAN_ERR_BUSOFF | CAN_ERR_BUSERROR | CAN_ERR_RESTARTED;
  ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    const std::string why = std::strerror(errno);
    ::close(fd_);
    throw Error(ErrorKind::Io, "backend", name_ + ": bind failed: " + why);
  }
}

SocketCanTransport::~SocketCanTransport() {
  if (fd_ >= 0) ::close(fd_);
}

CanStatus SocketCanTransport::send(const CanFrame& f) {
  if (f.dlc > 8 || f.is_error()) return CanStatus::IoError;
  can_frame k{};
  k.can_id = f.id;
  k.can_dlc = f.dlc;
  std::memcpy(k.data, f.data.data(), 8);
  const ssize_t n = ::write(fd_, &k, sizeof k);
  if (n == static_cast<ssize_t>(sizeof k)) return CanStatus::Ok;
  error_ = std::strerror(errno);
  // ENOBUFS: the tx queue is full (a silent bus: nobody acknowledges).
  return errno == ENETDOWN ? CanStatus::BusOff : CanStatus::IoError;
}

CanStatus SocketCanTransport::receive(CanFrame& out, double timeout) {
  const double deadline = monotonic_seconds() + std::max(timeout, 0.0);
  for (;;) {
    can_frame k{};
    const ssize_t n = ::read(fd_, &k, sizeof k);
    if (n == static_cast<ssize_t>(sizeof k)) {
      out.id = k.can_id;
      out.dlc = std::min<std::uint8_t>(k.can_dlc, 8);
      std::memcpy(out.data.data(), k.data, 8);
      out.t = monotonic_seconds();
      return CanStatus::Ok;
    }
    if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
      error_ = std::strerror(errno);
      return errno == ENETDOWN ? CanStatus::BusOff : CanStatus::IoError;
    }
    const double left = deadline - monotonic_seconds();
    if (left <= 0.0) return CanStatus::Timeout;
    pollfd pfd{fd_, POLLIN, 0};
    timespec ts{};
    ts.tv_sec = static_cast<time_t>(left);
    ts.tv_nsec = static_cast<long>((left - static_cast<double>(ts.tv_sec)) * 1e9);
    (void)::ppoll(&pfd, 1, &ts, nullptr);
  }
}

double SocketCanTransport::now() const { return monotonic_seconds(); }

void SocketCanTransport::sleep_until(double t) { sleep_until_monotonic(t); }

}  // namespace armop::hardware
