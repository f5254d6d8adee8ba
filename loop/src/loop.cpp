#include "dem/loop/loop.hpp"

#include "dem/loop/cli.hpp"

#include <cmath>
#include <fstream>
#include <iostream>
#include <map>

namespace dem::loop {

std::string LoopRun::text() const {
  std::string t = report.text();
  if (waves) t += waves->text();
  if (confirmation) t += confirmation->text();
  if (!t.empty() && t.back() != '\n') t += '\n';  // a file of lines, whatever part ends it
  return t;
}

nlohmann::json LoopRun::to_json() const {
  nlohmann::json j = report.to_json();
  if (waves) j["waves"] = waves->to_json();
  if (confirmation) {
    j["confirmation"] = confirmation->to_json();
    j["confirmation"]["new_runs"] = confirmation_cost.simulations;
    j["confirmation"]["reused_runs"] = confirmation_cost.reused;
  }
  return j;
}

Result<LoopRun> run_loop(const Dataset& dataset, EmulatorData data, Simulator* simulator,
                         const EmulatorLoopOptions& options, const LoopFlags& flags, const std::string& label) {
  if (simulator == nullptr && flags.waves > 0)
    return invalid_argument("--waves", "waves run the simulator the emulator stands for, and none is given here");
  if (simulator == nullptr && flags.confirm)
    return invalid_argument("--confirm", "a confirmation runs the simulator the emulator stands for, and none is given");
  LoopRun out;
  auto em = Emulator::fit(data);
  if (!em.ok()) return em.error();
  if (flags.waves > 0) {
    WaveOptions w;
    w.max_waves = flags.waves;
    w.runs_per_wave = flags.wave_runs;
    w.run_budget = flags.run_budget;
    w.label = label;
    auto waves = run_emulator_waves(dataset, data, *simulator, options, w);
    if (!waves.ok()) return waves.error();
    out.report = waves->report;
    out.added_runs = waves->added_runs;
    if (waves->added_runs > 0) {
      waves->grown.command = data.command;
      data = waves->grown;
      em = Emulator::fit(data);
      if (!em.ok()) return em.error();
    }
    out.waves = std::move(*waves);
  } else {
    auto rep = run_emulator_loop(dataset, *em, options);
    if (!rep.ok()) return rep.error();
    out.report = std::move(*rep);
  }
  if (flags.confirm) {
    const SimCost before = simulator->cost();
    auto conf = confirm_on_simulator(out.report, *em, dataset, *simulator, data.seeds, flags.confirm_runs);
    if (!conf.ok()) return conf.error();
    out.confirmation = std::move(*conf);
    const SimCost after = simulator->cost();
    out.confirmation_cost.simulations = after.simulations - before.simulations;
    out.confirmation_cost.reused = after.reused - before.reused;
  }
  out.emulator = std::move(data);
  return out;
}

Status write_loop_outputs(const LoopRun& run, const LoopFlags& flags, const nlohmann::json& extra) {
  const std::string text = run.text();
  if (!flags.quiet) std::cout << text;
  nlohmann::json j = run.to_json();
  for (const auto& [k, v] : extra.items()) j[k] = v;
  if (!flags.json.empty() && !(std::ofstream(flags.json) << j.dump(2) << "\n"))
    return Error{Error::Code::kIo, "--json", "cannot write " + flags.json};
  if (!flags.text.empty() && !(std::ofstream(flags.text) << text))
    return Error{Error::Code::kIo, "--text", "cannot write " + flags.text};
  return {};
}

Result<EmulatorData> build_emulator(EmulatorData d, Simulator& simulator) {
  d.runs.clear();
  for (auto e : d.experiments) {
    std::map<std::uint64_t, std::vector<EmulatorRun>> by_seed;
    for (auto& run : d.design_runs(e)) by_seed[run.seed].push_back(std::move(run));
    for (auto& [seed, runs] : by_seed) {
      SimRequest req;
      req.seeds = {seed};
      req.stage = "emulator design";
      for (const auto& r : runs) req.points.push_back(d.sim_point(e, r.params));
      auto outcomes = simulator.evaluate(req);
      if (!outcomes.ok()) return outcomes.error();
      if (outcomes->size() != runs.size())
        return Error{Error::Code::kInternal, "simulator", "answered " + std::to_string(outcomes->size()) +
                                                              " points of " + std::to_string(runs.size())};
      for (size_t i = 0; i < runs.size(); ++i) {
        EmulatorRun& r = runs[i];
        r.physics_version = d.physics_version;
        for (const auto& [name, est] : (*outcomes)[i])
          if (std::isfinite(est.mean)) r.observables[name] = est.mean;
        r.state = r.observables.empty() ? "failed" : "succeeded";
        if (r.observables.empty()) r.error = "the simulator gave no number at this point";
        d.runs.push_back(std::move(r));
      }
    }
  }
  if (auto st = check_emulator(d); !st.ok()) return st.error();
  return d;
}

}  // namespace dem::loop
