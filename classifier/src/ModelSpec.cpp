#include "regolith/classifier/ModelSpec.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <iterator>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace regolith::classifier {
namespace {

template <std::size_t N>
bool oneOf(const std::string& value, const char* const (&options)[N]) {
  return std::find(std::begin(options), std::end(options), value) != std::end(options);
}

bool usesConvBlocks(const std::string& a) { return a == "cnn" || a == "cnn-lstm"; }
bool usesLstm(const std::string& a) { return a == "lstm" || a == "cnn-lstm"; }

absl::Status positiveList(const std::vector<int>& v, const char* field) {
  if (v.empty() || v.size() > 3) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": 1 to 3 layers, got ", v.size()));
  }
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (v[i] <= 0) {
      return absl::InvalidArgumentError(absl::StrCat(field, "[", i, "] must be > 0"));
    }
  }
  return absl::OkStatus();
}

// The front end (kFrontEnds) and, for a spectrogram, its frames and second stack.
absl::Status validateFrontEnd(const ModelSpec& spec, int window) {
  if (!oneOf(spec.front_end, kFrontEnds)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "front_end '", spec.front_end, "' is not one of ", absl::StrJoin(kFrontEnds, ", ")));
  }
  if (spec.front_end != "raw") {
    if (!usesConvBlocks(spec.architecture)) {
      return absl::InvalidArgumentError(absl::StrCat("front_end ", spec.front_end,
                                                     ": only cnn and cnn-lstm have one, not ",
                                                     spec.architecture));
    }
    if (spec.spectrogram_frame < 4 || spec.spectrogram_hop < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("spectrogram_frame (", spec.spectrogram_frame, ") must be >= 4 samples and ",
                       "spectrogram_hop (", spec.spectrogram_hop, ") >= 1"));
    }
    if (spec.front_end == "raw+spectrogram") {
      if (spec.architecture != "cnn" || spec.head != "gap") {
        return absl::InvalidArgumentError(
            "front_end raw+spectrogram: only cnn with the gap head reads both stacks");
      }
      if (auto s = positiveList(spec.spectrogram_filters, "spectrogram_filters"); !s.ok()) return s;
      if (auto s = positiveList(spec.spectrogram_kernels, "spectrogram_kernels"); !s.ok()) return s;
      if (spec.spectrogram_filters.size() != spec.spectrogram_kernels.size()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "spectrogram_kernels: one per spectrogram conv block (",
            spec.spectrogram_filters.size(), "), got ", spec.spectrogram_kernels.size()));
      }
    }
    if (window < spec.spectrogram_frame) {
      return absl::InvalidArgumentError(absl::StrCat("spectrogram_frame (", spec.spectrogram_frame,
                                                     " samples) is longer than the window (",
                                                     window, " samples)"));
    }
  }
  return absl::OkStatus();
}

// Length after a max-pool that is skipped once the sequence is shorter than the pool.
int pooled(int length, int pool) { return length >= pool ? length / pool : length; }

}  // namespace

SpectrogramShape spectrogramShape(const ModelSpec& spec, int window) {
  SpectrogramShape shape;
  shape.bins = spec.spectrogram_frame / 2 + 1;
  if (spec.spectrogram_hop > 0 && window >= spec.spectrogram_frame) {
    shape.frames = (window - spec.spectrogram_frame) / spec.spectrogram_hop + 1;
  }
  return shape;
}

ModelSpec memberSpec(const ModelSpec& spec, int member) {
  if (spec.uq_method != "ensemble") return spec;
  ModelSpec out = spec;
  out.uq_method = spec.member_uq;
  out.member_front_ends.clear();
  if (member >= 0 && member < static_cast<int>(spec.member_front_ends.size()))
    out.front_end = spec.member_front_ends[static_cast<std::size_t>(member)];
  return out;
}

bool readsSpectrogram(const ModelSpec& spec) {
  const auto& m = spec.member_front_ends;
  return spec.front_end != "raw" ||
         (spec.uq_method == "ensemble" &&
          std::any_of(m.begin(), m.end(), [](const std::string& f) { return f != "raw"; }));
}

