// demctl's commands on measured data, the loop, the emulator and a job's files: rows of the
// command table (session.hpp) over the functions of loop_commands, emulator_commands,
// recheck and files_command.
#include <memory>
#include <string>

#include "cli_checks.hpp"
#include "emulator_commands.hpp"
#include "files_command.hpp"
#include "loop_commands.hpp"
#include "recheck.hpp"
#include "session.hpp"

namespace dem::client {
namespace {

class ImportCommand final : public Command {
 public:
  const char* name() const override { return "import"; }
  const char* help() const override { return "store a measured dataset (CSV, docs/measurements.md) on the server"; }
  void add_options(CLI::App& sub) override {
    sub.add_option("file", file_, "the CSV file")->required();
    sub.add_option("--name", name_, "dataset name: letters, digits, . _ -")->required();
    sub.add_option("--source", source_, "where the data came from (default: the file's path)");
    sub.add_option("--owner", owner_, "who imports (default: $USER)");
  }
  int run(Session& s) override { return import_dataset(s.conn, file_, name_, source_, s.owner(owner_)); }

 private:
  std::string file_, name_, source_, owner_;
};

class DatasetsCommand final : public Command {
 public:
  const char* name() const override { return "datasets"; }
  const char* help() const override { return "list the stored datasets"; }
  void add_options(CLI::App& sub) override {
    sub.add_option("--limit", limit_)->check(CLI::Range(1, 1000))->capture_default_str();
  }
  int run(Session& s) override { return list_datasets(s.conn, limit_); }

 private:
  int limit_ = 100;
};

class DatasetCommand final : public Command {
 public:
  const char* name() const override { return "dataset"; }
  const char* help() const override { return "one dataset's measurements (NAME or ID)"; }
  void add_options(CLI::App& sub) override {
    sub.add_option("dataset", which_, "name or id")->required();
    sub.add_flag("--csv", csv_, "print it in the import format (to edit and re-import)");
  }
  int run(Session& s) override { return show_dataset(s.conn, which_, csv_); }

 private:
  std::string which_;
  bool csv_ = false;
};

// The DEM options of the loop and of synth: where their runs go.
void add_dem_flags(CLI::App& sub, DemLoopFlags& f) {
  sub.add_option("--preset", f.preset, "DEM preset of every run: paper, quick or test")
      ->check(CLI::IsMember({"paper", "quick", "test"}))
      ->capture_default_str();
  sub.add_option("--set", f.sets, "key=value: a Params field fixed in every run (repeatable)");
  sub.add_option("--owner", f.owner, "who submits the runs (default: $USER)");
  sub.add_option("--priority", f.priority, "of the runs, -100..100")->check(CLI::Range(-100, 100));
}

class LoopCommand final : public Command {
 public:
  const char* name() const override { return "loop"; }
  const char* help() const override {
    return "decide which model term a stored dataset needs, on an emulator of the DEM grown by DEM runs where it decides";
  }
  void add_options(CLI::App& sub) override {
    sub.add_option("dataset", dataset_, "name or id of a stored dataset")->required();
    sub.add_option("--emulator", dem_.emulator,
                   "the stored emulator of the DEM it decides on (demctl emulator list); its waves and confirmation "
                   "run the DEM at its preset")
        ->capture_default_str();
    sub.add_option("--owner", dem_.owner, "who submits the DEM runs of waves and confirmation (default: $USER)");
    sub.add_option("--priority", dem_.priority, "of those runs, -100..100")->check(CLI::Range(-100, 100));
    loop::add_loop_flags(sub, flags_);
  }
  int run(Session& s) override {
    dem_.owner = s.owner(dem_.owner);
    return run_loop_command(s.conn, dataset_, dem_, flags_, s.command_line);
  }

 private:
  std::string dataset_;
  DemLoopFlags dem_ = [] {
    DemLoopFlags f;
    f.emulator = "quick";  // the shipped emulator (data/emulators/quick.json)
    return f;
  }();
  loop::LoopFlags flags_;
};

class SynthCommand final : public Command {
 public:
  const char* name() const override { return "synth"; }
  const char* help() const override {
    return "make a 'measured' dataset from the DEM with hidden model terms (the truth goes to its own file)";
  }
  void add_options(CLI::App& sub) override {
    loop::add_synth_flags(sub, synth_);
    add_dem_flags(sub, dem_);
    sub.add_option("--emulator", dem_.emulator,
                   "make it from this stored emulator instead of the DEM (a reduced model: seconds, no runs; "
                   "the truth file says so)");
    sub.add_option("--import", import_as_, "also store the dataset on the server under this name");
  }
  int run(Session& s) override {
    dem_.owner = s.owner(dem_.owner);
    return synth_command(s.conn, synth_, dem_, import_as_, s.command_line);
  }

 private:
  loop::SynthFlags synth_;
  DemLoopFlags dem_;
  std::string import_as_;
};

class RecheckCommand final : public Command {
 public:
  const char* name() const override { return "recheck"; }
  const char* help() const override {
    return "re-run a sample of stale results (other physics version) under the current physics; old vs new";
  }
  void add_options(CLI::App& sub) override {
    sub.add_option("--sweep", o_.sweep_id, "only this sweep's stale jobs");
    sub.add_option("--sample", o_.sample, "jobs re-run, spread evenly over the stale ones")
        ->check(CLI::Range(1, 100))
        ->capture_default_str();
    sub.add_option("--columns", o_.columns, "result fields compared, a,b,c (default: each kind's headline)")
        ->delimiter(',');
    sub.add_option("--owner", o_.owner, "who submits the re-runs (default: $USER)");
    sub.add_flag("--list", o_.list_only, "list the stale jobs, run nothing");
  }
  int run(Session& s) override {
    o_.owner = s.owner(o_.owner);
    return recheck_command(s.conn, o_);
  }

