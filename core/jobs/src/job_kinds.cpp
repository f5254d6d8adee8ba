#include "job_kinds.hpp"

namespace dem::jobs::detail {

const std::vector<const JobKindInfo*>& job_kinds() {
  static const std::vector<const JobKindInfo*> kKinds = {&repose_kind(), &short_feeder_kind(), &long_feeder_kind()};
  return kKinds;
}

const JobKindInfo* find_job_kind(v1::JobKind kind) {
  for (const JobKindInfo* k : job_kinds())
    if (k->kind == kind) return k;
  return nullptr;
}

}  // namespace dem::jobs::detail
