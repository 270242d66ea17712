#include "armop/server/tokens.hpp"

#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>

#include "armop/model/error.hpp"
#include "armop/server/files.hpp"

namespace armop {

namespace {

constexpr std::size_t kTokenBytes = 32;
constexpr std::size_t kMaxFileBytes = 4096;

std::string errno_text() { return std::strerror(errno); }

[[noreturn]] void io_error(const std::string& path, const std::string& what) {
  throw Error(ErrorKind::Io, "", path + ": " + what);
}

// A token grants control of a robot arm: it comes from the kernel's CSPRNG, not a seeded PRNG.
std::string random_token() { return random_hex(kTokenBytes); }

bool is_token(const std::string& s) {
  if (s.size() != 2 * kTokenBytes) return false;
  for (char c : s) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  int get() const { return fd_; }

 private:
  int fd_;
};

// Reads an existing tokens file; false when it does not exist. The mode is
// checked on the opened descriptor, so the file checked is the file read.
bool read_tokens(const std::string& path, AccessTokens& out) {
  const Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW));
  if (fd.get() < 0) {
    if (errno == ENOENT) return false;
    io_error(path, "cannot open (" + errno_text() + ")");
  }
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) io_error(path, "cannot stat (" + errno_text() + ")");
  if (!S_ISREG(st.st_mode)) io_error(path, "not a regular file");
  if (st.st_uid != ::geteuid()) {
    io_error(path, "the access tokens belong to uid " + std::to_string(st.st_uid) +
                       ", not to this user: whoever wrote them knows them. Delete the file to "
                       "create new tokens");
  }
  if ((st.st_mode & 077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%03o", static_cast<unsigned>(st.st_mode & 0777));
    io_error(path, std::string("the access tokens are readable by group or others (mode ") + mode +
                       "); run: chmod 600 " + path +
                       " (or delete it for new tokens if others may have read them)");
  }
  if (st.st_size > static_cast<off_t>(kMaxFileBytes)) io_error(path, "larger than 4 KiB");
  std::string text(static_cast<std::size_t>(st.st_size), '\0');
  std::size_t got = 0;
  while (got < text.size()) {
    const ssize_t n = ::read(fd.get(), text.data() + got, text.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) io_error(path, "read failed (" + errno_text() + ")");
    got += static_cast<std::size_t>(n);
  }
  const auto j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  const auto field = [&](const char* key) {
    if (!j.is_object() || !j.contains(key) || !j[key].is_string() ||
        !is_token(j[key].get<std::string>())) {
      throw Error(
          ErrorKind::InvalidInput, key,
          path + ": " + key +
              " must be 64 lowercase hex characters (delete the file to create new tokens)");
    }
    return j[key].get<std::string>();
  };
  out.operator_token = field("operator_token");
  out.viewer_token = field("viewer_token");
  if (out.operator_token == out.viewer_token) {
    throw Error(ErrorKind::InvalidInput, "viewer_token",
                path + ": operator_token and viewer_token must differ");
  }
  return true;
}

// Writes a private temporary file and links it into place: link() fails if the file appeared
// meanwhile (a second server starting at the same time), and then that file's tokens win, so two
// processes never run with different tokens from one directory. Returns false in that case.
bool create_tokens(const std::string& path, const AccessTokens& t) {
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  ::unlink(tmp.c_str());  // a leftover of a crashed start with our pid
  const std::string text =
      nlohmann::json{{"operator_token", t.operator_token}, {"viewer_token", t.viewer_token}}.dump(
          2) +
      "\n";
  {
    const Fd fd(::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, 0600));
    if (fd.get() < 0) io_error(tmp, "cannot create (" + errno_text() + ")");
    // The umask can only remove bits, but say 0600 explicitly in case the file system adds some.
    bool ok = ::fchmod(fd.get(), 0600) == 0;
    std::size_t put = 0;
    while (ok && put < text.size()) {
      const ssize_t n = ::write(fd.get(), text.data() + put, text.size() - put);
      if (n < 0 && errno == EINTR) continue;
      ok = n > 0;
      if (ok) put += static_cast<std::size_t>(n);
    }
    ok = ok && ::fsync(fd.get()) == 0;
    if (!ok) {
      const std::string why = errno_text();
      ::unlink(tmp.c_str());
      io_error(tmp, "write failed (" + why + ")");
    }
  }
  const bool linked = ::link(tmp.c_str(), path.c_str()) == 0;
  const int link_errno = errno;
  ::unlink(tmp.c_str());
  if (!linked) {
    if (link_errno == EEXIST) return false;
    io_error(path, std::string("cannot create (") + std::strerror(link_errno) + ")");
  }
  return true;
}

}  // namespace

const char* to_string(Role role) {
  switch (role) {
    case Role::None:
      return "none";
    case Role::Viewer:
      return "viewer";
    case Role::Operator:
      return "operator";
  }
  return "none";
}

AccessTokens load_or_create_tokens(const std::string& data_dir) {
  make_private_dirs(data_dir);
  const std::string path = data_dir + "/tokens.json";
  AccessTokens t;
  if (read_tokens(path, t)) return t;
  t.operator_token = random_token();
  do {
    t.viewer_token = random_token();
  } while (t.viewer_token == t.operator_token);
  if (create_tokens(path, t)) return t;
  if (!read_tokens(path, t)) io_error(path, "vanished while being created");
  return t;
}

namespace {
// Equal-length comparison whose time does not depend on where the first difference is, so a
// client cannot find a token byte by byte from response times. The length is not secret (always
// 64), so an unequal length may return early.
bool equal_constant_time(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  }
  return diff == 0;
}
}  // namespace

Role role_of(const AccessTokens& tokens, std::string_view presented) {
  if (presented.empty()) return Role::None;
  // Both comparisons always run: which token matched must not show in the timing either.
  const bool op =
      !tokens.operator_token.empty() && equal_constant_time(presented, tokens.operator_token);
  const bool view =
      !tokens.viewer_token.empty() && equal_constant_time(presented, tokens.viewer_token);
  if (op) return Role::Operator;
  if (view) return Role::Viewer;
  return Role::None;
}

}  // namespace armop