 private:
  RecheckOptions o_;
};

// emulator build | show | export | import | list: one command with its own subcommands.
class EmulatorCommand final : public Command {
 public:
  const char* name() const override { return "emulator"; }
  const char* help() const override {
    return "an emulator of the DEM: build its design through demd, show, export, import";
  }
  void add_options(CLI::App& sub) override {
    sub.require_subcommand(1);
    build_ = sub.add_subcommand(
        "build", "run the design (resumable: only runs the database lacks), fit, store on the server, print the error table");
    build_->add_option("name", o_.name, "emulator name: letters, digits, . _ -")->required();
    build_->add_option("--preset", o_.preset, "DEM preset of every run")
        ->check(CLI::IsMember({"paper", "quick", "test"}))
        ->capture_default_str();
    build_->add_option("--inputs", o_.inputs, "design inputs, adhesion_force first (docs/loop.md)")
        ->delimiter(',')
        ->capture_default_str();
    build_->add_option("--experiments", o_.experiments, "repose, short_feeder, long_feeder")
        ->delimiter(',')
        ->capture_default_str();
    build_->add_option("--points", o_.points, "Halton points (a larger design extends a smaller one)")
        ->check(CLI::Range(1, 4096))
        ->capture_default_str();
    build_->add_option("--base-line", o_.base_line,
                       "points on the base model's slice (rolling 0, wall adhesion = particles', base friction) "
                       "besides the Halton points, where the loop's null model lives")
        ->check(CLI::Range(0, 4096))
        ->capture_default_str();
    build_->add_option("--seeds", o_.seeds, "replicate seeds of every point")
        ->delimiter(',')
        ->check(unsigned_digits())
        ->capture_default_str();
    build_->add_option("--replicate-points", o_.replicate_points,
                       "EXPERIMENT=N: that experiment runs its seeds after the first only at Halton points 1..N "
                       "and the base line (where its noise is small against the emulator's error; repeatable)");
    build_->add_option("--set", o_.sets, "key=value: a Params field fixed in every run (repeatable)");
    build_->add_option("--owner", o_.owner, "who submits (default: $USER)");
    build_->add_option("--priority", o_.priority, "of the runs, -100..100")->check(CLI::Range(-100, 100));
    build_->add_option("--out", o_.out, "also write the emulator file here");
    build_->add_option("--poll", o_.poll_s, "seconds between looks at the design's jobs while it runs")
        ->check(CLI::Range(0.05, 600.0))
        ->capture_default_str();
    build_->add_flag("--no-wait", no_wait_, "submit what is missing, store what is done, return");
    build_->add_flag("--collect-only", no_submit_, "submit nothing: store what the database holds now");
    show_ = sub.add_subcommand("show", "design, runs and leave-one-out error table of an emulator");
    show_->add_option("emulator", which_, "a stored emulator's name, or a file (path with / or .json)")->required();
    export_ = sub.add_subcommand("export", "write a stored emulator's file");
    export_->add_option("name", which_)->required();
    export_->add_option("file", file_)->required();
    import_ = sub.add_subcommand("import", "store an emulator file on the server (under the name it holds)");
    import_->add_option("file", file_)->required();
    import_->add_option("--owner", owner_, "who stores it (default: $USER)");
    list_ = sub.add_subcommand("list", "the stored emulators");
  }
  int run(Session& s) override {
    if (*build_) {
      o_.owner = s.owner(o_.owner);
      o_.wait = !no_wait_ && !no_submit_;  // collecting only: what is there now
      o_.submit = !no_submit_;
      o_.command = s.command_line;
      return emulator_build(s.conn, o_);
    }
    if (*show_) return emulator_show(s.conn, which_);
    if (*export_) return emulator_export(s.conn, which_, file_);
    if (*import_) return emulator_import(s.conn, file_, s.owner(owner_));
    return emulator_list(s.conn);
  }

 private:
  EmulatorBuildOptions o_;
  std::string which_, file_, owner_;
  bool no_wait_ = false, no_submit_ = false;
  CLI::App *build_ = nullptr, *show_ = nullptr, *export_ = nullptr, *import_ = nullptr, *list_ = nullptr;
};

class FilesCommand final : public Command {
 public:
  const char* name() const override { return "files"; }
  const char* help() const override {
    return "fetch a job's snapshot files into a folder (resumes a broken transfer)";
  }
  void add_options(CLI::App& sub) override {
    sub.add_option("id", o_.job_id, "the job")->required();
    sub.add_option("--out", o_.out_dir, "folder (default: job-ID)");
    sub.add_flag("--list", o_.list_only, "list the files and their sizes, fetch nothing");
  }
  int run(Session& s) override { return files_command(s.conn, o_); }

 private:
  FilesOptions o_;
};

}  // namespace

std::vector<std::unique_ptr<Command>> data_commands() {
  std::vector<std::unique_ptr<Command>> t;
  t.push_back(std::make_unique<FilesCommand>());
  t.push_back(std::make_unique<ImportCommand>());
  t.push_back(std::make_unique<DatasetsCommand>());
  t.push_back(std::make_unique<DatasetCommand>());
  t.push_back(std::make_unique<LoopCommand>());
  t.push_back(std::make_unique<SynthCommand>());
  t.push_back(std::make_unique<EmulatorCommand>());
  t.push_back(std::make_unique<RecheckCommand>());
  return t;
}

}  // namespace dem::client
