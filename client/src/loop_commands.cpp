#include "loop_commands.hpp"
#include "session.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>

#include "dem/jobs/params_text.hpp"
#include "dem/jobs/sha256.hpp"
#include "dem/jobs/run_job.hpp"
#include "dem/loop/emulator_loop.hpp"
#include "dem/loop/loop.hpp"
#include "dem/loop/synth.hpp"
#include "dem/server/params_text.hpp"
#include "emulator_commands.hpp"
#include "server_simulator.hpp"

#include "dem/code_version.h"  // generated at build time: DEM_CODE_VERSION

namespace dem::client {

namespace {


std::unique_ptr<ServerSimulator> make_simulator(Connection& c, const DemLoopFlags& dem, const std::string& tag) {
  ServerSimulatorOptions o;
  o.server = c.server;
  o.preset = dem.preset;
  o.owner = dem.owner;
  o.tag = tag;
  o.priority = dem.priority;
  o.progress = &std::cerr;
  return std::make_unique<ServerSimulator>(c.stub, [&c] { return c.context(true); }, o);
}

}  // namespace

// --set key=value: numeric Params go to the fixed numbers, the rest (rolling_model, ...)
// to the fixed options. Each is checked against spec.proto here, naming the key.
bool split_sets(const std::vector<std::string>& sets, loop::ParamMap& params, loop::OptionMap& options) {
  for (const auto& kv : sets) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos) {
      std::cerr << "demctl: --set " << kv << ": expected key=value\n";
      return false;
    }
    const std::string key = kv.substr(0, eq), value = kv.substr(eq + 1);
    v1::Params scratch;
    if (auto o = server::set_param(scratch, key, value, "--set " + key); !o.ok()) {
      std::cerr << "demctl: " << o.error().to_string() << "\n";
      return false;
    }
    double x = 0;
    if (loop::parse_number(value, x))
      params[key] = x;
    else
      options[key] = value;
  }
  return true;
}


loop::Dataset to_loop_dataset(const v1::Dataset& d) {
  loop::Dataset out;
  out.name = d.name();
  for (const auto& m : d.measurements()) {
    loop::Measurement r;
    r.moisture_pct = m.moisture_percent();
    r.observable = m.observable();
    r.value = m.value();
    r.uncertainty = m.uncertainty();
    r.uncertainty_assumed = m.uncertainty_assumed();
    r.feeder = m.feeder();
    r.rps = m.rps() > 0 ? m.rps() : loop::kNan;
    r.source = m.source();
    r.note = m.note();
    r.row = m.line();
    out.rows.push_back(std::move(r));
  }
  return out;
}

int import_dataset(Connection& c, const std::string& path, const std::string& name, const std::string& source,
                   const std::string& owner) {
  auto read = loop::read_dataset_file(path);
  if (!read.ok()) return std::cerr << "demctl: " << read.error().to_string() << "; nothing imported\n", kExitUsage;
  const std::string& text = *read;
  // Checked here first, so a bad file is refused without a round trip; the server checks
  // again with the same parser (it trusts no client).
  if (auto parsed = loop::parse_dataset_csv(text, name); !parsed.ok()) {
    std::cerr << "demctl: " << path << " refused, nothing imported: " << parsed.error().to_string() << "\n";
    return kExitUsage;
  }
  v1::ImportDatasetRequest req;
  req.set_name(name);
  req.set_csv(text);
  req.set_source(source.empty() ? path : source);
  req.set_owner(owner);
  v1::Dataset resp;
  auto ctx = c.context(true);
  const auto st = c.stub.ImportDataset(ctx.get(), req, &resp);
  if (!st.ok()) return c.report(st);
  if (c.format == Format::kJson)
    std::cout << nlohmann::json{{"dataset_id", resp.id()}, {"name", resp.name()},
                                {"measurements", resp.measurement_count()}, {"sha256", resp.sha256()}}
                     .dump(2)
              << "\n";
  else
    std::cout << "dataset " << resp.id() << " \"" << resp.name() << "\": " << resp.measurement_count()
              << " measurements imported\n";
  return kExitOk;
}

