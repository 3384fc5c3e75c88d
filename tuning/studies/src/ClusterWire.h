#pragma once
// Bundle folders as message blobs, and scratch folders on workers (ClusterStudies.cpp).

#include <filesystem>

#include "absl/status/status.h"
#include "regolith/cluster/Message.h"

namespace regolith::tuning {
namespace fs = std::filesystem;

// A bundle folder's files as blobs of `out` (flat: a bundle has no subfolders), their names in
// out.header["bundle_files"].
absl::Status packFolder(const fs::path& dir, cluster::Message& out);
// Writes them back into `dir` (replaced), from blob `first_blob` on.
absl::Status unpackFolder(const cluster::Message& m, std::size_t first_blob, const fs::path& dir);

// A scratch folder under the temp directory, removed when it goes out of scope.
struct ScratchDir {
  explicit ScratchDir(int rank);
  ~ScratchDir();
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  fs::path path;
};

}  // namespace regolith::tuning
