#pragma once
// The typed error at armop's library boundary. A library says what went wrong in the operator's
// words and which input field it concerns; each front end translates: the CLI maps `field` to its
// flag and `kind` to an exit code, the HTTP API maps `field` to a JSON field and `kind` to a
// status. Libraries never name CLI flags or HTTP details.
#include <stdexcept>
#include <string>
#include <utility>

namespace armop {

enum class ErrorKind {
  InvalidRequest,  ///< the request contradicts itself or a value is out of range (CLI 2, HTTP 400)
  InvalidInput,    ///< an input document is malformed: SVG, CSV, YAML, mesh (CLI 1, HTTP 400)
  Infeasible,  ///< well-formed but cannot be done: unreachable, over the limits (CLI 1, HTTP 400)
  NotFound,    ///< a referenced object does not exist (CLI 1, HTTP 404)
  Conflict,    ///< not in this state: a run is active, the robot faults (CLI 1, HTTP 409)
  TooLarge,    ///< over a size limit (CLI 1, HTTP 413)
  Io,          ///< a file or device failed (CLI 1, HTTP 500)
  Cancelled,   ///< the caller cancelled the work (CLI 1, HTTP 409)
  /// the server cannot take more of this now (a bounded queue is full); the same request may
  /// succeed later (CLI 1, HTTP 503 with Retry-After)
  Unavailable,
  /// not the caller's doing: an unexpected exception (a bug, memory exhausted) (CLI 1, HTTP 500;
  /// the details go to the log, the answer says only this)
  Internal,
};

const char* to_string(ErrorKind kind);

class Error : public std::runtime_error {
 public:
  /// `field` names the input in the library's words ("duration", "tolerance", "path_id", "dt");
  /// empty when no single field is at fault. `message` is a sentence for the operator.
  Error(ErrorKind kind, std::string field, const std::string& message)
      : std::runtime_error(message), kind_(kind), field_(std::move(field)) {}
  ErrorKind kind() const { return kind_; }
  const std::string& field() const { return field_; }

 private:
  ErrorKind kind_;
  std::string field_;
};

}  // namespace armop
