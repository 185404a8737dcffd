// Error channels shared by every module (Ceres-like):
//   - programmer errors: HOPPER_CHECK(cond) << "context"; aborts with file:line and message;
//   - bad user input: throw InputError("file:line: key = value violates rule"); apps exit 2;
//   - numerical failure (NaN, instability, no convergence): NumericalError or a status field in
//     the result struct; apps exit 3.
// The message of an InputError is complete: it names the file, line/key/column, the value found
// and what was expected, so apps print it as is.
#pragma once

#include <cstdlib>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hopper {

// Bad usage or input (exit status 2).
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message) : std::runtime_error(message) {}
};

// Numerical failure: instability, NaN/Inf, no convergence (exit status 3).
class NumericalError : public std::runtime_error {
 public:
  explicit NumericalError(const std::string& message) : std::runtime_error(message) {}
};

// Exit statuses of every hopper command.
inline constexpr int kExitOk = 0;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitNumerical = 3;

namespace detail {
// Collects the streamed message of a failed check and aborts when destroyed.
class CheckFailure {
 public:
  CheckFailure(const char* file, int line, const char* condition) {
    stream_ << file << ":" << line << ": check failed: " << condition << " ";
  }
  [[noreturn]] ~CheckFailure() {
    std::cerr << stream_.str() << std::endl;
    std::abort();
  }
  std::ostream& stream() { return stream_; }

 private:
  std::ostringstream stream_;
};
}  // namespace detail

}  // namespace hopper

// Programmer-error check: HOPPER_CHECK(i < n) << "i = " << i;
#define HOPPER_CHECK(condition) \
  if (condition) {              \
  } else                        \
    ::hopper::detail::CheckFailure(__FILE__, __LINE__, #condition).stream()
