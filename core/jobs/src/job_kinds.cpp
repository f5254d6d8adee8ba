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

Error unknown_job_kind() {
  std::string names;
  const auto& kinds = job_kinds();
  for (std::size_t i = 0; i < kinds.size(); ++i)
    names += (i == 0 ? "" : i + 1 == kinds.size() ? " or " : ", ") + std::string(kinds[i]->name);
  return invalid_argument("kind", "job kind must be " + names);
}

}  // namespace dem::jobs::detail
