#pragma once
// The browser ground station (`regolith view`): an HTTP gateway that serves the page (web/,
// bundled offline) and turns its JSON calls into regolith.v1 RPCs on a server.
//
// It holds no credentials: every browser request carries its own `Authorization: Bearer`
// token, which the gateway forwards as the gRPC call's metadata, so the server's roles decide
// (an unauthenticated session gets HTTP 401, a role that may not call the RPC 403). The
// connection to the server uses the client's TLS options; the page itself is served over
// HTTPS when a certificate and key are given, and on loopback by default.
//
// Endpoints (JSON; map positions in the server's map frame, metres):
//   GET  /api/info        ServerInfo            GET  /api/metrics    ServerMetrics
//   GET  /api/live        NDJSON lines: {"type":"map",...} (WatchMap: changed tiles, layer
//                         values as base64 little-endian float32), {"type":"fleet",...}
//                         (WatchFleet), {"type":"error",...}; a blank line each second
//   POST /api/routes      PlanRoutesRequest -> PlanRoutesResponse (one weight: one route)
//   GET  /api/snapshots   ListSnapshots         POST /api/snapshots  {"name","overwrite"}
//   GET  /api/export?format=geotiff|cog|png|png-cost|png-entropy|octomap[&snapshot=NAME]
//   GET  /api/geo?x=&y=   latitude/longitude of a map position on the frame's body
//   GET  /api/map?snapshot=NAME   a saved snapshot's whole map, as one tile of /api/live's shape

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "regolith/clients/RegolithClient.h"

namespace regolith::view {

using clients::ConnectionOptions;

struct GroundStationOptions {
  std::string server = "127.0.0.1:50051";  // the regolith-server to talk to (gRPC)
  ConnectionOptions connection;            // TLS towards it; its token is never used
  std::string listen_host = "127.0.0.1";
  int listen_port = 8080;  // 0: any free port (see GroundStation::port)
  std::string web_dir;     // the built page (index.html, app.js); empty: the build's web/
  std::string tls_cert_file, tls_key_file;  // both set: HTTPS
  int watch_interval_ms = 250;              // map and fleet updates at most this often
  int max_live_feeds = 16;                  // concurrent /api/live streams (503 beyond)
};

// The page: $REGOLITH_WEB_DIR, else where `make` puts it.
std::string defaultWebDir();

class GroundStation {
 public:
  // Binds and starts serving on its own threads: InvalidArgument for a missing page or a
  // half-given TLS pair, Unavailable when the port cannot be bound.
  static absl::StatusOr<std::unique_ptr<GroundStation>> start(GroundStationOptions options);
  ~GroundStation();  // stops serving and ends every live feed

  int port() const;
  std::string url() const;  // http(s)://host:port/
  // Blocks until stop() (from another thread or a signal handler's thread).
  void wait();
  void stop();

 private:
  struct Impl;
  explicit GroundStation(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::view
