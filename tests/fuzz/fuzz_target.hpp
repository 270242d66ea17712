#pragma once
// What every fuzz target in tests/fuzz/ shares: the libFuzzer entry point's signature, the input as
// text, and the one way a target reports a broken property (an abort the fuzzer and the replay
// both see; assert() would vanish in the Release replay build).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace armop::fuzz {

inline std::string_view text_of(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

/// A property the code under test promises was broken by this input.
[[noreturn]] inline void violated(const char* what) {
  std::fprintf(stderr, "fuzz property violated: %s\n", what);
  std::abort();
}

#define ARMOP_FUZZ_CHECK(cond)                   \
  do {                                           \
    if (!(cond)) ::armop::fuzz::violated(#cond); \
  } while (0)

}  // namespace armop::fuzz
