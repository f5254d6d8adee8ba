#include "plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>
#include <sstream>

namespace dem::client {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Plot frame in SVG user units.
constexpr double kWidth = 720, kHeight = 460;
constexpr double kLeft = 80, kRight = 200, kTop = 40, kBottom = 60;
// Line colours, told apart also in grey print by the marker shape order.
constexpr const char* kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b"};

std::string xml(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string num(double v, int digits = 4) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

// The measured observable that a result field stands for in a dataset.
std::string measured_name(const std::string& result_field, v1::JobKind kind) {
  if (result_field == "alpha_g_per_rev") return kind == v1::LONG_FEEDER ? "alpha_long" : "alpha_short";
  return result_field;
}

// About five round tick values over [lo, hi].
std::vector<double> ticks(double lo, double hi) {
  const double span = hi - lo;
  const double raw = span / 5;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double step = raw / mag < 1.5 ? mag : raw / mag < 3.5 ? 2 * mag : raw / mag < 7.5 ? 5 * mag : 10 * mag;
  std::vector<double> t;
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * span; v += step) t.push_back(std::abs(v) < 1e-12 * step ? 0 : v);
  return t;
}

}  // namespace

Result<PlotData> sweep_plot(const v1::GetResultsResponse& results, int64_t sweep_id, const std::string& x,
                            const std::string& y, const v1::Dataset* measured) {
  PlotData plot;
  std::set<std::string> swept;
  v1::JobKind kind = v1::JOB_KIND_UNSPECIFIED;
  std::string unit;
  // group (the other swept values) -> x -> the replicates' values
  std::map<std::string, std::map<double, std::vector<double>>> groups;
  int failed = 0, missing = 0;
  for (const auto& e : results.entries()) {
    for (const auto& [k, v] : e.sweep_point()) swept.insert(k);
    if (e.state() != v1::JOB_STATE_SUCCEEDED) {
      failed += e.state() == v1::JOB_STATE_FAILED;
      continue;
    }
    auto px = e.sweep_point().find(x);
    if (px == e.sweep_point().end()) continue;
    double value = kNaN;
    for (const auto& s : e.result().scalars())
      if (s.name() == y) value = s.value(), unit = s.unit();
    if (!std::isfinite(value)) {
      ++missing;
      continue;
    }
    if (kind == v1::JOB_KIND_UNSPECIFIED) kind = e.result().kind();
    std::string group;
    for (const auto& [k, v] : std::map<std::string, std::string>(e.sweep_point().begin(), e.sweep_point().end())) {
      if (k == x) continue;
      char* end = nullptr;
      const double d = std::strtod(v.c_str(), &end);
      group += (group.empty() ? "" : ", ") + k + "=" + (end != v.c_str() && *end == '\0' ? num(d) : v);
    }
    groups[group][std::strtod(px->second.c_str(), nullptr)].push_back(value);
  }
  // A design that varies every parameter at once (an emulator's) has a group per point:
  // drawn as one cloud, not as lines.
  if (groups.size() > std::size(kColours)) {
    std::map<double, std::vector<double>> cloud;
    for (const auto& [group, by_x] : groups)
      for (const auto& [xv, values] : by_x) cloud[xv].insert(cloud[xv].end(), values.begin(), values.end());
    plot.notes.push_back(std::to_string(groups.size()) +
                         " combinations of the other swept parameters: drawn as one cloud, not one line each");
    groups = {{"simulated (other parameters vary)", std::move(cloud)}};
  }
  if (results.entries_size() == 0) return invalid_argument("sweep", "sweep " + std::to_string(sweep_id) + " has no jobs");
  if (!swept.count(x)) {
    std::string list;
    for (const auto& s : swept) list += (list.empty() ? "" : ", ") + s;
    return invalid_argument("x", "\"" + x + "\" is not swept in sweep " + std::to_string(sweep_id) +
                                     " (swept: " + (list.empty() ? "nothing" : list) + ")");
  }
  if (groups.empty())
    return invalid_argument("y", "no succeeded job of sweep " + std::to_string(sweep_id) + " has a result \"" + y +
                                     "\" (demctl results --sweep " + std::to_string(sweep_id) + " lists the fields)");

  for (const auto& [group, by_x] : groups) {
    PlotSeries s;
    s.name = group.empty() ? "simulated" : group;
    for (const auto& [xv, values] : by_x) {
      double mean = 0;
      for (double v : values) mean += v;
      mean /= static_cast<double>(values.size());
      double ss = 0;
      for (double v : values) ss += (v - mean) * (v - mean);
      const size_t n = values.size();
      s.x.push_back(xv);
      s.y.push_back(mean);
      s.err.push_back(n > 1 ? std::sqrt(ss / static_cast<double>(n - 1) / static_cast<double>(n)) : 0.0);
      s.n.push_back(static_cast<int>(n));
    }
    plot.series.push_back(std::move(s));
  }
  plot.title = "sweep " + std::to_string(sweep_id) + ": " + y + " against " + x;
  plot.x_label = x;
  plot.y_label = y + (unit.empty() || unit == "-" ? "" : " (" + unit + ")");
  plot.notes.push_back("simulated: the mean of each point's replicates; error bars one standard error (sd / sqrt(n)), "
                       "none where a point has one replicate");
  if (failed > 0) plot.notes.push_back(std::to_string(failed) + " failed job(s) left out (missing data, not numbers)");
  if (missing > 0) plot.notes.push_back(std::to_string(missing) + " job(s) without a finite " + y + " left out");

  if (measured != nullptr) {
    const std::string name = measured_name(y, kind);
    PlotSeries m;
    m.name = "measured (" + measured->name() + ")";
    m.measured = true;
    int rows = 0;
    for (const auto& r : measured->measurements()) {
      if (r.observable() != name) continue;
      ++rows;
      if (x != "rps" || r.rps() <= 0) continue;
      m.x.push_back(r.rps());
      m.y.push_back(r.value());
      m.err.push_back(r.uncertainty());
      m.n.push_back(0);
    }
    if (!m.x.empty()) {
      plot.series.push_back(std::move(m));
      plot.notes.push_back("measured: dataset " + measured->name() + ", error bars its standard uncertainty");
    } else {
      plot.notes.push_back("dataset " + measured->name() + ": " + std::to_string(rows) + " row(s) of " + name +
                           (rows > 0 ? ", none at a value of " + x + " (a dataset measures rps and moisture)" : "") +
                           "; nothing overlaid");
    }
  }
  return plot;
}

