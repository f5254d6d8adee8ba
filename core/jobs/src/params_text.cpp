#include "dem/jobs/params_text.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>

#include <google/protobuf/text_format.h>

namespace dem::jobs {
namespace {

namespace pb = google::protobuf;

// Text values come from command lines and requests; a bound keeps one value from bloating
// a stored row.
constexpr size_t kMaxValueLength = 256;

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

bool parse_double(std::string_view text, double& out) {
  // strtod needs a terminated string; from_chars for double is not in every libstdc++.
  const std::string s(text);
  if (s.empty() || std::isspace(static_cast<unsigned char>(s.front()))) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && std::isfinite(out);
}

template <class Int>
bool parse_int(std::string_view text, Int& out) {
  const auto* end = text.data() + text.size();
  auto [p, ec] = std::from_chars(text.data(), end, out);
  return ec == std::errc() && p == end && !text.empty();
}

const pb::FieldDescriptor* find_field(std::string_view name) {
  return v1::Params::descriptor()->FindFieldByName(std::string(name));
}

}  // namespace

bool is_param(std::string_view name) { return find_field(name) != nullptr; }

std::vector<std::string> param_names() {
  std::vector<std::string> names;
  const auto* d = v1::Params::descriptor();
  for (int i = 0; i < d->field_count(); ++i) names.push_back(d->field(i)->name());
  return names;
}

Status set_param(v1::Params& params, std::string_view name, std::string_view text, std::string_view field_label) {
  const std::string label = field_label.empty() ? "params." + std::string(name) : std::string(field_label);
  const auto* f = find_field(name);
  if (f == nullptr || f->is_repeated()) {
    return invalid_argument(label, "unknown parameter \"" + std::string(name) +
                                       "\" (the names are the Params fields of spec.proto; see docs/jobs.md)");
  }
  if (text.size() > kMaxValueLength) {
    return invalid_argument(label, "value for " + std::string(name) + " is longer than " +
                                       std::to_string(kMaxValueLength) + " characters");
  }
  const auto* r = params.GetReflection();
  const std::string bad = "cannot parse \"" + std::string(text) + "\" as the " + std::string(f->type_name()) +
                          " value of " + std::string(name) + (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE
                                                                  ? " (a finite number)"
                                                                  : "");
  switch (f->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_DOUBLE:
    case pb::FieldDescriptor::CPPTYPE_FLOAT: {
      double v = 0;
      if (!parse_double(text, v)) return invalid_argument(label, bad);
      if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE)
        r->SetDouble(&params, f, v);
      else
        r->SetFloat(&params, f, static_cast<float>(v));
      return Status::Ok();
    }
    case pb::FieldDescriptor::CPPTYPE_INT64: {
      int64_t v = 0;
      if (!parse_int(text, v)) return invalid_argument(label, bad);
      r->SetInt64(&params, f, v);
      return Status::Ok();
    }
    case pb::FieldDescriptor::CPPTYPE_INT32: {
      int32_t v = 0;
      if (!parse_int(text, v)) return invalid_argument(label, bad);
      r->SetInt32(&params, f, v);
      return Status::Ok();
    }
    case pb::FieldDescriptor::CPPTYPE_UINT64: {
      uint64_t v = 0;
      if (!parse_int(text, v)) return invalid_argument(label, bad);
      r->SetUInt64(&params, f, v);
      return Status::Ok();
    }
    case pb::FieldDescriptor::CPPTYPE_UINT32: {
      uint32_t v = 0;
      if (!parse_int(text, v)) return invalid_argument(label, bad);
      r->SetUInt32(&params, f, v);
      return Status::Ok();
    }
    case pb::FieldDescriptor::CPPTYPE_BOOL: {
      const std::string t = lower(text);
      if (t == "true" || t == "1" || t == "yes" || t == "on") {
        r->SetBool(&params, f, true);
      } else if (t == "false" || t == "0" || t == "no" || t == "off") {
        r->SetBool(&params, f, false);
      } else {
        return invalid_argument(label, bad);
      }
      return Status::Ok();
    }
    case pb::FieldDescriptor::CPPTYPE_STRING:
      r->SetString(&params, f, std::string(text));
      return Status::Ok();
    case pb::FieldDescriptor::CPPTYPE_ENUM: {
      const auto* v = f->enum_type()->FindValueByName(std::string(text));
      if (v == nullptr) return invalid_argument(label, bad);
      r->SetEnum(&params, f, v);
      return Status::Ok();
    }
    case pb::FieldDescriptor::CPPTYPE_MESSAGE:
      break;
  }
  return invalid_argument(label, "parameter " + std::string(name) + " cannot be set from text");
}

Status set_param_assignment(v1::Params& params, std::string_view assignment, std::string_view field_label) {
  const auto eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    return invalid_argument(field_label.empty() ? "set" : std::string(field_label),
                            "expected key=value, got \"" + std::string(assignment) + "\"");
  }
  return set_param(params, assignment.substr(0, eq), assignment.substr(eq + 1), field_label);
}

std::string param_text(const v1::Params& params, std::string_view name) {
  const auto* f = find_field(name);
  if (f == nullptr || f->is_repeated()) return {};
  const auto* r = params.GetReflection();
  if (f->has_presence() && !r->HasField(params, f)) return {};
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_STRING) return r->GetString(params, f);
  std::string out;
  pb::TextFormat::PrintFieldValueToString(params, f, -1, &out);
  return out;
}

// A kind's name is its spec.proto enum name in lower case: a new kind needs no table here.
Result<v1::JobKind> parse_kind(std::string_view text) {
  std::string t = lower(text);
  std::replace(t.begin(), t.end(), '-', '_');
  std::string list;
  const pb::EnumDescriptor* kinds = v1::JobKind_descriptor();
  for (int i = 0; i < kinds->value_count(); ++i) {
    const auto kind = v1::JobKind(kinds->value(i)->number());
    if (kind == v1::JOB_KIND_UNSPECIFIED) continue;
    const std::string name = kind_name(kind);
    if (t == name) return kind;
    list += (list.empty() ? "" : i + 1 == kinds->value_count() ? " or " : ", ") + name;
  }
  return invalid_argument("kind", "unknown job kind \"" + std::string(text) + "\" (" + list + ")");
}

std::string kind_name(v1::JobKind kind) {
  if (kind == v1::JOB_KIND_UNSPECIFIED || !v1::JobKind_IsValid(kind)) return "unspecified";
  return lower(v1::JobKind_Name(kind));
}

}  // namespace dem::jobs
