#pragma once
// CLI11 configuration files in YAML: `key: value` per long option name (without the dashes),
// lists as YAML sequences, subcommand options nested under the subcommand's name. Flags on the
// command line override the file. to_config writes every option with its description as a
// comment, so `--print-config` yields a complete, documented file.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace regolith::server {

class YamlConfig : public CLI::Config {
 public:
  std::string to_config(const CLI::App* app, bool default_also, bool write_description,
                        std::string prefix) const override;
  // Throws CLI::ParseError (ConfigError) naming the key for anything that is not a scalar, a
  // list of scalars or a nested map.
  std::vector<CLI::ConfigItem> from_config(std::istream& input) const override;
};

}  // namespace regolith::server
