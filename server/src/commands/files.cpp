#include "armop/server/files.hpp"

#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "armop/model/error.hpp"

namespace armop {

std::string read_file(const std::string& path, std::string_view field, std::size_t max_bytes) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in)
    throw FileError(path + ": cannot open (" + std::strerror(errno) + ")", std::string(field));
  const auto size = static_cast<std::size_t>(in.tellg());
  if (size > max_bytes) {
    throw FileError(path + ": file is " + std::to_string(size) +
                        " bytes, larger than the limit of " + std::to_string(max_bytes),
                    std::string(field));
  }
  std::string data(size, '\0');
  in.seekg(0);
  in.read(data.data(), static_cast<std::streamsize>(size));
  if (!in) throw FileError(path + ": read failed", std::string(field));
  return data;
}

void write_file_atomically(const std::string& path, const std::string& contents,
                           std::string_view field) {
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out)
      throw FileError(path + ": cannot write (" + std::strerror(errno) + ")", std::string(field));
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.flush();
    if (!out) {
      std::remove(tmp.c_str());
      throw FileError(path + ": write failed", std::string(field));
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    throw FileError(path + ": cannot replace (" + why + ")", std::string(field));
  }
}

void make_private_dirs(const std::string& dir) {
  if (dir.empty()) throw Error(ErrorKind::Io, "data_dir", "the data directory is empty");
  for (std::size_t pos = 1; pos <= dir.size(); ++pos) {
    if (pos != dir.size() && dir[pos] != '/') continue;
    const std::string part = dir.substr(0, pos);
    if (::mkdir(part.c_str(), 0700) != 0 && errno != EEXIST) {
      throw Error(ErrorKind::Io, "data_dir",
                  part + ": cannot create directory (" + std::strerror(errno) + ")");
    }
  }
}

namespace {

std::string octal_mode(mode_t m) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04o", static_cast<unsigned>(m & 07777));
  return buf;
}

[[noreturn]] void not_ours(const std::string& path, const struct stat& st) {
  throw Error(ErrorKind::Io, "data_dir",
              path + " belongs to uid " + std::to_string(st.st_uid) + ", not to this user (uid " +
                  std::to_string(::geteuid()) +
                  "): its owner could read or replace the access tokens and the run history. "
                  "Use a directory of your own for --data (nothing was changed)");
}

}  // namespace

std::vector<std::string> secure_data_dir(const std::string& dir) {
  make_private_dirs(dir);
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) {
    throw Error(ErrorKind::Io, "data_dir", dir + ": cannot stat (" + std::strerror(errno) + ")");
  }
  if (!S_ISDIR(st.st_mode)) throw Error(ErrorKind::Io, "data_dir", dir + ": not a directory");
  if (st.st_uid != ::geteuid()) not_ours(dir, st);
  // Every check before the first change: a refused directory is left exactly as it was.
  struct Entry {
    std::string path;
    struct stat st;
    bool narrow;  // the tokens file is load_or_create_tokens' business: readable, it is refused
  };
  std::vector<Entry> files;
  for (const char* name : {"armop.db", "armop.db-wal", "armop.db-shm", "armop.lock", "tokens.json"}) {
    const std::string path = dir + "/" + name;
    const bool narrow = std::strcmp(name, "tokens.json") != 0;
    struct stat fst {};
    if (::lstat(path.c_str(), &fst) != 0) {
      if (errno == ENOENT) continue;
      throw Error(ErrorKind::Io, "data_dir", path + ": cannot stat (" + std::strerror(errno) + ")");
    }
    if (!S_ISREG(fst.st_mode)) {
      throw Error(ErrorKind::Io, "data_dir",
                  path + ": not a regular file (a link or a device is never followed; nothing "
                         "was changed)");
    }
    if (fst.st_uid != ::geteuid()) not_ours(path, fst);
    files.push_back({path, fst, narrow});
  }
  std::vector<std::string> warnings;
  if ((st.st_mode & 077) != 0) {
    if (::chmod(dir.c_str(), 0700) != 0) {
      throw Error(ErrorKind::Io, "data_dir",
                  dir + ": cannot chmod 700 (" + std::strerror(errno) + ")");
    }
    warnings.push_back("the data directory " + dir + " was mode " + octal_mode(st.st_mode) +
                       " (group or others could read or change the access tokens and the run "
                       "history); it is now 0700");
  }
  for (const Entry& e : files) {
    if (!e.narrow || (e.st.st_mode & 077) == 0) continue;
    if (::chmod(e.path.c_str(), 0600) != 0) {
      throw Error(ErrorKind::Io, "data_dir",
                  e.path + ": cannot chmod 600 (" + std::strerror(errno) + ")");
    }
    warnings.push_back(e.path + " was mode " + octal_mode(e.st.st_mode) + "; it is now 0600");
  }
  return warnings;
}

std::string random_hex(std::size_t bytes) {
  // getrandom never returns short for <= 256 bytes once the pool is initialised.
  std::vector<unsigned char> b(bytes);
  if (::getrandom(b.data(), b.size(), 0) != static_cast<ssize_t>(b.size())) {
    throw Error(ErrorKind::Io, "", std::string("getrandom failed: ") + std::strerror(errno));
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(2 * bytes);
  for (unsigned char c : b) {
    out += kHex[c >> 4];
    out += kHex[c & 15];
  }
  return out;
}

}  // namespace armop