bool isStochastic(const ModelSpec& spec) { return spec.uq_method != "none"; }

int passesPerPrediction(const ModelSpec& spec) {
  if (spec.uq_method == "ensemble") {
    return spec.ensemble_members * (spec.member_uq == "mc-dropout" ? spec.mc_samples : 1);
  }
  return isStochastic(spec) ? spec.mc_samples : 1;
}

absl::Status validateModelSpec(const ModelSpec& spec, int channels, int window, int classes) {
  if (!oneOf(spec.architecture, kArchitectures)) {
    return absl::InvalidArgumentError(absl::StrCat("architecture '", spec.architecture,
                                                   "' is not one of ",
                                                   absl::StrJoin(kArchitectures, ", ")));
  }
  if (!oneOf(spec.inference_precision, kInferencePrecisions)) {
    return absl::InvalidArgumentError(absl::StrCat("inference precision '",
                                                   spec.inference_precision, "' is not one of ",
                                                   absl::StrJoin(kInferencePrecisions, ", ")));
  }
  if (!oneOf(spec.uq_method, kUqMethods)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "uq method '", spec.uq_method, "' is not one of ", absl::StrJoin(kUqMethods, ", ")));
  }
  if (usesConvBlocks(spec.architecture)) {
    if (auto s = positiveList(spec.filters, "filters"); !s.ok()) return s;
    if (auto s = positiveList(spec.kernels, "kernels"); !s.ok()) return s;
    if (spec.filters.size() != spec.kernels.size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "kernels: one per conv block (", spec.filters.size(), "), got ", spec.kernels.size()));
    }
    if (spec.pool < 1) return absl::InvalidArgumentError("pool must be >= 1");
    if (!oneOf(spec.dropout_at, kDropoutPlacements)) {
      return absl::InvalidArgumentError(absl::StrCat("dropout_at '", spec.dropout_at,
                                                     "' is not one of ",
                                                     absl::StrJoin(kDropoutPlacements, ", ")));
    }
  }
  if (auto s = validateFrontEnd(spec, window); !s.ok()) return s;
  if (spec.uq_method == "ensemble" && !spec.member_front_ends.empty()) {
    if (static_cast<int>(spec.member_front_ends.size()) != spec.ensemble_members) {
      return absl::InvalidArgumentError(absl::StrCat("member_front_ends: one per ensemble member (",
                                                     spec.ensemble_members, "), got ",
                                                     spec.member_front_ends.size()));
    }
    for (int e = 0; e < spec.ensemble_members; ++e) {
      if (auto s = validateFrontEnd(memberSpec(spec, e), window); !s.ok())
        return absl::InvalidArgumentError(
            absl::StrCat("member_front_ends[", e, "]: ", s.message()));
    }
  }
  if (spec.architecture == "cnn" && !oneOf(spec.head, kHeads)) {
    return absl::InvalidArgumentError(
        absl::StrCat("head '", spec.head, "' is not one of ", absl::StrJoin(kHeads, ", ")));
  }
  if (usesLstm(spec.architecture)) {
    if (auto s = positiveList(spec.lstm_units, "lstm_units"); !s.ok()) return s;
  }
  if (spec.architecture == "encoder" && window < 4) {
    return absl::InvalidArgumentError("encoder: window must be >= 4 samples (two max-pools of 2)");
  }
  if (!(spec.dropout >= 0 && spec.dropout < 1)) {
    return absl::InvalidArgumentError("dropout must be in [0, 1)");
  }
  if (spec.mc_samples < 1) return absl::InvalidArgumentError("mc_samples must be >= 1");
  if (spec.uq_method == "ensemble" && (spec.ensemble_members < 2 || spec.ensemble_members > 64)) {
    return absl::InvalidArgumentError("ensemble_members must be in [2, 64]");
  }
  if (spec.member_uq != "none" && spec.member_uq != "mc-dropout") {
    return absl::InvalidArgumentError(
        absl::StrCat("member_uq '", spec.member_uq, "' is not none or mc-dropout"));
  }
  if (!(spec.prior_sigma > 0)) return absl::InvalidArgumentError("prior_sigma must be > 0");
  if (!(spec.temperature > 0)) return absl::InvalidArgumentError("temperature must be > 0");
  if (channels <= 0 || window <= 0 || classes < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("input shape: channels (", channels, ") and window (", window,
                     ") must be > 0 and classes (", classes, ") >= 2"));
  }
  return absl::OkStatus();
}

