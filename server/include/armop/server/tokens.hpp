#pragma once
// Access tokens of the operator server: one that may command the arm (operator) and one that may
// only watch (viewer). They live in `<data_dir>/tokens.json` ({"operator_token": "...",
// "viewer_token": "..."}, 64 lowercase hex each), created at first start and kept across restarts
// so bookmarked links keep working; delete the file to rotate both.
#include <string>
#include <string_view>

namespace armop {

enum class Role { None, Viewer, Operator };
/// "none" | "viewer" | "operator"
const char* to_string(Role role);

struct AccessTokens {
  std::string operator_token, viewer_token;
};

/// Loads <data_dir>/tokens.json, or creates it at first start (two random 32-byte tokens as 64 hex
/// chars, written atomically with permissions 0600; data_dir is created 0700 if missing). Kept
/// across restarts. Refuses (Error Io) a tokens file readable by group/others, naming the chmod to
/// run; a malformed file is Error InvalidInput naming the file.
AccessTokens load_or_create_tokens(const std::string& data_dir);

/// Role of a presented token (constant-time comparison); None for empty/unknown.
Role role_of(const AccessTokens& tokens, std::string_view presented);

}  // namespace armop
