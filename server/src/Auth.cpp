#include "regolith/server/Auth.h"

#include <openssl/evp.h>
#include <yaml-cpp/yaml.h>

#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace regolith::server {
namespace {

constexpr int kRover = static_cast<int>(Role::kRover);
constexpr int kOperator = static_cast<int>(Role::kOperator);
constexpr int kAdmin = static_cast<int>(Role::kAdmin);

}  // namespace

const char* rpcName(Rpc rpc) {
  switch (rpc) {
    case Rpc::kStreamTelemetry:
      return "StreamTelemetry";
    case Rpc::kGetServerInfo:
      return "GetServerInfo";
    case Rpc::kGetMap:
      return "GetMap";
    case Rpc::kGetMapTile:
      return "GetMapTile";
    case Rpc::kWatchMap:
      return "WatchMap";
    case Rpc::kExportMap:
      return "ExportMap";
    case Rpc::kPlanPath:
      return "PlanPath";
    case Rpc::kPlanRoutes:
      return "PlanRoutes";
    case Rpc::kListSnapshots:
      return "ListSnapshots";
    case Rpc::kListModels:
      return "ListModels";
    case Rpc::kGetMetrics:
      return "GetMetrics";
    case Rpc::kLoadModel:
      return "LoadModel";
    case Rpc::kResetMap:
      return "ResetMap";
    case Rpc::kSaveSnapshot:
      return "SaveSnapshot";
    case Rpc::kWatchFleet:
      return "WatchFleet";
  }
  return "?";
}

int rolesAllowed(Rpc rpc) {
  switch (rpc) {
    case Rpc::kStreamTelemetry:
      return kRover;
    case Rpc::kGetServerInfo:
      return kRover | kOperator | kAdmin;
    case Rpc::kLoadModel:
    case Rpc::kResetMap:
    case Rpc::kSaveSnapshot:
      return kAdmin;
    default:
      return kOperator | kAdmin;
  }
}

std::string sha256Hex(absl::string_view data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(data.data(), data.size(), digest, &length, EVP_sha256(), nullptr);
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned int i = 0; i < length; ++i) {
    out += hex[digest[i] >> 4];
    out += hex[digest[i] & 15];
  }
  return out;
}

absl::StatusOr<std::unique_ptr<Authenticator>> Authenticator::fromYaml(const std::string& path,
                                                                       int default_max_streams) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.what()));
  }
  // Subscripting a scalar throws: check the shape first (found by fuzz/parsers).
  if (!root.IsMap() || !root["tokens"] || !root["tokens"].IsSequence()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": needs a 'tokens' list"));
  }
  auto auth = std::unique_ptr<Authenticator>(new Authenticator());
  std::set<std::string> names;
  int index = 0;
  for (const auto& t : root["tokens"]) {
    const std::string where = absl::StrCat(path, ": tokens[", index++, "]");
    try {
      auto p = std::make_unique<Principal>();
      if (!t.IsMap() || !t["name"] || !t["sha256"] || !t["roles"]) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": needs name, sha256 and roles"));
      }
      p->name = t["name"].as<std::string>();
      std::string hash = absl::AsciiStrToLower(t["sha256"].as<std::string>());
      if (hash.size() != 64 || hash.find_first_not_of("0123456789abcdef") != std::string::npos) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ".sha256: not 64 hex digits (store the hash, not the token)"));
      }
      for (const auto& r : t["roles"]) {
        const std::string role = r.as<std::string>();
        if (role == "rover") {
          p->roles |= kRover;
        } else if (role == "operator") {
          p->roles |= kOperator;
        } else if (role == "admin") {
          p->roles |= kAdmin;
        } else {
          return absl::InvalidArgumentError(
              absl::StrCat(where, ".roles: '", role, "' is not rover, operator or admin"));
        }
      }
      p->max_streams = t["max_streams"] ? t["max_streams"].as<int>() : default_max_streams;
      if (p->max_streams < 0) {
        return absl::InvalidArgumentError(absl::StrCat(where, ".max_streams: must be >= 0"));
      }
      if (!names.insert(p->name).second) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ".name: '", p->name, "' appears twice"));
      }
      if (!auth->by_hash_.emplace(hash, std::move(p)).second) {
        return absl::InvalidArgumentError(absl::StrCat(where, ".sha256: the same token twice"));
      }
    } catch (const YAML::Exception& e) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": ", e.what()));
    }
  }
  return auth;
}

absl::StatusOr<Principal*> Authenticator::authenticate(absl::string_view authorization) const {
  if (authorization.empty()) {
    return absl::UnauthenticatedError(
        "no credentials: send 'authorization: Bearer <token>' metadata");
  }
  constexpr absl::string_view kBearer = "Bearer ";
  if (!absl::StartsWithIgnoreCase(authorization, kBearer)) {
    return absl::UnauthenticatedError("authorization: not a bearer token");
  }
  const auto it = by_hash_.find(sha256Hex(authorization.substr(kBearer.size())));
  if (it == by_hash_.end()) return absl::UnauthenticatedError("authorization: unknown token");
  return it->second.get();
}

absl::Status Authenticator::authorize(const Principal& principal, Rpc rpc) {
  if (principal.roles & rolesAllowed(rpc)) return absl::OkStatus();
  return absl::PermissionDeniedError(
      absl::StrCat("token '", principal.name, "' may not call ", rpcName(rpc)));
}

}  // namespace regolith::server
