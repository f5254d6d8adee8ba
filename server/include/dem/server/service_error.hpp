#pragma once
// Errors as values inside the service. dem::Error (core) has no NOT_FOUND or
// RESOURCE_EXHAUSTED, which the queue and the store need, so the service carries its own
// code; the conversion to grpc::Status happens once, in service.cpp.
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace dem::server {

struct ServiceError {
  enum class Code {
    kInvalidArgument,
    kNotFound,
    kResourceExhausted,
    kFailedPrecondition,
    kUnavailable,
    kCancelled,
    kInternal,
    kUnauthenticated,
    kPermissionDenied,
    kAlreadyExists,
  };
  Code code = Code::kInternal;
  std::string field;    // the offending input, e.g. "params.rps" or "axes[1].values"
  std::string message;  // a sentence a user understands

  std::string to_string() const { return field.empty() ? message : field + ": " + message; }
};

inline ServiceError invalid(std::string field, std::string message) {
  return {ServiceError::Code::kInvalidArgument, std::move(field), std::move(message)};
}
inline ServiceError not_found(std::string field, std::string message) {
  return {ServiceError::Code::kNotFound, std::move(field), std::move(message)};
}
inline ServiceError exhausted(std::string field, std::string message) {
  return {ServiceError::Code::kResourceExhausted, std::move(field), std::move(message)};
}
inline ServiceError internal(std::string message) {
  return {ServiceError::Code::kInternal, {}, std::move(message)};
}

// A value or a ServiceError.
template <class T>
class [[nodiscard]] Expected {
 public:
  Expected(T value) : v_(std::move(value)) {}          // NOLINT: implicit by design
  Expected(ServiceError e) : v_(std::move(e)) {}       // NOLINT
  bool ok() const { return std::holds_alternative<T>(v_); }
  T& value() { return std::get<T>(v_); }
  const T& value() const { return std::get<T>(v_); }
  T& operator*() { return value(); }
  const T& operator*() const { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  const ServiceError& error() const { return std::get<ServiceError>(v_); }

 private:
  std::variant<T, ServiceError> v_;
};

// Success or a ServiceError.
class [[nodiscard]] Outcome {
 public:
  Outcome() = default;
  Outcome(ServiceError e) : error_(std::move(e)) {}  // NOLINT
  bool ok() const { return !error_.has_value(); }
  const ServiceError& error() const { return *error_; }

 private:
  std::optional<ServiceError> error_;
};

}  // namespace dem::server
