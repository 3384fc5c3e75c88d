#pragma once
// Bearer-token authentication with roles.
//
// Tokens live in a YAML file, stored as SHA-256 hashes (never in the clear):
//   tokens:
//     - name: rover-7            # shown in logs and metrics
//       sha256: 9f86d08...        # hex SHA-256 of the token (scripts/make_token.sh)
//       roles: [rover]            # rover | operator | admin (any combination)
//       max_streams: 4            # concurrent telemetry streams (optional; server default)
// Clients send `authorization: Bearer <token>`. Roles:
//   rover     StreamTelemetry, GetServerInfo
//   operator  GetServerInfo, GetMap, GetMapTile, WatchMap, ExportMap, PlanPath, PlanRoutes,
//             ListSnapshots, ListModels, GetMetrics, WatchFleet
//   admin     everything an operator may, plus LoadModel, ResetMap, SaveSnapshot
// The health and reflection services stay open (they reveal nothing about the map).

#include <atomic>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace regolith::server {

enum class Role { kRover = 1, kOperator = 2, kAdmin = 4 };

// The RPCs of regolith.v1.TerrainAdvisor, for authorisation.
enum class Rpc {
  kStreamTelemetry,
  kGetServerInfo,
  kGetMap,
  kGetMapTile,
  kWatchMap,
  kExportMap,
  kPlanPath,
  kPlanRoutes,
  kListSnapshots,
  kListModels,
  kGetMetrics,
  kLoadModel,
  kResetMap,
  kSaveSnapshot,
  kWatchFleet,
};
const char* rpcName(Rpc rpc);
// Every role that may call `rpc`, as a bit set of Role values.
int rolesAllowed(Rpc rpc);

struct Principal {
  std::string name;
  int roles = 0;  // bit set of Role
  int max_streams = 0;
  std::atomic<int> open_streams{0};
};

// Lowercase hex SHA-256.
std::string sha256Hex(absl::string_view data);

class Authenticator {
 public:
  // InvalidArgument naming the file and entry for a malformed file, an unknown role, a hash that
  // is not 64 hex digits or a duplicate name.
  static absl::StatusOr<std::unique_ptr<Authenticator>> fromYaml(const std::string& path,
                                                                 int default_max_streams);
  // From the `authorization` metadata value: UNAUTHENTICATED when missing, not a bearer token,
  // or unknown.
  absl::StatusOr<Principal*> authenticate(absl::string_view authorization) const;
  // PERMISSION_DENIED when none of the principal's roles may call `rpc`.
  static absl::Status authorize(const Principal& principal, Rpc rpc);

  std::size_t size() const { return by_hash_.size(); }

 private:
  std::map<std::string, std::unique_ptr<Principal>> by_hash_;
};

}  // namespace regolith::server
