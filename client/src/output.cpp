#include "output.hpp"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "dem/server/params_text.hpp"

namespace dem::client {

using nlohmann::json;

std::string number(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[64];
  auto [p, ec] = std::to_chars(buf, buf + sizeof buf, v);
  return ec == std::errc() ? std::string(buf, p) : std::to_string(v);
}

std::string duration_text(double s) {
  if (!(s >= 0) || !std::isfinite(s)) return "?";
  const auto t = static_cast<int64_t>(std::lround(s));
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%lldh%02lldm", static_cast<long long>(t / 3600), static_cast<long long>(t % 3600 / 60));
  else if (t >= 60)
    std::snprintf(buf, sizeof buf, "%lldm%02llds", static_cast<long long>(t / 60), static_cast<long long>(t % 60));
  else
    std::snprintf(buf, sizeof buf, "%llds", static_cast<long long>(t));
  return buf;
}

void BatchProgress::update(const std::vector<v1::Job>& jobs, double elapsed_s) {
  total_ = static_cast<int>(jobs.size());
  done_ = failed_ = 0;
  work_ = 0;
  for (const auto& j : jobs) {
    const auto s = j.state();
    if (s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED) {
      ++done_;
      failed_ += s != v1::JOB_STATE_SUCCEEDED;
      work_ += 1;
    } else if (s == v1::JOB_STATE_RUNNING) {
      work_ += std::clamp(j.progress().fraction(), 0.0, 1.0);
    }
  }
  if (first_work_ < 0) first_work_ = work_, first_elapsed_ = elapsed_s;
  elapsed_ = elapsed_s;
}

double BatchProgress::eta_s() const {
  const double rate = (work_ - first_work_) / std::max(1e-9, elapsed_ - first_elapsed_);
  if (done_ == total_) return 0;
  return rate > 0 ? (total_ - work_) / rate : std::numeric_limits<double>::quiet_NaN();
}

std::string BatchProgress::line(int width) const {
  std::string out;
  if (width > 0) {
    const int filled = total_ > 0 ? static_cast<int>(width * work_ / total_) : 0;
    out = "[" + std::string(static_cast<size_t>(std::clamp(filled, 0, width)), '#') +
          std::string(static_cast<size_t>(width - std::clamp(filled, 0, width)), '.') + "] ";
  }
  out += std::to_string(done_) + "/" + std::to_string(total_) + " done";
  if (failed_ > 0) out += " (" + std::to_string(failed_) + " failed)";
  out += ", ETA " + (done_ == total_ ? std::string("0s") : duration_text(eta_s()));
  return out;
}

json json_number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

std::string iso_time(int64_t unix_ms) {
  if (unix_ms == 0) return "";
  const std::time_t t = static_cast<std::time_t>(unix_ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

namespace {

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

json proto_json(const google::protobuf::Message& m) {
  std::string text;
  google::protobuf::util::JsonPrintOptions opt;
  opt.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(m, &text, opt);
  return json::parse(text, nullptr, false);
}

}  // namespace

std::string render(const Table& t, Format f) {
  std::ostringstream out;
  if (f == Format::kCsv) {
    for (size_t i = 0; i < t.header.size(); ++i) out << (i ? "," : "") << csv_field(t.header[i]);
    out << "\n";
    for (const auto& row : t.rows) {
      for (size_t i = 0; i < row.size(); ++i) out << (i ? "," : "") << csv_field(row[i]);
      out << "\n";
    }
    return out.str();
  }
  std::vector<size_t> width(t.header.size(), 0);
  for (size_t i = 0; i < t.header.size(); ++i) width[i] = t.header[i].size();
  for (const auto& row : t.rows)
    for (size_t i = 0; i < row.size() && i < width.size(); ++i) width[i] = std::max(width[i], row[i].size());
  auto line = [&](const std::vector<std::string>& cells) {
    for (size_t i = 0; i < cells.size(); ++i) {
      out << cells[i];
      if (i + 1 < cells.size()) out << std::string(width[i] - cells[i].size() + 2, ' ');
    }
    out << "\n";
  };
  line(t.header);
  for (const auto& row : t.rows) line(row);
  return out.str();
}

namespace {

// What the result tables show: the swept parameters (the sweep's own order, then any
// other in name order) and the result scalars in the order they first appear, with units.
struct ResultColumns {
  std::vector<std::string> axes;
  std::vector<std::string> scalars;
  std::set<std::string> seen;  // the scalars, for lookup
  std::map<std::string, std::string> units;
};

ResultColumns result_columns(const v1::GetResultsResponse& r, const std::vector<std::string>& axis_order) {
  ResultColumns c;
  c.axes = axis_order;
  std::set<std::string> known(c.axes.begin(), c.axes.end());
  for (const auto& e : r.entries()) {
    std::vector<std::string> keys;
    for (const auto& [k, v] : e.sweep_point()) keys.push_back(k);
    std::sort(keys.begin(), keys.end());
    for (const auto& k : keys)
      if (known.insert(k).second) c.axes.push_back(k);
    for (const auto& s : e.result().scalars()) {
      c.units[s.name()] = s.unit();
      if (c.seen.insert(s.name()).second) c.scalars.push_back(s.name());
    }
  }
  return c;
}

}  // namespace

Table results_table(const v1::GetResultsResponse& r, const std::vector<std::string>& axis_order) {
  const ResultColumns rc = result_columns(r, axis_order);
  const std::vector<std::string>& axes = rc.axes;
  const std::vector<std::string>& scalars = rc.scalars;
  Table t;
  t.header = {"job_id", "state", "replicate"};
  t.header.insert(t.header.end(), axes.begin(), axes.end());
  t.header.insert(t.header.end(), scalars.begin(), scalars.end());
  t.header.push_back("error");
  t.header.push_back("stale");
  for (const auto& e : r.entries()) {
    std::vector<std::string> row = {std::to_string(e.job_id()), server::state_name(e.state()),
                                    std::to_string(e.replicate())};
    for (const auto& a : axes) {
      auto it = e.sweep_point().find(a);
      row.push_back(it == e.sweep_point().end() ? "" : it->second);
    }
    std::map<std::string, double> values;
    for (const auto& s : e.result().scalars()) values[s.name()] = s.value();
    for (const auto& s : scalars) {
      auto it = values.find(s);
      row.push_back(it == values.end() ? "" : number(it->second));
    }
    row.push_back(e.error().message());
    row.push_back(e.stale() ? "stale" : "");
    t.rows.push_back(std::move(row));
  }
  return t;
}

namespace {

std::string sig4_text(double v) {
  if (std::isnan(v)) return "nan";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

// A swept value as text, shortened to 4 significant digits when it is a number.
std::string short_value(const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  return !text.empty() && end != nullptr && *end == '\0' ? sig4_text(v) : text;
}

// The result field holding a field's standard error, if the jobs report one.
std::string stderr_field(const std::string& name) {
  if (name == "alpha_g_per_rev") return "alpha_stderr_g_per_rev";
  if (name == "feed_rate_g_s") return "feed_rate_stderr_g_s";
  if (name == "repose_angle_deg") return "repose_angle_spread_deg";
  return "";
}

}  // namespace

Table readable_results_table(const v1::GetResultsResponse& r, const std::vector<std::string>& axis_order,
                             const std::vector<std::string>& columns, bool all) {
  const ResultColumns rc = result_columns(r, axis_order);
  const std::vector<std::string>& axes = rc.axes;
  const std::vector<std::string>& present = rc.scalars;
  const std::set<std::string>& seen = rc.seen;
  const std::map<std::string, std::string>& units = rc.units;
  // The seed's outputs first: what the lab compares with its measurements.
  static const std::vector<std::string> kDefault = {"repose_angle_deg", "porosity",  "bulk_density_kg_m3",
                                                    "alpha_g_per_rev",  "feed_rate_g_s", "holdup_g",
                                                    "froude"};
  std::vector<std::string> shown;
  if (!columns.empty()) {
    shown = columns;
  } else if (all) {
    shown = present;
  } else {
    for (const auto& c : kDefault)
      if (seen.count(c)) shown.push_back(c);
  }
  // A standard error shown with its value is not a column of its own as well.
  std::set<std::string> merged;
  for (const auto& c : shown)
    if (const auto se = stderr_field(c); !se.empty() && seen.count(se)) merged.insert(se);

  Table t;
  t.header = {"job", "state", "rep"};
  t.header.insert(t.header.end(), axes.begin(), axes.end());
  std::vector<std::string> cols;
  for (const auto& c : shown) {
    if (merged.count(c)) continue;
    cols.push_back(c);
    const auto u = units.find(c);
    const bool spread = stderr_field(c) == "repose_angle_spread_deg" && merged.count("repose_angle_spread_deg");
    t.header.push_back(c + (u != units.end() && !u->second.empty() && u->second != "-" && u->second != "1"
                                ? " [" + u->second + "]"
                                : "") +
                       (spread ? " ± spread" : merged.count(stderr_field(c)) ? " ± s.e." : ""));
  }
  t.header.push_back("error");
  for (const auto& e : r.entries()) {
    std::vector<std::string> row = {std::to_string(e.job_id()), server::state_name(e.state()),
                                    std::to_string(e.replicate())};
    for (const auto& a : axes) {
      auto it = e.sweep_point().find(a);
      row.push_back(it == e.sweep_point().end() ? "" : short_value(it->second));
    }
    std::map<std::string, double> values;
    for (const auto& s : e.result().scalars()) values[s.name()] = s.value();
    for (const auto& c : cols) {
      auto it = values.find(c);
      if (it == values.end()) {
        row.push_back("");
        continue;
      }
      std::string cell = sig4_text(it->second);
      if (const auto se = values.find(stderr_field(c)); se != values.end() && merged.count(se->first))
        cell += " ± " + sig4_text(se->second);
      row.push_back(cell);
    }
    row.push_back(e.error().message().substr(0, 80));
    t.rows.push_back(std::move(row));
  }
  return t;
}

Table summary_table(const v1::GetResultsResponse& r, const std::vector<std::string>& axis_order,
                    const std::vector<std::string>& columns, bool human) {
  ResultColumns rc = result_columns(r, axis_order);
  const std::vector<std::string>& axes = rc.axes;
  const std::vector<std::string> names = columns.empty() ? rc.scalars : columns;
  std::map<std::string, std::string>& units = rc.units;
  // Points in the order they first appear; each point's values per column.
  std::vector<std::vector<std::string>> points;
  std::map<std::vector<std::string>, std::map<std::string, std::vector<double>>> values;
  std::map<std::vector<std::string>, int> failed;
  for (const auto& e : r.entries()) {
    std::vector<std::string> key;
    for (const auto& a : axes) {
      auto it = e.sweep_point().find(a);
      key.push_back(it == e.sweep_point().end() ? "" : it->second);
    }
    if (!values.count(key)) points.push_back(key);
    auto& by_name = values[key];
    if (e.state() != v1::JOB_STATE_SUCCEEDED) {
      ++failed[key];
      continue;
    }
    for (const auto& s : e.result().scalars())
      if (std::isfinite(s.value())) by_name[s.name()].push_back(s.value());
  }
  const auto sig4 = sig4_text;
  Table t;
  t.header = axes;
  t.header.push_back("n");
  for (const auto& c : names) {
    const std::string unit = units.count(c) && units[c] != "1" && !units[c].empty() ? " [" + units[c] + "]" : "";
    if (human) {
      t.header.push_back(c + unit);
    } else {
      t.header.push_back(c);
      t.header.push_back(c + "_se");
    }
  }
  t.header.push_back("not_succeeded");
  for (const auto& key : points) {
    std::vector<std::string> row = key;
    const auto& by_name = values[key];
    std::size_t n = 0;
    for (const auto& [name, v] : by_name) n = std::max(n, v.size());
    row.push_back(std::to_string(n));
    for (const auto& c : names) {
      auto it = by_name.find(c);
      if (it == by_name.end() || it->second.empty()) {
        row.push_back("");
        if (!human) row.push_back("");
        continue;
      }
      const std::vector<double>& v = it->second;
      double mean = 0;
      for (double x : v) mean += x / double(v.size());
      double ss = 0;
      for (double x : v) ss += (x - mean) * (x - mean);
      const double se = v.size() > 1 ? std::sqrt(ss / double(v.size() - 1) / double(v.size())) : std::nan("");
      if (human) {
        row.push_back(v.size() > 1 ? sig4(mean) + " ± " + sig4(se) : sig4(mean));
      } else {
        row.push_back(number(mean));
        row.push_back(number(se));
      }
    }
    auto f = failed.find(key);
    row.push_back(std::to_string(f == failed.end() ? 0 : f->second));
    t.rows.push_back(std::move(row));
  }
  return t;
}

json results_json(const v1::GetResultsResponse& r) {
  json entries = json::array();
  for (const auto& e : r.entries()) {
    json scalars = json::object();
    for (const auto& s : e.result().scalars()) scalars[s.name()] = {{"value", json_number(s.value())}, {"unit", s.unit()}};
    json series = json::object();
    for (const auto& s : e.result().series()) {
      json values = json::array();
      for (double v : s.values()) values.push_back(json_number(v));
      series[s.name()] = {{"columns", s.columns()}, {"values", values}};
    }
    json point = json::object();
    for (const auto& [k, v] : e.sweep_point()) point[k] = v;
    json entry = {{"job_id", e.job_id()},
                  {"state", server::state_name(e.state())},
                  {"replicate", e.replicate()},
                  {"sweep_point", point},
                  {"scalars", scalars},
                  {"stale", e.stale()}};
    if (!series.empty()) entry["series"] = series;
    if (e.has_result() && e.result().has_provenance()) entry["provenance"] = proto_json(e.result().provenance());
    if (e.has_error()) entry["error"] = {{"field", e.error().field()}, {"message", e.error().message()}};
    entries.push_back(entry);
  }
  return {{"entries", entries}};
}

Table jobs_table(const std::vector<v1::Job>& jobs) {
  Table t;
  t.header = {"id", "kind", "state", "progress", "owner", "tag", "sweep", "created", "physics"};
  for (const auto& j : jobs) {
    std::string physics = j.physics_version().empty() ? "(none)" : j.physics_version();
    if (j.stale()) physics += " stale";
    t.rows.push_back({std::to_string(j.id()), server::kind_name(j.kind()), server::state_name(j.state()),
                      std::to_string(static_cast<int>(std::lround(100 * j.progress().fraction()))) + "%", j.owner(),
                      j.tag(), j.sweep_id() ? std::to_string(j.sweep_id()) : "", iso_time(j.created_unix_ms()),
                      physics});
  }
  return t;
}

json job_json(const v1::Job& job) { return proto_json(job); }

json sweep_json(const v1::Sweep& s) { return proto_json(s); }

Table alpha_table(const v1::FitAlphaResponse& r) {
  Table t;
  t.header = {"group", "points", "alpha_g_per_rev", "alpha_stderr", "r_squared", "intercept_g_s",
              "intercept_p_value", "nonlinear"};
  for (const auto& f : r.fits()) {
    std::string group;
    for (const auto& [k, v] : std::map<std::string, std::string>(f.group().begin(), f.group().end()))
      group += (group.empty() ? "" : ";") + k + "=" + v;
    t.rows.push_back({group.empty() ? "all" : group, std::to_string(f.points()), number(f.alpha()),
                      number(f.alpha_stderr()), number(f.r_squared()), number(f.intercept()),
                      number(f.intercept_p_value()), f.nonlinear() ? "yes" : "no"});
  }
  return t;
}

json alpha_json(const v1::FitAlphaResponse& r) {
  json fits = json::array();
  for (const auto& f : r.fits()) {
    json group = json::object();
    for (const auto& [k, v] : f.group()) group[k] = v;
    json rps = json::array(), feed = json::array();
    for (double v : f.rps()) rps.push_back(json_number(v));
    for (double v : f.feed_rate_g_s()) feed.push_back(json_number(v));
    fits.push_back({{"group", group},
                    {"points", f.points()},
                    {"alpha_g_per_rev", json_number(f.alpha())},
                    {"alpha_stderr", json_number(f.alpha_stderr())},
                    {"r_squared", json_number(f.r_squared())},
                    {"intercept_g_s", json_number(f.intercept())},
                    {"intercept_stderr", json_number(f.intercept_stderr())},
                    {"intercept_p_value", json_number(f.intercept_p_value())},
                    {"nonlinear", f.nonlinear()},
                    {"rps", rps},
                    {"feed_rate_g_s", feed},
                    {"job_ids", f.job_ids()}});
  }
  return {{"sweep_id", r.sweep_id()}, {"skipped_jobs", r.skipped_jobs()}, {"fits", fits}};
}

}  // namespace dem::client
