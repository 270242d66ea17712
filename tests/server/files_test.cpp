// The command fronts' file helpers: a failure is an Io error on the field the caller named, so
// the CLI can put the flag in front of the message.
#include "armop/server/files.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "expect_error.hpp"

namespace armop {
namespace {

TEST(Files, FailuresAreIoErrorsOnTheCallersField) {
  const std::string missing = (std::filesystem::temp_directory_path() /
                               ("armop-files-test-" + std::to_string(::getpid())) / "none.svg")
                                  .string();
  EXPECT_ERROR((void)read_file(missing, "svg"), ErrorKind::Io, "svg");
  EXPECT_ERROR((void)read_file(missing), ErrorKind::Io, "");
  EXPECT_ERROR(write_file_atomically(missing, "x", "out"), ErrorKind::Io, "out");
  try {
    (void)read_file(missing, "svg");
    ADD_FAILURE() << "read a missing file";
  } catch (const FileError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(missing + ": cannot open", 0), 0u) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(missing));
}

}  // namespace
}  // namespace armop