std::string render_svg(const PlotData& plot) {
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo, y_lo = x_lo, y_hi = -x_lo;
  for (const auto& s : plot.series)
    for (size_t i = 0; i < s.x.size(); ++i) {
      x_lo = std::min(x_lo, s.x[i]), x_hi = std::max(x_hi, s.x[i]);
      y_lo = std::min(y_lo, s.y[i] - s.err[i]), y_hi = std::max(y_hi, s.y[i] + s.err[i]);
    }
  if (!(x_hi > x_lo)) x_lo -= 0.5 * std::max(1e-12, std::abs(x_lo)), x_hi += 0.5 * std::max(1e-12, std::abs(x_hi));
  if (!(y_hi > y_lo)) y_lo -= 0.5 * std::max(1e-12, std::abs(y_lo)), y_hi += 0.5 * std::max(1e-12, std::abs(y_hi));
  const double xp = 0.05 * (x_hi - x_lo), yp = 0.08 * (y_hi - y_lo);
  x_lo -= xp, x_hi += xp, y_lo -= yp, y_hi += yp;
  const double pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom;
  auto sx = [&](double v) { return kLeft + (v - x_lo) / (x_hi - x_lo) * pw; };
  auto sy = [&](double v) { return kTop + (y_hi - v) / (y_hi - y_lo) * ph; };

  std::ostringstream o;
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << kWidth << "\" height=\"" << kHeight
    << "\" viewBox=\"0 0 " << kWidth << " " << kHeight << "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  o << "<title>" << xml(plot.title) << "</title>\n";
  o << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  o << "<text x=\"" << kLeft << "\" y=\"24\" font-size=\"14\">" << xml(plot.title) << "</text>\n";
  o << "<rect x=\"" << kLeft << "\" y=\"" << kTop << "\" width=\"" << pw << "\" height=\"" << ph
    << "\" fill=\"none\" stroke=\"#444\"/>\n";
  for (double t : ticks(x_lo, x_hi)) {
    o << "<line x1=\"" << sx(t) << "\" y1=\"" << kTop + ph << "\" x2=\"" << sx(t) << "\" y2=\"" << kTop + ph + 5
      << "\" stroke=\"#444\"/><text x=\"" << sx(t) << "\" y=\"" << kTop + ph + 18 << "\" text-anchor=\"middle\">"
      << num(t) << "</text>\n";
  }
  for (double t : ticks(y_lo, y_hi)) {
    o << "<line x1=\"" << kLeft - 5 << "\" y1=\"" << sy(t) << "\" x2=\"" << kLeft << "\" y2=\"" << sy(t)
      << "\" stroke=\"#444\"/><text x=\"" << kLeft - 8 << "\" y=\"" << sy(t) + 4 << "\" text-anchor=\"end\">"
      << num(t) << "</text>\n";
  }
  o << "<text x=\"" << kLeft + pw / 2 << "\" y=\"" << kHeight - 18 << "\" text-anchor=\"middle\">" << xml(plot.x_label)
    << "</text>\n";
  o << "<text transform=\"translate(18 " << kTop + ph / 2 << ") rotate(-90)\" text-anchor=\"middle\">"
    << xml(plot.y_label) << "</text>\n";
  for (size_t k = 0; k < plot.series.size(); ++k) {
    const auto& s = plot.series[k];
    const char* colour = s.measured ? "#000000" : kColours[k % std::size(kColours)];
    o << "<g class=\"series\" data-name=\"" << xml(s.name) << "\" stroke=\"" << colour << "\" fill=\"" << colour
      << "\">\n";
    if (!s.measured && s.x.size() > 1 && s.name.find("other parameters vary") == std::string::npos) {
      o << "<polyline fill=\"none\" points=\"";
      for (size_t i = 0; i < s.x.size(); ++i) o << (i ? " " : "") << sx(s.x[i]) << "," << sy(s.y[i]);
      o << "\"/>\n";
    }
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (s.err[i] > 0)
        o << "<line class=\"errorbar\" x1=\"" << sx(s.x[i]) << "\" y1=\"" << sy(s.y[i] - s.err[i]) << "\" x2=\""
          << sx(s.x[i]) << "\" y2=\"" << sy(s.y[i] + s.err[i]) << "\"/>\n";
      if (s.measured)
        o << "<rect class=\"point\" x=\"" << sx(s.x[i]) - 4 << "\" y=\"" << sy(s.y[i]) - 4
          << "\" width=\"8\" height=\"8\" fill=\"white\"><title>" << num(s.x[i]) << ", " << num(s.y[i]) << " ± "
          << num(s.err[i]) << "</title></rect>\n";
      else
        o << "<circle class=\"point\" cx=\"" << sx(s.x[i]) << "\" cy=\"" << sy(s.y[i]) << "\" r=\"4\"><title>"
          << num(s.x[i]) << ", " << num(s.y[i]) << " ± " << num(s.err[i]) << " (n = " << s.n[i] << ")</title></circle>\n";
    }
    const double ly = kTop + 14 + 18 * static_cast<double>(k);
    o << "<circle cx=\"" << kLeft + pw + 16 << "\" cy=\"" << ly - 4 << "\" r=\"4\"/><text x=\"" << kLeft + pw + 26
      << "\" y=\"" << ly << "\" stroke=\"none\" fill=\"#000\">" << xml(s.name) << "</text>\n";
    o << "</g>\n";
  }
  o << "</svg>\n";
  return o.str();
}

std::string render_html(const PlotData& plot) {
  std::ostringstream o;
  o << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << xml(plot.title)
    << "</title></head>\n<body style=\"font-family: sans-serif\">\n" << render_svg(plot) << "<ul>\n";
  for (const auto& n : plot.notes) o << "<li>" << xml(n) << "</li>\n";
  o << "</ul>\n</body></html>\n";
  return o.str();
}

}  // namespace dem::client