int list_datasets(Connection& c, int limit) {
  v1::ListDatasetsRequest req;
  req.set_page_size(limit);
  v1::ListDatasetsResponse resp;
  auto ctx = c.context(true);
  const auto st = c.stub.ListDatasets(ctx.get(), req, &resp);
  if (!st.ok()) return c.report(st);
  if (c.format == Format::kJson) {
    nlohmann::json arr = nlohmann::json::array();
    for (const auto& d : resp.datasets())
      arr.push_back({{"id", d.id()}, {"name", d.name()}, {"owner", d.owner()}, {"source", d.source()},
                     {"measurements", d.measurement_count()}, {"created", iso_time(d.created_unix_ms())},
                     {"sha256", d.sha256()}});
    std::cout << nlohmann::json{{"datasets", arr}}.dump(2) << "\n";
    return kExitOk;
  }
  Table t{{"id", "name", "owner", "measurements", "created", "source"}, {}};
  for (const auto& d : resp.datasets())
    t.rows.push_back({std::to_string(d.id()), d.name(), d.owner(), std::to_string(d.measurement_count()),
                      iso_time(d.created_unix_ms()), d.source()});
  std::cout << render(t, c.format);
  return kExitOk;
}

namespace {

bool fetch_dataset(Connection& c, const std::string& which, v1::Dataset& out, int& rc) {
  v1::GetDatasetRequest req;
  const std::string digits = which.size() > 1 && which[0] == '#' ? which.substr(1) : which;
  const bool numeric = !digits.empty() && digits.find_first_not_of("0123456789") == std::string::npos;
  if (numeric)
    req.set_id(std::stoll(digits));
  else
    req.set_name(which);
  auto ctx = c.context(true);
  const auto st = c.stub.GetDataset(ctx.get(), req, &out);
  if (!st.ok()) {
    rc = c.report(st);
    return false;
  }
  return true;
}

}  // namespace

int show_dataset(Connection& c, const std::string& which, bool csv) {
  v1::Dataset d;
  int rc = 0;
  if (!fetch_dataset(c, which, d, rc)) return rc;
  const loop::Dataset ds = to_loop_dataset(d);
  if (csv) {
    std::cout << loop::write_dataset_csv(ds);
    return kExitOk;
  }
  if (c.format == Format::kJson) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& m : ds.rows)
      rows.push_back({{"moisture_pct", m.moisture_pct}, {"observable", m.observable}, {"value", m.value},
                      {"uncertainty", m.uncertainty}, {"uncertainty_assumed", m.uncertainty_assumed},
                      {"feeder", m.feeder}, {"rps", json_number(m.rps)}, {"source", m.source}, {"note", m.note},
                      {"line", m.row}});
    std::cout << nlohmann::json{{"id", d.id()}, {"name", d.name()}, {"owner", d.owner()}, {"source", d.source()},
                                {"sha256", d.sha256()}, {"measurements", rows}}
                     .dump(2)
              << "\n";
    return kExitOk;
  }
  Table t{{"moisture_pct", "observable", "value", "uncertainty", "feeder", "rps", "source"}, {}};
  for (const auto& m : ds.rows)
    t.rows.push_back({number(m.moisture_pct), m.observable, number(m.value),
                      number(m.uncertainty) + (m.uncertainty_assumed ? " (assumed)" : ""), m.feeder,
                      std::isfinite(m.rps) ? number(m.rps) : "", m.source});
  std::cout << "dataset " << d.id() << " \"" << d.name() << "\" (" << d.measurement_count() << " measurements)\n"
            << render(t, c.format);
  return kExitOk;
}

namespace {

// How the model of `preset` with these Params fixed scales a given adhesion force, as the
// jobs resolve it: {log10 of its factor, log10(d_model / d_real)} (emulator_loop.hpp).
Result<std::pair<double, double>> adhesion_link(const std::string& preset, const loop::ParamMap& fixed,
                                                const loop::OptionMap& options) {
  v1::JobSpec spec;
  spec.set_kind(v1::REPOSE);
  spec.set_preset(preset);
  char text[32];
  for (const auto& [k, v] : fixed) {
    std::snprintf(text, sizeof text, "%.17g", v);
    if (auto st = jobs::set_param(*spec.mutable_params(), k, text); !st.ok()) return st.error();
  }
  for (const auto& [k, v] : options)
    if (auto st = jobs::set_param(*spec.mutable_params(), k, v); !st.ok()) return st.error();
  auto resolved = jobs::resolve_spec(spec);
  if (!resolved.ok()) return resolved.error();
  const jobs::AdhesionScaling s = jobs::adhesion_scaling(resolved->params());
  return std::pair<double, double>{std::log10(s.factor), std::log10(s.coarse_grain_ratio)};
}

}  // namespace

