// A small Result<T>: errors are values at library edges; mains decide what to do.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace raf {

// What kind of failure: a main chooses its exit code from it, a caller
// tells "try again" from "fix the input". The message says what to do.
enum class ErrorCode {
  Failed,       // an operation did not succeed (the message says why)
  Config,       // a configuration file or option is wrong: fix it and restart
  Invalid,      // an input (a message, a request, a file's content) is malformed
  NotFound,     // a file, a camera, an id that does not exist
  Unavailable,  // a device or peer that may come back: retry
  TooLarge,     // an input over its limit
  Refused,      // not allowed (a key, a role)
};

struct Error {
  std::string message;
  ErrorCode code = ErrorCode::Failed;
};

inline const char* to_string(ErrorCode code) {
  switch (code) {
    case ErrorCode::Failed:
      return "failed";
    case ErrorCode::Config:
      return "config";
    case ErrorCode::Invalid:
      return "invalid";
    case ErrorCode::NotFound:
      return "not_found";
    case ErrorCode::Unavailable:
      return "unavailable";
    case ErrorCode::TooLarge:
      return "too_large";
    case ErrorCode::Refused:
      return "refused";
  }
  return "failed";
}

// The process exit code for an error that ends a main: 2 for what the
// operator must fix in the configuration or the command line, else 1.
inline int exit_code(const Error& e) {
  return e.code == ErrorCode::Config ? 2 : 1;
}

template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}      // NOLINT(google-explicit-constructor)
  Result(Error error) : v_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool ok() const { return std::holds_alternative<T>(v_); }
  explicit operator bool() const { return ok(); }

  T& value() & { return std::get<T>(v_); }
  const T& value() const& { return std::get<T>(v_); }
  T&& value() && { return std::get<T>(std::move(v_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

  const Error& error() const { return std::get<Error>(v_); }

 private:
  std::variant<T, Error> v_;
};

// Result<void>: success or an error.
struct Ok {};
using Status = Result<Ok>;

inline Error make_error(std::string message, ErrorCode code = ErrorCode::Failed) {
  return Error{std::move(message), code};
}

}  // namespace raf
