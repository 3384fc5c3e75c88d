#pragma once
// `regolith completion bash`: a bash completion script generated from the parsed command tree,
// so it never falls behind the commands and flags it completes.

#include <CLI/CLI.hpp>
#include <string>

namespace regolith::clients {

// Completes subcommands and long flags at every level of `app`, for the command `program`; words after a flag that takes
// a value fall back to file names. Install: `regolith completion bash > /etc/bash_completion.d/regolith`
// or `source <(regolith completion bash)`.
std::string bashCompletion(const CLI::App& app, const std::string& program);

}  // namespace regolith::clients
