#include "dem/loop/dataset.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <cstdio>
#include <sstream>

#include "dem/text.hpp"

namespace dem::loop {

std::string_view experiment_name(Experiment e) {
  switch (e) {
    case Experiment::kRepose: return "repose";
    case Experiment::kShortFeeder: return "short_feeder";
    case Experiment::kLongFeeder: return "long_feeder";
    case Experiment::kNone: break;
  }
  return "none";
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Default uncertainties: a powder tester reads a repose angle to about 2 degrees
// between repeat pours; porosity from a weighed cup to about 0.02; bulk density to
// about 3 %; a load-cell feed rate or alpha to about 10 % between repeat runs of a
// cohesive powder (the seed's own scatter in Figure 3 is of this order).
// A grain's pull-off force (AFM colloidal probe, centrifuge) is the mean over many pairs of
// grains whose single values spread widely; 20 % is the standard uncertainty assumed for
// that mean. No simulated experiment measures it: the emulator loop reads it as the
// model's adhesion through the coarse-graining law (docs/loop.md).
const std::array<ObservableInfo, 12> kRegistry = {{
    {"repose_angle_deg", "deg", Experiment::kRepose, false, 0, 90, 2.0, 0, "angle of repose (powder tester)"},
    {"porosity", "-", Experiment::kRepose, false, 0, 1, 0.02, 0, "bed porosity 1 - rho_b / rho_p"},
    {"bulk_density_kg_m3", "kg/m^3", Experiment::kRepose, false, 0, kInf, 10, 0.03, "loose bulk density"},
    {"alpha_short", "g/rev", Experiment::kShortFeeder, false, 0, kInf, 0.2, 0.10,
     "feed-rate constant alpha of X = alpha N, 215 mm feeder"},
    {"alpha_long", "g/rev", Experiment::kLongFeeder, false, 0, kInf, 0.2, 0.10,
     "feed-rate constant alpha of X = alpha N, 1155 mm feeder"},
    {"feed_rate_g_s", "g/s", Experiment::kShortFeeder, true, 0, kInf, 0.1, 0.10,
     "feed rate X at the row's rps (feeder column: short or long)"},
    {"internal_friction_deg", "deg", Experiment::kNone, false, 0, 90, 2.0, 0,
     "angle of internal friction (shear tester); not predicted by the simulations"},
    {"adhesion_force_n", "N", Experiment::kNone, false, 1e-12, 1.0, 0, 0.2,
     "adhesion (pull-off) force between two grains of the real powder"},
    {"flow_index_m", "m", Experiment::kNone, false, 0, kInf, 0, 0.2, "flow index FI = f_c / (rho_b g) (seed eq. 1)"},
    {"ffc", "-", Experiment::kNone, false, 0, kInf, 0, 0.2, "flow function coefficient sigma_1 / f_c"},
    {"unconfined_yield_strength_pa", "Pa", Experiment::kNone, false, 0, kInf, 0, 0.2, "f_c from the yield locus"},
    {"major_consolidation_stress_pa", "Pa", Experiment::kNone, false, 0, kInf, 0, 0.1, "sigma_1 of the consolidation"},
}};

std::string trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return std::string(s.substr(b, e - b));
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string quote_csv(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string fmt_number(double v) {
  if (std::isnan(v)) return "";
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

}  // namespace

std::span<const ObservableInfo> observable_registry() { return kRegistry; }

const ObservableInfo* find_observable(std::string_view name) {
  for (const auto& o : kRegistry)
    if (o.name == name) return &o;
  return nullptr;
}

std::vector<double> Dataset::moisture_levels() const {
  std::vector<double> m;
  for (const auto& r : rows) m.push_back(r.moisture_pct);
  std::sort(m.begin(), m.end());
  m.erase(std::unique(m.begin(), m.end()), m.end());
  return m;
}

std::vector<RepeatedRow> repeated_rows(const Dataset& ds, double particle_density) {
  std::vector<RepeatedRow> out;
  for (std::size_t i = 0; i < ds.rows.size(); ++i) {
    const Measurement& eps = ds.rows[i];
    if (eps.observable != "porosity") continue;
    for (std::size_t j = 0; j < ds.rows.size(); ++j) {
      const Measurement& rho = ds.rows[j];
      if (rho.observable != "bulk_density_kg_m3" || rho.moisture_pct != eps.moisture_pct) continue;
      const double derived = 1.0 - rho.value / particle_density;
      if (!(std::abs(derived - eps.value) <= kDerivedPorosityTolerance)) continue;
      std::ostringstream why;
      why << "row " << eps.row << ": porosity at " << eps.moisture_pct << " % is 1 - rho_b/rho_p of row " << rho.row
          << "'s bulk density (" << rho.value << " kg/m^3, rho_p = " << particle_density
          << "): one measurement, fitted once, as the bulk density";
      out.push_back({static_cast<int>(i), static_cast<int>(j), why.str()});
      break;
    }
  }
  return out;
}

bool parse_number(std::string_view field, double& out) {
  const std::string t = trim(field);
  if (t.empty()) return false;
  const char* b = t.data();
  const char* e = t.data() + t.size();
  if (*b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, out);
  return ec == std::errc() && p == e && std::isfinite(out);
}

Result<std::vector<std::string>> split_csv_record(std::string_view line) {
  std::vector<std::string> fields;
  std::string cur;
  bool quoted = false, was_quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"') {
        if (i + 1 < line.size() && line[i + 1] == '"') {
          cur += '"';
          ++i;
        } else {
          quoted = false;
        }
      } else {
        cur += c;
      }
    } else if (c == '"') {
      if (!trim(cur).empty()) return invalid_argument("", "a quote inside an unquoted field");
      cur.clear();
      quoted = was_quoted = true;
    } else if (c == ',') {
      fields.push_back(was_quoted ? cur : trim(cur));
      cur.clear();
      was_quoted = false;
    } else {
      cur += c;
    }
  }
  if (quoted) return invalid_argument("", "an unterminated quoted field");
  fields.push_back(was_quoted ? cur : trim(cur));
  return fields;
}

