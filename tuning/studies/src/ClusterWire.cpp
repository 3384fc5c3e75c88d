// Prepared windows and bundle folders as cluster messages (ClusterStudies.h, ClusterWire.h).
#include "ClusterWire.h"

#include <unistd.h>

#include <atomic>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/tuning/ClusterStudies.h"

namespace regolith::tuning {
using cluster::Message;

namespace {

template <typename T>
std::string bytesOf(const T* data, std::size_t count) {
  return std::string(reinterpret_cast<const char*>(data), count * sizeof(T));
}

template <typename Vec>
absl::Status copyBytes(const std::string& blob, Vec& out, std::size_t count, const char* what) {
  using T = typename Vec::value_type;
  if (blob.size() != count * sizeof(T)) {
    return absl::DataLossError(absl::StrFormat("prepared windows: %s holds %d bytes, not %d", what,
                                               blob.size(), count * sizeof(T)));
  }
  out.resize(count);
  if (count > 0) std::memcpy(out.data(), blob.data(), blob.size());
  return absl::OkStatus();
}

// The prepared parts, and the test windows of classes the split left out of the model.
constexpr const char* kPartNames[] = {"train", "validation", "test", "unseen_test"};
constexpr int kParts = 4;
constexpr int kBlobsPerPart = 4;  // windows, labels, units, recordings

template <typename Data>
auto* partOf(Data& d, int k) {
  return k == 0   ? &d.parts.train
         : k == 1 ? &d.parts.validation
         : k == 2 ? &d.parts.test
                  : &d.unseen_test;
}

}  // namespace

// A bundle folder's files as blobs (flat: a bundle has no subfolders), and back.
absl::Status packFolder(const fs::path& dir, Message& out) {
  auto names = nlohmann::json::array();
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (!entry.is_regular_file()) continue;
    std::ifstream in(entry.path(), std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    names.push_back(entry.path().filename().string());
    out.blobs.push_back(bytes.str());
  }
  if (ec) return absl::DataLossError(absl::StrCat(dir.string(), ": ", ec.message()));
  out.header["bundle_files"] = names;
  return absl::OkStatus();
}

absl::Status unpackFolder(const Message& m, std::size_t first_blob, const fs::path& dir) {
  const auto& names = m.header.at("bundle_files");
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(dir.string(), ": ", ec.message()));
  for (std::size_t i = 0; i < names.size(); ++i) {
    const auto name = names[i].get<std::string>();
    if (name.find('/') != std::string::npos || name == "..") {
      return absl::DataLossError(absl::StrCat("bundle file name '", name, "' is not a plain name"));
    }
    std::ofstream out(dir / name, std::ios::binary);
    const auto& blob = m.blobs.at(first_blob + i);
    out.write(blob.data(), static_cast<std::streamsize>(blob.size()));
    if (!out) return absl::DataLossError(absl::StrCat((dir / name).string(), ": write failed"));
  }
  return absl::OkStatus();
}

ScratchDir::ScratchDir(int rank) {
  static std::atomic<int> count{0};
  path = fs::temp_directory_path() /
         absl::StrFormat("regolith-rank%d-%d-%d", rank, ::getpid(), count.fetch_add(1));
  fs::create_directories(path);
}

ScratchDir::~ScratchDir() {
  std::error_code ec;
  fs::remove_all(path, ec);
}

Message trainingDataMessage(const classifier::TrainingData& d) {
  Message m;
  const auto& idle = d.spec.idle;
  m.header = {{"class_names", d.dataset.class_names},
              {"split_classes", d.split_classes},
              {"channels", d.channels},
              {"rate_hz", d.spec.rate_hz},
              {"idle",
               {{"speed_channels", idle.speed_channels},
                {"threshold", idle.threshold},
                {"min_seconds", idle.min_seconds}}},
              {"mean", d.parts.normalizer.mean()},
              {"stddev", d.parts.normalizer.stddev()},
              {"dropped_mixed", d.parts.dropped_mixed},
              {"recordings", d.dataset.recordings.size()}};
  auto parts = nlohmann::json::array();
  for (int k = 0; k < kParts; ++k) {
    const auto* b = partOf(d, k);
    parts.push_back({{"name", kPartNames[k]},
                     {"count", b->count},
                     {"channels", b->channels},
                     {"window", b->window}});
    m.blobs.push_back(bytesOf(b->data.data(), b->data.size()));
    m.blobs.push_back(bytesOf(b->labels.data(), b->labels.size()));
    m.blobs.push_back(bytesOf(b->units.data(), b->units.size()));
    m.blobs.push_back(bytesOf(b->recordings.data(), b->recordings.size()));
  }
  m.header["parts"] = parts;
  return m;
}

absl::StatusOr<classifier::TrainingData> trainingDataFromMessage(const Message& m) {
  classifier::TrainingData d;
  try {
    const auto& h = m.header;
    d.dataset.class_names = h.at("class_names").get<std::vector<std::string>>();
    d.spec.classes = d.dataset.class_names;
    d.split_classes = h.at("split_classes").get<std::vector<std::string>>();
    d.channels = h.at("channels").get<std::vector<std::string>>();
    d.spec.rate_hz = h.at("rate_hz").get<double>();
    d.spec.idle.speed_channels = h.at("idle").at("speed_channels").get<std::vector<std::string>>();
    d.spec.idle.threshold = h.at("idle").at("threshold").get<double>();
    d.spec.idle.min_seconds = h.at("idle").at("min_seconds").get<double>();
    d.parts.normalizer = classifier::Normalizer(h.at("mean").get<std::vector<float>>(),
                                                h.at("stddev").get<std::vector<float>>());
    d.parts.dropped_mixed = h.at("dropped_mixed").get<std::size_t>();
    const auto& parts = h.at("parts");
    if (parts.size() != kParts || m.blobs.size() != kBlobsPerPart * kParts) {
      return absl::DataLossError(absl::StrFormat("prepared windows: need %d parts and %d blobs",
                                                 kParts, kBlobsPerPart * kParts));
    }
    for (int k = 0; k < kParts; ++k) {
      auto* b = partOf(d, k);
      b->count = parts[k].at("count").get<int>();
      b->channels = parts[k].at("channels").get<int>();
      b->window = parts[k].at("window").get<int>();
      const auto n = static_cast<std::size_t>(b->count);
      const auto* blob = &m.blobs[static_cast<std::size_t>(kBlobsPerPart * k)];
      if (auto s = copyBytes(blob[0], b->data, n * b->channels * b->window, kPartNames[k]); !s.ok())
        return s;
      if (auto s = copyBytes(blob[1], b->labels, n, kPartNames[k]); !s.ok()) return s;
      // Units: one per window, or none (a batch whose units are unknown).
      if (auto s = copyBytes(blob[2], b->units, blob[2].empty() ? 0 : n, kPartNames[k]); !s.ok())
        return s;
      if (auto s = copyBytes(blob[3], b->recordings, blob[3].empty() ? 0 : n, kPartNames[k]);
          !s.ok())
        return s;
    }
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat("prepared windows: ", e.what()));
  }
  return d;
}

}  // namespace regolith::tuning
