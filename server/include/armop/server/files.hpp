#pragma once
// File helpers for the command fronts: bounded reads and all-or-nothing writes (a failed command
// leaves no half-written output behind).
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/error.hpp"

namespace armop {

/// A file that cannot be read or written: Io on `field`, the input that named the path (empty
/// if the caller did not say).
class FileError : public Error {
 public:
  explicit FileError(const std::string& message, std::string field = {})
      : Error(ErrorKind::Io, std::move(field), message) {}
};

/// Reads a whole file; FileError on `field` if it cannot be read or exceeds max_bytes.
std::string read_file(const std::string& path, std::string_view field = {},
                      std::size_t max_bytes = 64u << 20);
/// Writes to "<path>.tmp-<pid>" and renames over `path`; FileError on `field` on failure (no
/// file left).
void write_file_atomically(const std::string& path, const std::string& contents,
                           std::string_view field = {});

/// mkdir -p with mode 0700 for every directory it creates (existing ones are left as they are).
/// Throws armop::Error{Io, "data_dir"} naming the directory.
void make_private_dirs(const std::string& dir);

/// The operator server's data directory (`armop serve --data`), made private before anything is
/// read from or written to it: created 0700 if missing; an existing one must belong to this user
/// (else Error{Io, "data_dir"} naming the owner, and nothing is changed), and the directory and
/// the files armop keeps in it (armop.db with its -wal/-shm journals, armop.lock) are narrowed to
/// 0700 / 0600 when group or others had access; each narrowing is returned as a warning sentence.
/// A file there that is not a regular file, or not this user's, is refused the same way. The
/// tokens file is left to load_or_create_tokens, which refuses it when others could read it.
std::vector<std::string> secure_data_dir(const std::string& dir);

/// `bytes` bytes from the kernel's CSPRNG as 2*bytes lowercase hex characters (ids, tokens: they
/// must be unguessable, not only unique). Throws armop::Error{Io}.
std::string random_hex(std::size_t bytes);

}  // namespace armop