std::vector<std::pair<int, std::string>> csv_records(std::string_view text) {
  std::vector<std::pair<int, std::string>> out;
  std::string cur;
  bool quoted = false;
  int line = 1, start = 1;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '"') quoted = !quoted;  // a doubled quote toggles twice: no net change
    if ((c == '\n') && !quoted) {
      if (!cur.empty() && cur.back() == '\r') cur.pop_back();
      out.emplace_back(start, cur);
      cur.clear();
      ++line;
      start = line;
      continue;
    }
    if (c == '\n') ++line;
    cur += c;
  }
  if (!cur.empty()) {
    if (cur.back() == '\r') cur.pop_back();
    out.emplace_back(start, cur);
  }
  return out;
}

Result<Dataset> parse_dataset_csv(std::string_view text, std::string name) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // UTF-8 byte order mark
  if (const auto bad = dem::text::first_invalid_utf8(text)) {
    const std::string_view before = text.substr(0, *bad);
    const auto line = 1 + std::count(before.begin(), before.end(), '\n');
    const auto line_start = before.rfind('\n');
    const std::size_t column = *bad - (line_start == std::string_view::npos ? 0 : line_start + 1) + 1;
    char byte[8];
    std::snprintf(byte, sizeof byte, "0x%02X", static_cast<unsigned char>(text[*bad]));
    return invalid_argument("row " + std::to_string(line),
                            "is not UTF-8 text (byte " + std::string(byte) + " at byte " + std::to_string(column) +
                                " of the line); save the file as UTF-8 (CSV UTF-8 in a spreadsheet)");
  }
  auto records = csv_records(text);
  // Blank lines carry nothing; they are skipped rather than refused.
  std::erase_if(records, [](const auto& r) { return trim(r.second).empty(); });
  if (records.empty()) return invalid_argument("header", "the file is empty");

  auto header_r = split_csv_record(records[0].second);
  if (!header_r.ok()) return invalid_argument("header", header_r.error().message);
  std::map<std::string, int> col;
  const std::vector<std::string> known = {"moisture_pct", "observable", "value", "uncertainty",
                                          "feeder",       "rps",        "source", "note"};
  for (int i = 0; i < static_cast<int>(header_r->size()); ++i) {
    const std::string h = lower(trim((*header_r)[i]));
    if (std::find(known.begin(), known.end(), h) == known.end())
      return invalid_argument("header, column " + std::to_string(i + 1),
                              "unknown column '" + h + "' (the format's columns: moisture_pct, observable, value, "
                              "uncertainty, feeder, rps, source, note)");
    if (col.count(h)) return invalid_argument("header, column " + h, "the column appears twice");
    col[h] = i;
  }
  for (const char* req : {"moisture_pct", "observable", "value"})
    if (!col.count(req)) return invalid_argument(std::string("header, column ") + req, "required column missing");

  Dataset ds;
  ds.name = std::move(name);
  for (size_t r = 1; r < records.size(); ++r) {
    const int line = records[r].first;
    const std::string where = "row " + std::to_string(line);
    auto fields_r = split_csv_record(records[r].second);
    if (!fields_r.ok()) return invalid_argument(where, fields_r.error().message);
    const auto& f = *fields_r;
    if (f.size() != header_r->size())
      return invalid_argument(where + ", column " + (f.size() < header_r->size() ? trim((*header_r)[f.size()]) : "(extra)"),
                              "the row has " + std::to_string(f.size()) + " fields, the header " +
                                  std::to_string(header_r->size()));
    auto get = [&](const char* c) -> std::string { return col.count(c) ? f[col[c]] : std::string(); };
    auto bad = [&](const char* c, const std::string& msg) { return invalid_argument(where + ", column " + c, msg); };

    Measurement m;
    m.row = line;
    if (!parse_number(get("moisture_pct"), m.moisture_pct))
      return bad("moisture_pct", "'" + get("moisture_pct") + "' is not a number");
    if (m.moisture_pct < 0 || m.moisture_pct > 100) return bad("moisture_pct", "moisture must lie in [0, 100] %");
    m.observable = trim(get("observable"));
    const ObservableInfo* info = find_observable(m.observable);
    if (!info) return bad("observable", "unknown observable '" + m.observable + "'");
    if (!parse_number(get("value"), m.value)) return bad("value", "'" + get("value") + "' is not a number");
    if (m.value < info->min_value || m.value > info->max_value) {
      std::ostringstream os;
      os << m.observable << " = " << m.value << " lies outside its physical range [" << info->min_value << ", "
         << info->max_value << "]";
      return bad("value", os.str());
    }
    const std::string u = trim(get("uncertainty"));
    if (u.empty()) {
      m.uncertainty = std::max(info->default_abs_uncertainty, info->default_rel_uncertainty * std::abs(m.value));
      m.uncertainty_assumed = true;
    } else {
      if (!parse_number(u, m.uncertainty)) return bad("uncertainty", "'" + u + "' is not a number");
      if (m.uncertainty < 0) return bad("uncertainty", "an uncertainty cannot be negative");
      if (m.uncertainty == 0)
        return bad("uncertainty", "a zero uncertainty would give the row infinite weight; leave it empty for the default");
    }
    m.feeder = lower(trim(get("feeder")));
    if (!m.feeder.empty() && m.feeder != "short" && m.feeder != "long")
      return bad("feeder", "feeder must be 'short', 'long' or empty");
    if (m.observable == "alpha_short" && m.feeder == "long") return bad("feeder", "alpha_short with feeder 'long'");
    if (m.observable == "alpha_long" && m.feeder == "short") return bad("feeder", "alpha_long with feeder 'short'");
    if (m.observable == "alpha_short") m.feeder = "short";
    if (m.observable == "alpha_long") m.feeder = "long";
    const std::string rps = trim(get("rps"));
    if (!rps.empty()) {
      if (!parse_number(rps, m.rps)) return bad("rps", "'" + rps + "' is not a number");
      if (m.rps <= 0) return bad("rps", "a screw speed must be positive");
    }
    if (info->needs_rps) {
      if (rps.empty()) return bad("rps", m.observable + " needs the screw speed");
      if (m.feeder.empty()) return bad("feeder", m.observable + " needs the feeder (short or long)");
    }
    m.source = get("source");
    m.note = get("note");
    // Free text is shown in reports and terminals: nothing in it may act on them.
    if (dem::text::first_unprintable(m.source, true)) return bad("source", "holds a control character");
    if (dem::text::first_unprintable(m.note, true)) return bad("note", "holds a control character");
    ds.rows.push_back(std::move(m));
  }
  if (ds.rows.empty()) return invalid_argument("row 2", "the file has a header but no rows");
  return ds;
}

