// Status and Result<T>: expected outcomes as values at module, process and network boundaries.
//
// Contract: a Status is either ok() or carries a code and a one-line message that names the
// offending file or field ("robot.yaml: end_effectors.right.link: no link 'r_hand' in URDF").
// Result<T> holds either a value or a non-ok Status. Neither throws. Invariant violations inside
// the library (programming errors) use POISE_DEMAND, which aborts with file:line; bad *input* must
// never reach a POISE_DEMAND: validate it and return a Status instead.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <utility>

namespace poise {

enum class StatusCode { kOk = 0, kInvalidArgument, kNotFound, kFailedPrecondition, kDataLoss, kInternal, kDeadlineExceeded, kCancelled, kUnavailable };

class Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status Ok() { return {}; }
  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // Prefixes the message with context, e.g. the file name: "robot.yaml: " + message.
  Status withContext(const std::string& context) const {
    return ok() ? *this : Status(code_, context + ": " + message_);
  }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status invalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status notFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status dataLoss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }

template <typename T>
class Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {
    if (status_.ok()) status_ = Status(StatusCode::kInternal, "Result constructed from an ok Status without a value");
  }
  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() { return *value_; }
  const T& operator*() const { return *value_; }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace poise

// Always-on invariant check for programming errors (not for input validation).
#define POISE_DEMAND(cond)                                                                    \
  do {                                                                                        \
    if (!(cond)) {                                                                            \
      std::fprintf(stderr, "%s:%d: invariant failed: %s\n", __FILE__, __LINE__, #cond);       \
      std::abort();                                                                           \
    }                                                                                         \
  } while (0)

#define POISE_RETURN_IF_ERROR(expr)      \
  do {                                   \
    ::poise::Status _st = (expr);        \
    if (!_st.ok()) return _st;           \
  } while (0)
