// The connection gate's request-head scanning (server/src/http/connection_gate.hpp): which pool a
// request goes to and when the gate has all of it. The gate's behaviour on sockets is tested at
// the user's level in http_abuse_test.cpp.
#include "../../server/src/http/connection_gate.hpp"

#include <gtest/gtest.h>

#include <string>

namespace armop::http {
namespace {

constexpr std::size_t kHead = 64 << 10, kBody = 64 << 10;

HeadScan scan(const std::string& s) { return scan_head(s, kHead, kBody); }

TEST(ConnectionGate, OnlyTheTwoStopRoutesGoToTheStopPool) {
  EXPECT_EQ(lane_of("POST /api/stop HTTP/1.1"), Lane::Stop);
  EXPECT_EQ(lane_of("POST /api/stop?x=1 HTTP/1.1"), Lane::Stop);
  EXPECT_EQ(lane_of("POST /api/runs/run_00000000abcd/stop HTTP/1.1"), Lane::Stop);
  EXPECT_EQ(lane_of("GET /api/events?token=ab HTTP/1.1"), Lane::Stream);
  for (const char* other :
       {"GET /api/stop HTTP/1.1", "POST /api/stopx HTTP/1.1", "POST /api/runs//stop HTTP/1.1",
        "POST /api/runs/a/b/stop HTTP/1.1", "POST /api/runs/stop HTTP/1.1",
        "POST /api/events HTTP/1.1", "GET /api/events/x HTTP/1.1", "GET / HTTP/1.1", "POST"}) {
    EXPECT_EQ(lane_of(other), Lane::General) << other;
  }
}

TEST(ConnectionGate, AHeadIsCompleteAtItsBlankLineAndABodyWhenItHasArrived) {
  const std::string get = "GET /api/status HTTP/1.1\r\nHost: h\r\n";
  EXPECT_FALSE(scan(get).complete);
  EXPECT_FALSE(scan(get + "\r").complete);
  const HeadScan g = scan(get + "\r\n");
  EXPECT_TRUE(g.complete);
  EXPECT_FALSE(g.streamed_body);
  EXPECT_EQ(g.request_bytes, get.size() + 2);
  EXPECT_EQ(g.lane, Lane::General);
  // A pipelined request after it is not part of it.
  EXPECT_EQ(scan(get + "\r\n" + get).request_bytes, get.size() + 2);

  const std::string stop = "POST /api/stop HTTP/1.1\r\ncontent-LENGTH: 4\r\n\r\n";
  EXPECT_FALSE(scan(stop + "{}").complete);
  const HeadScan s = scan(stop + "{}  ");
  EXPECT_TRUE(s.complete);
  EXPECT_EQ(s.lane, Lane::Stop);
  EXPECT_EQ(s.request_bytes, stop.size() + 4);
  // No length: no body (RFC 9112), complete at the blank line.
  EXPECT_TRUE(scan("POST /api/stop HTTP/1.1\r\n\r\n").complete);
}

TEST(ConnectionGate, BodiesTheGateDoesNotBufferStreamOnTheGeneralPool) {
  for (const std::string& h : {std::string("Transfer-Encoding: chunked"),
                               std::string("Expect: 100-continue"),
                               "Content-Length: " + std::to_string(kBody + 1),
                               std::string("Content-Length: 12x")}) {
    const HeadScan s = scan("POST /api/stop HTTP/1.1\r\n" + h + "\r\n\r\n");
    EXPECT_TRUE(s.complete) << h;
    EXPECT_TRUE(s.streamed_body) << h;
    EXPECT_EQ(s.lane, Lane::General) << h;  // a Stop that would wait for its client
  }
}

TEST(ConnectionGate, MalformedAndOversizedHeadsAreRecognisedEarly) {
  for (const char* bad : {"\r\n", "garbage\r\n", "GET /\r\n", "GET / HTTP/1.1\n", "GET / FTP/1\r\n"}) {
    const HeadScan s = scan(bad);
    EXPECT_TRUE(s.complete && s.malformed) << bad;  // httplib answers 400 at once
  }
  EXPECT_TRUE(scan("GET / HTTP/1.1\r\nX: " + std::string(kHead, 'a')).too_large);
  EXPECT_TRUE(scan(std::string(kHead + 1, 'a')).too_large);
  EXPECT_FALSE(scan("GET / HTTP/1.1\r\nX: " + std::string(1000, 'a')).too_large);
  // A header line without CR does not end the head (httplib skips it); the CRLF line does.
  EXPECT_FALSE(scan("GET / HTTP/1.1\r\nA: b\n").complete);
  EXPECT_TRUE(scan("GET / HTTP/1.1\r\nA: b\n\r\n").complete);
}

}  // namespace
}  // namespace armop::http