std::string read_text_file(const std::string& path, bool& ok) {
  std::ifstream in(path, std::ios::binary);
  ok = static_cast<bool>(in);
  if (!ok) return {};
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Result<std::string> read_dataset_file(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return Error{Error::Code::kIo, path, "cannot read the file: " + ec.message()};
  if (size > kMaxDatasetFileBytes)
    return invalid_argument(path, "the file has " + std::to_string(size) + " bytes; a dataset is at most 2 MiB (" +
                                      std::to_string(kMaxDatasetFileBytes) + " bytes)");
  bool ok = false;
  std::string text = read_text_file(path, ok);
  if (!ok) return Error{Error::Code::kIo, path, "cannot read the file"};
  return text;
}

Result<Dataset> load_dataset(const std::string& path) {
  auto read = read_dataset_file(path);
  if (!read.ok()) return read.error();
  std::string text = std::move(*read);
  std::string name = path;
  if (auto s = name.find_last_of('/'); s != std::string::npos) name = name.substr(s + 1);
  if (auto d = name.rfind(".csv"); d != std::string::npos) name = name.substr(0, d);
  auto r = parse_dataset_csv(text, name);
  if (!r.ok()) return Error{r.error().code, path + ": " + r.error().field, r.error().message};
  return r;
}

std::string write_dataset_csv(const Dataset& dataset) {
  std::ostringstream os;
  os << "moisture_pct,observable,value,uncertainty,feeder,rps,source,note\n";
  for (const auto& m : dataset.rows) {
    const bool feeder_implied = m.observable == "alpha_short" || m.observable == "alpha_long";
    os << fmt_number(m.moisture_pct) << ',' << m.observable << ',' << fmt_number(m.value) << ','
       << (m.uncertainty_assumed ? "" : fmt_number(m.uncertainty)) << ',' << (feeder_implied ? "" : m.feeder) << ','
       << fmt_number(m.rps) << ',' << quote_csv(m.source) << ',' << quote_csv(m.note) << '\n';
  }
  return os.str();
}

Status save_dataset(const Dataset& dataset, const std::string& path) {
  std::ofstream out(path, std::ios::binary);
  if (!out) return Error{Error::Code::kIo, path, "cannot write the file"};
  out << write_dataset_csv(dataset);
  return out ? Status::Ok() : Status(Error{Error::Code::kIo, path, "write failed"});
}

}  // namespace dem::loop
