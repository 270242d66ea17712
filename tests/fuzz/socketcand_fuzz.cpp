// The socketcand line layer (hardware/socketcand.hpp) on an arbitrary byte stream, as a peer on
// TCP could send it: the element splitter fed in chunks of the sizes the input picks, each
// element parsed as the client (frame) and the server (send) parse it. Promised: no crash, a
// bounded buffer whatever the peer sends, and a parsed frame that survives its own line format
// (what armop sends is what it would read back).
#include <algorithm>

#include "armop/hardware/socketcand.hpp"
#include "fuzz_target.hpp"

namespace {

using namespace armop::hardware;

bool same(const CanFrame& a, const CanFrame& b) { return a == b && a.id == b.id; }

void check_round_trip(const CanFrame& f) {
  const std::string send = socketcand_send_line(f);  // "< send ... >"
  ARMOP_FUZZ_CHECK(send.size() > 9 && send.rfind("< send ", 0) == 0);
  const auto back =
      parse_socketcand_frame(std::string_view(send).substr(7, send.size() - 9), false);
  ARMOP_FUZZ_CHECK(back && same(*back, f));
  const std::string frame = socketcand_frame_line(f, 12.5);
  ARMOP_FUZZ_CHECK(frame.size() > 10 && frame.rfind("< frame ", 0) == 0);
  const auto again =
      parse_socketcand_frame(std::string_view(frame).substr(8, frame.size() - 10), true);
  ARMOP_FUZZ_CHECK(again && same(*again, f));
}

void parse_element(std::string_view e) {
  for (bool with_time : {true, false}) {
    if (auto f = parse_socketcand_frame(e, with_time)) {
      ARMOP_FUZZ_CHECK(f->dlc <= 8);
      check_round_trip(*f);
    }
  }
  if (e.rfind("frame ", 0) == 0) (void)parse_socketcand_frame(e.substr(6), true);
  if (e.rfind("send ", 0) == 0) (void)parse_socketcand_frame(e.substr(5), false);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  // The first byte: the chunk size the "network" delivers (1..32 bytes per read).
  const std::size_t chunk = 1 + data[0] % 32;
  SocketcandReader reader;
  for (std::size_t at = 1; at < size; at += chunk) {
    const std::size_t n = std::min(chunk, size - at);
    reader.feed(reinterpret_cast<const char*>(data + at), n);
    while (auto e = reader.next()) parse_element(*e);
    ARMOP_FUZZ_CHECK(reader.buffered() <= SocketcandReader::kMaxBuffered);
  }
  return 0;
}