double multiplyAddsPerPass(const ModelSpec& spec, int channels, int window, int classes) {
  if (!spec.member_front_ends.empty() && spec.uq_method == "ensemble") {
    double sum = 0;
    for (int e = 0; e < static_cast<int>(spec.member_front_ends.size()); ++e)
      sum += multiplyAddsPerPass(memberSpec(spec, e), channels, window, classes);
    return sum / static_cast<double>(spec.member_front_ends.size());
  }
  const auto conv = [](double out, double in, double k, double length) {
    return out * in * k * length;
  };
  const auto lstm = [](double in, double units, double steps) {
    return 4.0 * units * (in + units) * steps;
  };
  double macs = 0;
  int length = window, width = channels;
  const std::string& a = spec.architecture;
  int spectrogram_features = 0;  // raw+spectrogram: the second stack's, read by the head
  if (usesConvBlocks(a) && spec.front_end != "raw") {
    const SpectrogramShape s = spectrogramShape(spec, window);
    macs += 2.0 * s.bins * spec.spectrogram_frame * s.frames * channels;  // DFT of every frame
    if (spec.front_end == "spectrogram") {
      width = channels * s.bins;
      length = s.frames;
    } else {
      int w = channels * s.bins;
      for (std::size_t b = 0; b < spec.spectrogram_filters.size(); ++b) {
        macs += conv(spec.spectrogram_filters[b], w, spec.spectrogram_kernels[b], s.frames);
        w = spec.spectrogram_filters[b];
      }
      spectrogram_features = w;
    }
  }
  if (usesConvBlocks(a)) {
    for (std::size_t b = 0; b < spec.filters.size(); ++b) {
      macs += conv(spec.filters[b], width, spec.kernels[b], length);
      width = spec.filters[b];
      length = pooled(length, spec.pool);
    }
  }
  if (usesLstm(a)) {
    for (int units : spec.lstm_units) {
      macs += lstm(width, units, length);
      width = units;
    }
    return macs + static_cast<double>(width) * classes;
  }
  if (a == "cnn") {
    return macs +
           (static_cast<double>(width) * (spec.head == "gap" ? 1 : length) + spectrogram_features) *
               classes;
  }
  if (a == "fcn") {
    macs += conv(128, width, 8, length) + conv(256, 128, 5, length) + conv(128, 256, 3, length);
    return macs + 128.0 * classes;
  }
  if (a == "resnet") {
    for (int out : {64, 128, 128}) {
      macs += conv(out, width, 8, length) + conv(out, out, 5, length) + conv(out, out, 3, length);
      if (out != width) macs += conv(out, width, 1, length);
      width = out;
    }
    return macs + 128.0 * classes;
  }
  // encoder
  macs += conv(128, width, 5, length);
  length /= 2;
  macs += conv(256, 128, 11, length);
  length /= 2;
  macs += conv(512, 256, 21, length) + conv(256, 256, 1, length);
  return macs + 256.0 * length * classes;
}

