#pragma once
// Names as the service's users type them: Params fields (the keys of `--set key=value` and
// `--vary key=v1,v2`), job kinds and job states. Shared by demd and demctl.
#include <string>
#include <string_view>
#include <vector>

#include "dem/jobs/params_text.hpp"
#include "dem/server/errors.hpp"
#include "dem/v1/service.pb.h"
#include "dem/v1/spec.pb.h"

namespace dem::server {

// Params and job kinds by name: the jobs library's (dem/jobs/params_text.hpp) itself, so
// that the server, demctl and demrun parse `key=value` the same way.
using jobs::is_param;
using jobs::kind_name;
using jobs::param_names;
using jobs::param_text;
using jobs::parse_kind;
using jobs::set_param;

std::string state_name(v1::JobState state);
Result<v1::JobState> parse_state(std::string_view text);  // any case
bool is_terminal(v1::JobState state);

}  // namespace dem::server
