#pragma once
// Basic types shared by the whole core: 3-vectors and errors as values.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace dem {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// An error that crosses a module boundary as a value (no exceptions in hot code): the one
// error type of the core, the jobs, the loop and the service. `field` names the offending
// input where there is one, so a service can answer INVALID_ARGUMENT naming it.
struct Error {
  enum class Code {
    kInvalidArgument,
    kFailedPrecondition,
    kNumericalFailure,  // a run blew up (NaN, a runaway speed)
    kIo,
    kCancelled,
    kInternal,
    // The service's: a job, sweep or file that is not there; a quota or bound reached; a
    // server draining; no or a wrong token; a role without the right; a name taken.
    kNotFound,
    kResourceExhausted,
    kUnavailable,
    kUnauthenticated,
    kPermissionDenied,
    kAlreadyExists,
  };
  Code code = Code::kInternal;
  std::string field;    // e.g. "material.restitution"; empty when not about one input
  std::string message;  // a sentence a user understands

  std::string to_string() const { return field.empty() ? message : field + ": " + message; }
};

inline Error invalid_argument(std::string field, std::string message) {
  return Error{Error::Code::kInvalidArgument, std::move(field), std::move(message)};
}

// Status: success, or an Error.
class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(Error e) : error_(std::move(e)) {}  // NOLINT: implicit by design
  bool ok() const { return !error_.has_value(); }
  const Error& error() const { return *error_; }
  static Status Ok() { return {}; }

 private:
  std::optional<Error> error_;
};

// Result<T>: a value or an Error.
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}  // NOLINT
  Result(Error e) : v_(std::move(e)) {}      // NOLINT
  bool ok() const { return std::holds_alternative<T>(v_); }
  T& value() { return std::get<T>(v_); }
  const T& value() const { return std::get<T>(v_); }
  T& operator*() { return value(); }
  const T& operator*() const { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  const Error& error() const { return std::get<Error>(v_); }
  Status status() const { return ok() ? Status() : Status(error()); }

 private:
  std::variant<T, Error> v_;
};

constexpr double kPi = 3.14159265358979323846;

}  // namespace dem