void writeModelSpec(YAML::Emitter& y, const ModelSpec& spec) {
  y << YAML::BeginMap;
  y << YAML::Key << "architecture" << YAML::Value << spec.architecture;
  y << YAML::Key << "uq_method" << YAML::Value << spec.uq_method;
  y << YAML::Key << "filters" << YAML::Value << YAML::Flow << spec.filters;
  y << YAML::Key << "kernels" << YAML::Value << YAML::Flow << spec.kernels;
  y << YAML::Key << "pool" << YAML::Value << spec.pool;
  y << YAML::Key << "head" << YAML::Value << spec.head;
  y << YAML::Key << "dropout_at" << YAML::Value << spec.dropout_at;
  y << YAML::Key << "front_end" << YAML::Value << spec.front_end;
  const bool mixed = spec.uq_method == "ensemble" && !spec.member_front_ends.empty();
  if (mixed) {
    y << YAML::Key << "member_front_ends" << YAML::Value << YAML::Flow << spec.member_front_ends;
  }
  if (readsSpectrogram(spec)) {  // a raw network has no frames to describe
    y << YAML::Key << "spectrogram_frame" << YAML::Value << spec.spectrogram_frame;
    y << YAML::Key << "spectrogram_hop" << YAML::Value << spec.spectrogram_hop;
  }
  const auto& members = spec.member_front_ends;
  if (spec.front_end == "raw+spectrogram" ||
      (mixed && std::find(members.begin(), members.end(), "raw+spectrogram") != members.end())) {
    y << YAML::Key << "spectrogram_filters" << YAML::Value << YAML::Flow
      << spec.spectrogram_filters;
    y << YAML::Key << "spectrogram_kernels" << YAML::Value << YAML::Flow
      << spec.spectrogram_kernels;
  }
  y << YAML::Key << "lstm_units" << YAML::Value << YAML::Flow << spec.lstm_units;
  y << YAML::Key << "dropout" << YAML::Value << spec.dropout;
  y << YAML::Key << "mc_samples" << YAML::Value << spec.mc_samples;
  y << YAML::Key << "ensemble_members" << YAML::Value << spec.ensemble_members;
  y << YAML::Key << "member_uq" << YAML::Value << spec.member_uq;
  y << YAML::Key << "prior_sigma" << YAML::Value << spec.prior_sigma;
  y << YAML::Key << "temperature" << YAML::Value << spec.temperature;
  y << YAML::Key << "inference_precision" << YAML::Value << spec.inference_precision;
  y << YAML::EndMap;
}

absl::StatusOr<ModelSpec> readModelSpec(const YAML::Node& node, const std::string& file) {
  if (!node || !node.IsMap()) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": 'model' must be a map"));
  }
  ModelSpec spec;
  spec.head = "flatten";  // what bundles written before the key had
  spec.dropout_at = "conv";
  spec.ensemble_members = 5;  // the defaults before the ensemble became the default
  spec.member_uq = "none";
  spec.member_front_ends.clear();
  absl::Status status;
  const auto read = [&](auto& dst, const char* key, bool required) {
    if (!status.ok()) return;
    if (!node[key]) {
      if (required)
        status = absl::InvalidArgumentError(absl::StrCat(file, ": missing key 'model.", key, "'"));
      return;
    }
    try {
      dst = node[key].as<std::decay_t<decltype(dst)>>();
    } catch (const YAML::Exception& e) {
      status =
          absl::InvalidArgumentError(absl::StrCat(file, ": key 'model.", key, "': ", e.what()));
    }
  };
  read(spec.architecture, "architecture", true);
  read(spec.uq_method, "uq_method", true);
  read(spec.filters, "filters", false);
  read(spec.kernels, "kernels", false);
  read(spec.pool, "pool", false);
  read(spec.head, "head", false);
  read(spec.dropout_at, "dropout_at", false);
  read(spec.front_end, "front_end", false);
  read(spec.spectrogram_frame, "spectrogram_frame", false);
  read(spec.spectrogram_hop, "spectrogram_hop", false);
  read(spec.spectrogram_filters, "spectrogram_filters", false);
  read(spec.spectrogram_kernels, "spectrogram_kernels", false);
  read(spec.lstm_units, "lstm_units", false);
  read(spec.dropout, "dropout", false);
  read(spec.mc_samples, "mc_samples", false);
  read(spec.ensemble_members, "ensemble_members", false);
  read(spec.member_uq, "member_uq", false);
  read(spec.member_front_ends, "member_front_ends", false);
  read(spec.prior_sigma, "prior_sigma", false);
  read(spec.temperature, "temperature", false);
  read(spec.inference_precision, "inference_precision", false);
  if (!status.ok()) return status;
  if (!oneOf(spec.inference_precision, kInferencePrecisions)) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": key 'model.inference_precision': '",
                                                   spec.inference_precision, "' is not one of ",
                                                   absl::StrJoin(kInferencePrecisions, ", ")));
  }
  return spec;
}

}  // namespace regolith::classifier
