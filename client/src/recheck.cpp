#include "recheck.hpp"

#include <chrono>
#include <cmath>
#include <iostream>
#include <algorithm>
#include <map>
#include <thread>

#include "dem/server/params_text.hpp"
#include "job_pages.hpp"

namespace dem::client {
namespace {

constexpr int kMaxSample = 100;
constexpr int kMaxStaleListed = 100000;

// The numbers a lab reads first, per kind: what the loop fits.
std::vector<std::string> headline_columns(v1::JobKind kind) {
  if (kind == v1::REPOSE) return {"repose_angle_deg", "porosity", "bulk_density_kg_m3"};
  return {"alpha_g_per_rev", "feed_rate_g_s", "porosity", "holdup_g"};
}

std::map<std::string, double> scalars_of(const v1::JobResult& r) {
  std::map<std::string, double> out;
  for (const auto& s : r.scalars()) out[s.name()] = s.value();
  return out;
}

}  // namespace

int recheck_command(Connection& c, const RecheckOptions& o) {
  if (o.sample < 1 || o.sample > kMaxSample) {
    std::cerr << "demctl: recheck: --sample must be 1.." << kMaxSample << "\n";
    return 2;
  }
  // Every stale job, oldest first (pages come newest first).
  std::vector<v1::Job> stale;
  v1::ListJobsRequest req;
  req.set_stale_only(true);
  req.set_sweep_id(o.sweep_id);
  if (const auto st = list_all_jobs(c.stub, [&c] { return c.context(true); }, req, stale, kMaxStaleListed); !st.ok())
    return c.report(st);
  std::reverse(stale.begin(), stale.end());
  std::map<std::string, int> by_version;
  for (const auto& j : stale) ++by_version[j.physics_version().empty() ? "(none)" : j.physics_version()];
  std::cerr << "demctl: " << stale.size() << " stale result" << (stale.size() == 1 ? "" : "s")
            << (o.sweep_id ? " in sweep " + std::to_string(o.sweep_id) : std::string()) << "; by physics version:";
  for (const auto& [v, n] : by_version) std::cerr << " " << v << " " << n;
  std::cerr << "\n";
  if (stale.empty() || o.list_only) {
    if (o.list_only) std::cout << render(jobs_table(stale), c.format);
    return 0;
  }

  // An even spread over the stale jobs, so a sample covers old and new studies alike.
  const int n = std::min<int>(o.sample, static_cast<int>(stale.size()));
  std::vector<v1::Job> picked;
  for (int i = 0; i < n; ++i) picked.push_back(stale[static_cast<size_t>(i) * stale.size() / static_cast<size_t>(n)]);

  std::vector<int64_t> new_ids;
  for (const auto& j : picked) {
    v1::SubmitJobRequest sreq;
    *sreq.mutable_spec() = j.resolved_spec();
    sreq.mutable_spec()->set_tag("recheck of job " + std::to_string(j.id()));
    sreq.set_owner(o.owner);
    v1::SubmitJobResponse sresp;
    auto ctx = c.context(true);
    const auto st = c.stub.SubmitJob(ctx.get(), sreq, &sresp);
    if (!st.ok()) return c.report(st);
    new_ids.push_back(sresp.job().id());
    std::cerr << "demctl: job " << j.id() << " (" << server::kind_name(j.kind()) << ", physics "
              << (j.physics_version().empty() ? "(none)" : j.physics_version()) << ") re-run as job "
              << sresp.job().id() << (sresp.cached() ? " (already re-run: answered from the database)" : "") << "\n";
  }

  int last_done = -1;
  for (;;) {
    int done = 0;
    for (int64_t id : new_ids) {
      v1::GetJobRequest g;
      g.set_id(id);
      v1::Job job;
      auto ctx = c.context(true);
      const auto st = c.stub.GetJob(ctx.get(), g, &job);
      if (!st.ok()) return c.report(st);
      const auto s = job.state();
      done += s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED;
    }
    if (done != last_done) std::cerr << "demctl: recheck: " << done << "/" << new_ids.size() << " done\n";
    last_done = done;
    if (done == static_cast<int>(new_ids.size())) break;
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }

  Table t;
  t.header = {"old_job", "new_job", "kind", "old_physics", "field", "old", "new", "change", "relative"};
  int failed = 0;
  for (size_t i = 0; i < picked.size(); ++i) {
    v1::GetResultsResponse old_r, new_r;
    v1::GetResultsRequest rr;
    rr.set_job_id(picked[i].id());
    auto ctx1 = c.context(true);
    if (const auto st = c.stub.GetResults(ctx1.get(), rr, &old_r); !st.ok()) return c.report(st);
    rr.set_job_id(new_ids[i]);
    auto ctx2 = c.context(true);
    if (const auto st = c.stub.GetResults(ctx2.get(), rr, &new_r); !st.ok()) return c.report(st);
    if (old_r.entries_size() != 1 || new_r.entries_size() != 1) continue;
    const auto& ne = new_r.entries(0);
    if (ne.state() != v1::JOB_STATE_SUCCEEDED) {
      ++failed;
      std::cerr << "demctl: recheck: job " << new_ids[i] << " " << server::state_name(ne.state()) << ": "
                << ne.error().message() << "\n";
      continue;
    }
    const auto before = scalars_of(old_r.entries(0).result());
    const auto after = scalars_of(ne.result());
    const auto cols = o.columns.empty() ? headline_columns(picked[i].kind()) : o.columns;
    for (const auto& col : cols) {
      const auto b = before.find(col), a = after.find(col);
      if (b == before.end() && a == after.end()) continue;
      const double vb = b == before.end() ? std::nan("") : b->second;
      const double va = a == after.end() ? std::nan("") : a->second;
      const double rel = vb != 0 ? (va - vb) / std::abs(vb) : std::nan("");
      const bool human = c.format == Format::kTable;
      auto show = [&](double v) {
        if (!human || !std::isfinite(v)) return number(v);
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.4g", v);
        return std::string(buf);
      };
      std::string relative = show(rel);
      if (human && std::isfinite(rel)) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%+.2f%%", 100 * rel);
        relative = buf;
      }
      t.rows.push_back({std::to_string(picked[i].id()), std::to_string(new_ids[i]),
                        server::kind_name(picked[i].kind()),
                        picked[i].physics_version().empty() ? "(none)" : picked[i].physics_version(), col, show(vb),
                        show(va), show(va - vb), relative});
    }
  }
  if (c.format == Format::kJson) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& row : t.rows) {
      nlohmann::json r;
      for (size_t k = 0; k < row.size(); ++k) r[t.header[k]] = row[k];
      rows.push_back(r);
    }
    std::cout << rows.dump(2) << "\n";
  } else {
    std::cout << render(t, c.format);
  }
  std::cerr << "demctl: recheck: same spec and seed, but a granular flow is chaotic: a change is the physics' "
               "plus noise of the order of the seed-to-seed spread (demctl results --sweep N --summary)\n";
  return failed > 0 ? 1 : 0;
}

}  // namespace dem::client
