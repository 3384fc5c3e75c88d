#pragma once
// regolith-server's configuration as one typed value. Every field is a long option
// (`--map-size 120,120`) and the same key in the YAML file given with `--config` (`map-size:
// [120, 120]`); flags override the file, the file overrides the defaults. `--print-config`
// writes the merged result as a complete, commented YAML file.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/mapping/Grid.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace regolith::server {

struct TlsConfig {
  std::string cert;       // server certificate chain (PEM); empty: plain gRPC
  std::string key;        // its private key (PEM)
  std::string client_ca;  // CA (PEM) of the client certificates required (mutual TLS)
};

struct ListenConfig {
  std::string address = "127.0.0.1:50051";  // host:port; port 0 picks a free one
  std::string port_file;                    // the bound port is written here once listening
  int max_message_bytes = 4 << 20;          // largest message a client may send
  TlsConfig tls;
};

struct ModelConfig {
  std::string model;      // a bundle directory, or a bundle name in `library`
  std::string library;    // --model-dir: a directory of bundle directories
  std::string catalogue;  // terrain class catalogue YAML; empty: rock 0.3, sand 2.0
  // "bundle" (each bundle's own inference_precision), or "fp32" / "int16" / "bf16" for every model
  // loaded, switched ones included.
  std::string inference_precision = "bundle";
  // The share of validation windows every loaded model's novelty threshold flags (0: each
  // bundle's own; ModelBundle::setNoveltyFalseAlarm).
  double novelty_false_alarm = 0;
};

struct MapConfig {
  std::string body_crs = "IAU_2015:49900";  // geographic CRS of the body (Mars)
  double origin_latitude_deg = 18.4447;     // the site frame's origin on the body
  double origin_longitude_deg = 77.4508;
  std::vector<double> origin_m = {-60, -60};  // south-west corner x, y in the site frame [m]
  std::vector<double> size_m = {120, 120};    // width, height [m]
  double resolution_m = 0.5;                  // cell size [m]
  std::string prior_map;                      // GeoTIFF prior in the map's CRS
  float prior_weight = 1.0f;                  // prior mass relative to the uniform prior
  std::string data_dir;                       // durable map and snapshots; empty: in memory
  double max_store_mb = 0;                    // cap on <data_dir>/map.sqlite [MB]; 0: none

  // The grid the sizes describe (cells rounded up to cover the size).
  mapping::GridGeometry geometry() const;
};

struct AuthConfig {
  std::string tokens;              // YAML of hashed bearer tokens; empty: every client trusted
  int max_streams_per_token = 16;  // unless a token's entry says; 0: no limit
};

struct LogConfig {
  std::string format = "text";  // text or json (JSON Lines)
  std::string level = "info";   // debug, info, warning or error
};

struct ServerConfig {
  ListenConfig listen;
  ModelConfig models;
  MapConfig map;
  AuthConfig auth;
  LogConfig log;
  ServiceOptions service;       // batching, planning budgets and every per-request limit
  double shutdown_grace_s = 5;  // on SIGTERM, time streams get to finish [s]

  // The rules no single option can check: a model is given, the map has a positive size and
  // resolution, TLS key and certificate come together. InvalidArgument naming the option.
  absl::Status validate() const;
  // Whether the listener is reachable only from this machine.
  bool loopbackOnly() const;
};

// Registers every option on `app`, bound to `config`'s fields, plus --config (the YAML file;
// an unknown key is an error naming it), --version and --print-config (into `print_config`).
void addServerOptions(CLI::App& app, ServerConfig& config, bool& print_config);

// Parses the arguments (argv[0] is the program) into a config: flags over --config's file over
// the defaults, then validate(). InvalidArgument with CLI11's message for a bad flag or key.
absl::StatusOr<ServerConfig> parseServerConfig(const std::vector<std::string>& arguments);

}  // namespace regolith::server