// `demctl loop DATASET`: the one loop, on the stored emulator (emulator_loop.hpp); its
// waves and confirmation run the DEM through demd at the emulator's preset.
int run_loop_command(Connection& c, const std::string& which, const DemLoopFlags& dem, const loop::LoopFlags& flags,
                     const std::string& command) {
  v1::Dataset d;
  int rc = 0;
  if (!fetch_dataset(c, which, d, rc)) return rc;
  const loop::Dataset ds = to_loop_dataset(d);
  auto data = fetch_emulator(c, dem.emulator);
  // A name the server does not hold is NOT_FOUND (exit 4, docs/service.md), not a failed loop.
  if (!data.ok()) {
    std::cerr << "demctl: --emulator: " << data.error().to_string() << "\n";
    if (data.error().code != Error::Code::kNotFound) return kExitJobFailed;
    if (dem.emulator == "quick")  // the default: the shipped one, once imported
      std::cerr << "demctl: the shipped emulator is imported with: demctl emulator import data/emulators/quick.json\n";
    return kExitNotFound;
  }
  auto o = loop::loop_options_from_flags(flags);
  if (!o.ok()) return std::cerr << "demctl: " << o.error().to_string() << "\n", kExitUsage;
  const bool adhesion_measured = std::any_of(ds.rows.begin(), ds.rows.end(), [](const loop::Measurement& m) {
    return m.observable == "adhesion_force_n";
  });
  if (adhesion_measured) {  // the rows are read through the model's coarse-graining
    if (auto link = adhesion_link(data->preset, data->fixed_params, data->fixed_options); link.ok())
      std::tie(o->adhesion_log10_factor, o->log10_coarse_grain_ratio) = *link;
    else  // the rows are then not predicted, and the report says so
      std::cerr << "demctl: the emulator's coarse-graining: " << link.error().to_string() << "\n";
  }
  std::cerr << "demctl: loop on dataset " << d.id() << " \"" << ds.name << "\" (" << ds.rows.size()
            << " measurements) on emulator " << dem.emulator << " (" << data->preset << " preset, "
            << data->runs.size() << " DEM runs), bootstrap " << o->bootstrap << ", power datasets "
            << o->power_datasets << (flags.waves > 0 ? ", waves " + std::to_string(flags.waves) : std::string())
            << (flags.confirm ? ", confirmation on the DEM" : "") << "\n";
  if (flags.waves > 0) {  // new runs must be of the emulator's physics: the server says whether it still is
    v1::GetEmulatorRequest req;
    req.set_name(dem.emulator);
    v1::Emulator stored;
    auto ctx = c.context(true);
    if (!c.stub.GetEmulator(ctx.get(), req, &stored).ok() || stored.stale())
      return std::cerr << "demctl: --waves: emulator " << dem.emulator << " is of physics " << data->physics_version
                       << ", not the server's: new runs would not belong to it (rebuild it)\n",
             kExitUsage;
  }
  std::unique_ptr<ServerSimulator> sim;
  if (flags.waves > 0 || flags.confirm) {
    DemLoopFlags on_dem = dem;
    on_dem.preset = data->preset;  // the DEM the emulator stands in for
    on_dem.sets.clear();
    sim = make_simulator(c, on_dem, "loop " + ds.name + " on " + dem.emulator);
  }
  auto run = loop::run_loop(ds, *data, sim.get(), *o, flags, "loop " + ds.name);
  if (!run.ok()) return std::cerr << "demctl: loop failed: " << run.error().to_string() << "\n", kExitJobFailed;
  if (run->added_runs > 0 && emulator_put(c, run->emulator, dem.owner) != kExitOk)
    std::cerr << "demctl: the grown emulator was not stored (above); its runs stay in the database as jobs\n";
  // What the decision rests on, so a report can be traced to the very emulator and code.
  const std::string emulator_sha256 = jobs::sha256_hex(loop::to_json(run->emulator).dump());
  run->report.provenance = "emulator " + run->emulator.name + " sha256 " + emulator_sha256 + " (physics " +
                           run->emulator.physics_version + ", " + std::to_string(run->emulator.runs.size()) +
                           " runs), code " + DEM_CODE_VERSION;
  const nlohmann::json extra = {{"command", command},
                                {"code_version", DEM_CODE_VERSION},
                                {"dataset_id", d.id()},
                                {"dataset_sha256", d.sha256()},
                                {"emulator_physics_version", run->emulator.physics_version},
                                {"emulator_sha256", emulator_sha256}};
  if (auto st = loop::write_loop_outputs(*run, flags, extra); !st.ok())
    return std::cerr << "demctl: " << st.error().to_string() << "\n", kExitJobFailed;
  return kExitOk;
}

