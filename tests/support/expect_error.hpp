#pragma once
// Checks the armop::Error a statement throws: its kind and field are what the front ends
// translate (exit code, HTTP status, flag or JSON field), so a test of a conversion checks them,
// not just that something was thrown.
#include <gtest/gtest.h>

#include <optional>

#include "armop/model/error.hpp"

namespace armop::test {

/// The armop::Error that `f` throws; nullopt (and a test failure) if it throws nothing or
/// something else.
template <class F>
std::optional<Error> thrown_error(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected an armop::Error, got another exception: " << e.what();
    return std::nullopt;
  }
  ADD_FAILURE() << "expected an armop::Error, nothing was thrown";
  return std::nullopt;
}

}  // namespace armop::test

/// EXPECT_THROW for armop::Error that also checks its kind and field.
#define EXPECT_ERROR(statement, expected_kind, expected_field)                         \
  do {                                                                                 \
    const auto armop_error_ = ::armop::test::thrown_error([&] { (void)(statement); }); \
    if (armop_error_) {                                                                \
      EXPECT_EQ(armop_error_->kind(), expected_kind) << armop_error_->what();          \
      EXPECT_EQ(armop_error_->field(), expected_field) << armop_error_->what();        \
    }                                                                                  \
  } while (0)
