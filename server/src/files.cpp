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

std::string read_file(const std::string& path, std::size_t max_bytes) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw FileError(path + ": cannot open (" + std::strerror(errno) + ")");
  const auto size = static_cast<std::size_t>(in.tellg());
  if (size > max_bytes) {
    throw FileError(path + ": file is " + std::to_string(size) +
                    " bytes, larger than the limit of " + std::to_string(max_bytes));
  }
  std::string data(size, '\0');
  in.seekg(0);
  in.read(data.data(), static_cast<std::streamsize>(size));
  if (!in) throw FileError(path + ": read failed");
  return data;
}

void write_file_atomically(const std::string& path, const std::string& contents) {
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw FileError(path + ": cannot write (" + std::strerror(errno) + ")");
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.flush();
    if (!out) {
      std::remove(tmp.c_str());
      throw FileError(path + ": write failed");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    throw FileError(path + ": cannot replace (" + why + ")");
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
