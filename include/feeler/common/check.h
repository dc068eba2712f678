// Always-on checks for programmer errors (the first of the three levels of
// errors: a broken precondition in the calling code, never bad user input).
//
//   FEELER_CHECK(options.IsValid(&error)) << "WallMap: " << error;
//
// When the condition is false, prints
//   <file>:<line>: check failed: <condition>: <message>
// to stderr and aborts, in every build type (Release included). The message
// is optional and is evaluated only on failure, so a passing check costs one
// branch and never allocates (the online path can use it).
#pragma once

#include <ostream>
#include <sstream>

namespace feeler::common::internal {

// Collects the message of a failed check; its destructor prints and aborts.
class CheckFailure {
 public:
  CheckFailure(const char* file, int line, const char* condition);
  CheckFailure(const CheckFailure&) = delete;
  CheckFailure& operator=(const CheckFailure&) = delete;
  [[noreturn]] ~CheckFailure();
  std::ostream& stream() { return message_; }

 private:
  const char* file_;
  int line_;
  const char* condition_;
  std::ostringstream message_;
};

// Turns the stream expression into void so that both arms of the macro's
// conditional have the same type.
struct Voidify {
  void operator&(std::ostream&) {}
};

}  // namespace feeler::common::internal

#define FEELER_CHECK(condition)                                                      \
  (condition)                                                                        \
      ? static_cast<void>(0)                                                         \
      : ::feeler::common::internal::Voidify() &                                      \
            ::feeler::common::internal::CheckFailure(__FILE__, __LINE__, #condition) \
                .stream()
