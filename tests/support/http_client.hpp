#pragma once
// The HTTP tests' client for one `armop serve` child on loopback (ServeProcess): timeouts that
// only keep a broken server from hanging the suite.
#include <httplib.h>

namespace armop::test {

inline httplib::Client loopback_client(int port) {
  httplib::Client c("127.0.0.1", port);
  c.set_connection_timeout(30, 0);
  c.set_read_timeout(120, 0);
  c.set_write_timeout(120, 0);
  return c;
}

}  // namespace armop::test
