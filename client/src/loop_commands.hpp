#pragma once
// demctl's dataset and loop commands: import / datasets / dataset, synth and loop. The
// loop's simulations run as sweeps through demd (server_simulator.hpp).
#include <grpcpp/grpcpp.h>

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dem/loop/cli.hpp"
#include "dem/loop/dataset.hpp"
#include "dem/v1/service.grpc.pb.h"
#include "output.hpp"

namespace dem::client {

// What the commands need from main: the stub, a context per call (with the token and,
// when `deadline`, the --timeout), and the mapping of a failed call to an exit code
// (which also prints it).
struct Connection {
  v1::DemService::Stub& stub;
  std::function<std::unique_ptr<grpc::ClientContext>(bool deadline)> context;
  std::function<int(const grpc::Status&)> report;
  std::string server;
  Format format = Format::kTable;
};

// --set key=value: numeric Params go to `params`, the rest (rolling_model, ...) to
// `options`; each is checked against spec.proto, an error naming the key printed.
bool split_sets(const std::vector<std::string>& sets, loop::ParamMap& params, loop::OptionMap& options);

// The server's dataset as the loop's (rps 0 -> NaN).
loop::Dataset to_loop_dataset(const v1::Dataset& dataset);

int import_dataset(Connection& c, const std::string& path, const std::string& name, const std::string& source,
                   const std::string& owner);
int list_datasets(Connection& c, int limit);
// `which`: a name, or "#ID" / a plain number for an id. csv: the documented file format.
int show_dataset(Connection& c, const std::string& which, bool csv);

struct DemLoopFlags {
  std::string preset = "test";
  std::string owner;
  std::vector<std::string> sets;  // key=value: fixed Params of every run
  int priority = 0;
  // loop: the stored emulator it decides on (the shipped one by default); synth: make the
  // dataset from this emulator instead of the DEM (empty: the DEM)
  std::string emulator;
};

// `demctl loop DATASET`: fetches the dataset and the emulator, decides on it; waves and a
// confirmation run the DEM through demd.
int run_loop_command(Connection& c, const std::string& dataset, const DemLoopFlags& dem, const loop::LoopFlags& flags,
                     const std::string& command);
// `demctl synth`: a "measured" dataset from the DEM through demd; --import NAME also
// stores it on the server.
int synth_command(Connection& c, const loop::SynthFlags& synth, const DemLoopFlags& dem, const std::string& import_as,
                  const std::string& command);

}  // namespace dem::client
