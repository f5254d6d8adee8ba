#pragma once
// The checks resolve_spec and each job kind's validate() make on a spec's Params: each
// error names the field ("params.rps") and states the allowed range. Internal to dem_jobs.
#include <cmath>
#include <initializer_list>
#include <span>
#include <sstream>
#include <string>

#include "dem/types.hpp"
#include "dem/v1/spec.pb.h"

namespace dem::jobs::detail {

inline const google::protobuf::FieldDescriptor* params_field(const char* name) {
  return v1::Params::descriptor()->FindFieldByName(name);
}

// True when the field was given (or filled by a default already).
inline bool is_set(const v1::Params& p, const char* name) {
  return p.GetReflection()->HasField(p, params_field(name));
}

// A number as an error message shows it.
inline std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Range checks; each names the field and states the range.
class Checker {
 public:
  explicit Checker(const v1::Params& p) : p_(p) {}
  double get(const char* name) const { return p_.GetReflection()->GetDouble(p_, params_field(name)); }
  // lo < v <= hi (open below) or lo <= v <= hi (closed), always finite.
  Status range(const char* name, double lo, double hi, bool open_below, const char* unit) const {
    const double v = get(name);
    const bool ok = std::isfinite(v) && (open_below ? v > lo : v >= lo) && v <= hi;
    if (ok) return Status::Ok();
    std::string msg = std::isfinite(v) ? "is " + num(v) : "is not a finite number";
    msg += "; it must lie in " + std::string(open_below ? "(" : "[") + num(lo) + ", " + num(hi) + "]";
    if (*unit) msg += std::string(" ") + unit;
    return invalid_argument(std::string("params.") + name, msg);
  }

 private:
  const v1::Params& p_;
};

#define DEM_CHECK(expr)                 \
  do {                                  \
    if (Status s_ = (expr); !s_.ok()) return s_.error(); \
  } while (0)


// A string field that must be one of `allowed`.
inline Status check_one_of(const v1::Params& p, const char* name, std::span<const char* const> allowed) {
  const std::string v = p.GetReflection()->GetString(p, params_field(name));
  std::string list;
  for (const char* a : allowed) {
    if (v == a) return Status::Ok();
    list += (list.empty() ? "" : ", ") + std::string(a);
  }
  return invalid_argument(std::string("params.") + name, "is \"" + v + "\"; it must be one of " + list);
}
inline Status check_one_of(const v1::Params& p, const char* name, std::initializer_list<const char*> allowed) {
  return check_one_of(p, name, std::span<const char* const>(allowed.begin(), allowed.size()));
}

}  // namespace dem::jobs::detail