int synth_command(Connection& c, const loop::SynthFlags& flags, const DemLoopFlags& dem, const std::string& import_as,
                  const std::string& command) {
  auto spec = loop::synth_spec_from_flags(flags);
  if (!spec.ok()) return std::cerr << "demctl: " << spec.error().to_string() << "\n", kExitUsage;
  loop::OptionMap fixed_options;
  if (!split_sets(dem.sets, spec->fixed, fixed_options)) return kExitUsage;
  for (const auto& [k, v] : fixed_options) spec->options.emplace(k, v);
  // The DEM through demd, or a stored emulator of it (then of the emulator's preset).
  std::unique_ptr<loop::Simulator> sim;
  std::string preset = dem.preset;
  if (!dem.emulator.empty()) {
    auto data = fetch_emulator(c, dem.emulator);
    // A name the server does not hold is NOT_FOUND (exit 4, docs/service.md), not a failed synth.
    if (!data.ok())
      return std::cerr << "demctl: --emulator: " << data.error().to_string() << "\n",
             data.error().code == Error::Code::kNotFound ? kExitNotFound : kExitJobFailed;
    auto em = loop::Emulator::fit(*data);
    if (!em.ok()) return std::cerr << "demctl: --emulator: " << em.error().to_string() << "\n", kExitJobFailed;
    preset = data->preset;
    // The emulator's fixed Params are the model's: in the truth file and in its coarse-graining.
    for (const auto& [k, v] : data->fixed_params) spec->fixed.emplace(k, v);
    if (flags.observables.empty()) {  // the default list, less what this emulator cannot give
      std::vector<std::string> kept;
      for (const auto& name : spec->observables) {
        const auto* info = loop::find_observable(name);
        if (info != nullptr && em->find(info->experiment, name) != nullptr) kept.push_back(name);
      }
      if (kept.empty())
        return std::cerr << "demctl: --emulator " << dem.emulator << " emulates none of the default observables\n",
               kExitUsage;
      if (kept.size() < spec->observables.size())
        std::cerr << "demctl: observables " << [&] {
          std::string t;
          for (const auto& k : kept) t += (t.empty() ? "" : ",") + k;
          return t;
        }() << " (those emulator " << dem.emulator << " has; --observables to choose)\n";
      spec->observables = kept;
    }
    sim = std::make_unique<loop::EmulatorSimulator>(std::move(*em));
  } else {
    sim = make_simulator(c, dem, "synth " + flags.out);
  }
  if (!std::isnan(spec->adhesion_exponent)) {  // the grains' adhesion rows need the model's side of the law
    auto link = adhesion_link(preset, spec->fixed, spec->options);
    if (!link.ok()) return std::cerr << "demctl: --measure-adhesion: " << link.error().to_string() << "\n", kExitUsage;
    std::tie(spec->adhesion_log10_factor, spec->log10_coarse_grain_ratio) = *link;
  }
  auto res = loop::synthesize(*spec, *sim);
  if (!res.ok()) return std::cerr << "demctl: synth failed: " << res.error().to_string() << "\n", kExitJobFailed;
  res->truth["simulator"] = sim->describe();
  const auto cost = sim->cost();
  res->truth["simulations"] = cost.simulations;
  res->truth["reused"] = cost.reused;
  res->truth["wall_s"] = cost.wall_s;
  if (auto st = loop::write_synth_outputs(*res, flags, command, DEM_CODE_VERSION); !st.ok())
    return std::cerr << "demctl: " << st.error().to_string() << "\n", kExitJobFailed;
  if (!import_as.empty()) return import_dataset(c, flags.out, import_as, "demctl synth (truth: " + flags.truth + ")", dem.owner);
  return kExitOk;
}

}  // namespace dem::client
