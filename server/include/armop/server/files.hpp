#pragma once
// File helpers for the command fronts: bounded reads and all-or-nothing writes (a failed command
// leaves no half-written output behind).
#include <cstddef>
#include <stdexcept>
#include <string>

namespace armop {

class FileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Reads a whole file; FileError if it cannot be read or exceeds max_bytes.
std::string read_file(const std::string& path, std::size_t max_bytes = 64u << 20);
/// Writes to "<path>.tmp-<pid>" and renames over `path`; FileError on failure (no file left).
void write_file_atomically(const std::string& path, const std::string& contents);

/// mkdir -p with mode 0700 for every directory it creates (existing ones are left as they are).
/// Throws armop::Error{Io, "data_dir"} naming the directory.
void make_private_dirs(const std::string& dir);

/// `bytes` bytes from the kernel's CSPRNG as 2*bytes lowercase hex characters (ids, tokens: they
/// must be unguessable, not only unique). Throws armop::Error{Io}.
std::string random_hex(std::size_t bytes);

}  // namespace armop
