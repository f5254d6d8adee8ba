#pragma once
// The service's errors are the core's dem::Error (dem/types.hpp): one type with code, field
// and message from a contact law's validation to a gRPC reply. These build the codes the
// queue and the store use most; the mapping to grpc::Status is made once, in service.cpp.
#include <string>
#include <utility>

#include "dem/types.hpp"

namespace dem::server {

inline Error invalid(std::string field, std::string message) {
  return invalid_argument(std::move(field), std::move(message));
}
inline Error not_found(std::string field, std::string message) {
  return {Error::Code::kNotFound, std::move(field), std::move(message)};
}
inline Error exhausted(std::string field, std::string message) {
  return {Error::Code::kResourceExhausted, std::move(field), std::move(message)};
}
inline Error internal(std::string message) { return {Error::Code::kInternal, {}, std::move(message)}; }

}  // namespace dem::server
