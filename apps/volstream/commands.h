// Subcommand registration: each adds its CLI11 subcommand and the action run when it is chosen.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>

#include "volstream/core/status.h"

namespace vs::cli {

using Action = std::function<Status()>;

void addInfoCommand(CLI::App& app, Action& action);
void addAnalyzeCommand(CLI::App& app, Action& action);
void addGenerateCommand(CLI::App& app, Action& action);

}  // namespace vs::cli
