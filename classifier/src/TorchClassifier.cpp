// The only translation unit of the classifier that includes LibTorch (~35 s to compile).
#include <torch/torch.h>

#include <chrono>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {
namespace {

// Paper: MC dropout after the conv of the first two blocks only, before BatchNorm.
constexpr int kMcDropoutBlocks = 2;
// Windows per forward chunk at inference, so M x N copies stay small in memory.
constexpr int kInferenceChunk = 256;

struct CnnNetImpl : torch::nn::Module {
  CnnNetImpl(const ModelSpec& spec, int channels, int window, int classes)
      : mc_dropout(spec.uq_method == "mc-dropout"), dropout(spec.dropout), pool(spec.pool) {
    int in = channels;
    for (std::size_t b = 0; b < spec.filters.size(); ++b) {
      convs.push_back(register_module(
          absl::StrCat("conv", b),
          torch::nn::Conv1d(torch::nn::Conv1dOptions(in, spec.filters[b], spec.kernels[b])
                                .padding(spec.kernels[b] / 2))));
      norms.push_back(
          register_module(absl::StrCat("bn", b), torch::nn::BatchNorm1d(spec.filters[b])));
      in = spec.filters[b];
    }
    torch::NoGradGuard no_grad;
    eval();
    const auto features = features_of(torch::zeros({1, channels, window}), false).size(1);
    train();
    head = register_module("head", torch::nn::Linear(features, classes));
  }

  torch::Tensor features_of(torch::Tensor x, bool stochastic) {
    for (std::size_t b = 0; b < convs.size(); ++b) {
      x = convs[b]->forward(x);
      if (static_cast<int>(b) < kMcDropoutBlocks) {
        // Dropout regularises training in every mode; only MC dropout keeps it at inference.
        x = torch::dropout(x, dropout, is_training() || (mc_dropout && stochastic));
      }
      x = torch::relu(norms[b]->forward(x));
      if (x.size(2) >= pool) x = torch::max_pool1d(x, pool);
    }
    return x.flatten(1);
  }

  torch::Tensor forward(torch::Tensor x, bool stochastic) {
    return head->forward(features_of(x, stochastic));
  }

  bool mc_dropout;
  double dropout;
  int pool;
  std::vector<torch::nn::Conv1d> convs;
  std::vector<torch::nn::BatchNorm1d> norms;
  torch::nn::Linear head{nullptr};
};
TORCH_MODULE(CnnNet);

absl::Status validateSpec(const ModelSpec& spec, int channels, int window, int classes) {
  if (spec.architecture != "cnn") {
    return absl::InvalidArgumentError(
        absl::StrCat("architecture '", spec.architecture, "' is not supported (cnn)"));
  }
  if (spec.uq_method != "none" && spec.uq_method != "mc-dropout") {
    return absl::InvalidArgumentError(
        absl::StrCat("uq method '", spec.uq_method, "' is not supported (none, mc-dropout)"));
  }
  if (spec.filters.empty() || spec.filters.size() > 3 ||
      spec.filters.size() != spec.kernels.size()) {
    return absl::InvalidArgumentError("filters and kernels: 1 to 3 blocks, one kernel per block");
  }
  for (std::size_t b = 0; b < spec.filters.size(); ++b) {
    if (spec.filters[b] <= 0 || spec.kernels[b] <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("block ", b, ": filters and kernel must be > 0"));
    }
  }
  if (spec.pool < 1) return absl::InvalidArgumentError("pool must be >= 1");
  if (spec.dropout < 0 || spec.dropout >= 1)
    return absl::InvalidArgumentError("dropout must be in [0, 1)");
  if (spec.mc_samples < 1) return absl::InvalidArgumentError("mc_samples must be >= 1");
  if (channels <= 0 || window <= 0 || classes < 2) {
    return absl::InvalidArgumentError("channels and window must be > 0, classes >= 2");
  }
  return absl::OkStatus();
}

torch::Tensor asTensor(const float* data, int count, int channels, int window) {
  // from_blob does not own or copy; the caller keeps `data` alive during use.
  return torch::from_blob(const_cast<float*>(data), {count, channels, window}, torch::kFloat32);
}

}  // namespace

struct TerrainClassifier::Impl {
  ModelSpec spec;
  int channels, window, classes;
  mutable CnnNet net{nullptr};
  // Inference flips train/eval state of the module: one prediction at a time per network.
  mutable std::mutex mutex;
};

TerrainClassifier::TerrainClassifier(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TerrainClassifier::TerrainClassifier(TerrainClassifier&&) noexcept = default;
TerrainClassifier& TerrainClassifier::operator=(TerrainClassifier&&) noexcept = default;
TerrainClassifier::~TerrainClassifier() = default;

absl::StatusOr<TerrainClassifier> TerrainClassifier::create(const ModelSpec& spec, int channels,
                                                            int window_samples, int classes,
                                                            std::uint64_t seed) {
  if (auto s = validateSpec(spec, channels, window_samples, classes); !s.ok()) return s;
  auto impl = std::make_unique<Impl>();
  impl->spec = spec;
  impl->channels = channels;
  impl->window = window_samples;
  impl->classes = classes;
  try {
    torch::manual_seed(seed);
    impl->net = CnnNet(spec, channels, window_samples, classes);
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot build network: ", e.what_without_backtrace()));
  }
  return TerrainClassifier(std::move(impl));
}

absl::StatusOr<TerrainClassifier> TerrainClassifier::load(const std::string& weights_path,
                                                          const ModelSpec& spec, int channels,
                                                          int window_samples, int classes) {
  auto created = create(spec, channels, window_samples, classes, 0);
  if (!created.ok()) return created.status();
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(weights_path);
    created->impl_->net->load(archive);
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        weights_path, ": weights do not match the bundle's model: ", e.what_without_backtrace()));
  }
  created->impl_->net->eval();
  return created;
}

absl::Status TerrainClassifier::save(const std::string& weights_path) const {
  std::lock_guard lock(impl_->mutex);
  try {
    torch::serialize::OutputArchive archive;
    impl_->net->save(archive);
    archive.save_to(weights_path);
  } catch (const c10::Error& e) {
    return absl::DataLossError(absl::StrCat(weights_path, ": ", e.what_without_backtrace()));
  }
  return absl::OkStatus();
}

absl::StatusOr<TrainReport> TerrainClassifier::train(const WindowBatch& train,
                                                     const WindowBatch& validation,
                                                     const TrainOptions& options,
                                                     const EpochCallback& on_epoch) {
  auto& d = *impl_;
  for (const WindowBatch* b : {&train, &validation}) {
    if (b->count > 0 && (b->channels != d.channels || b->window != d.window)) {
      return absl::InvalidArgumentError(absl::StrCat("batch shape [", b->channels, ", ", b->window,
                                                     "] does not match the network's [", d.channels,
                                                     ", ", d.window, "]"));
    }
  }
  if (train.count == 0) return absl::InvalidArgumentError("no training windows");
  if (options.epochs < 1 || options.batch_size < 1 || options.learning_rate <= 0) {
    return absl::InvalidArgumentError("epochs and batch_size must be >= 1, learning_rate > 0");
  }
  std::lock_guard lock(d.mutex);
  if (options.threads > 0) torch::set_num_threads(options.threads);
  torch::manual_seed(options.seed);
  const auto start = std::chrono::steady_clock::now();
  try {
    const auto x = asTensor(train.data.data(), train.count, d.channels, d.window);
    const auto y = torch::tensor(train.labels, torch::kInt64);
    torch::Tensor weights;
    if (options.class_weighting) {
      const auto counts = torch::bincount(y, {}, d.classes).to(torch::kFloat32).clamp_min(1.0);
      weights = counts.sum() / (counts * d.classes);
    }
    const bool has_val = validation.count > 0;
    const auto xv =
        has_val ? asTensor(validation.data.data(), validation.count, d.channels, d.window) : x;
    const auto yv = has_val ? torch::tensor(validation.labels, torch::kInt64) : y;

    torch::optim::Adam optimizer(d.net->parameters(),
                                 torch::optim::AdamOptions(options.learning_rate));
    TrainReport report;
    double best_loss = INFINITY;
    int since_best = 0;
    std::vector<torch::Tensor> best_state;
    const auto state = [&] {
      std::vector<torch::Tensor> s;
      for (const auto& p : d.net->parameters()) s.push_back(p.detach().clone());
      for (const auto& b : d.net->buffers()) s.push_back(b.detach().clone());
      return s;
    };
    for (int epoch = 1; epoch <= options.epochs; ++epoch) {
      d.net->train();
      const auto order = torch::randperm(train.count, torch::kInt64);
      double loss_sum = 0;
      int batches = 0;
      for (int64_t b = 0; b < train.count; b += options.batch_size) {
        const auto idx = order.slice(0, b, std::min<int64_t>(b + options.batch_size, train.count));
        if (idx.size(0) < 2) continue;  // BatchNorm needs more than one sample
        optimizer.zero_grad();
        const auto logits = d.net->forward(x.index_select(0, idx), false);
        const auto loss = torch::nn::functional::cross_entropy(
            logits, y.index_select(0, idx),
            torch::nn::functional::CrossEntropyFuncOptions().weight(weights));
        loss.backward();
        optimizer.step();
        loss_sum += loss.item<double>();
        ++batches;
      }
      EpochReport er;
      er.epoch = epoch;
      er.train_loss = batches ? loss_sum / batches : 0;
      {
        torch::NoGradGuard no_grad;
        d.net->eval();
        const auto logits = d.net->forward(xv, false);
        er.validation_loss = torch::nn::functional::cross_entropy(logits, yv).item<double>();
        er.validation_accuracy = logits.argmax(1).eq(yv).to(torch::kFloat32).mean().item<double>();
      }
      report.epochs.push_back(er);
      if (on_epoch) on_epoch(er, options.epochs);
      if (er.validation_loss < best_loss) {
        best_loss = er.validation_loss;
        report.best_epoch = epoch;
        best_state = state();
        since_best = 0;
      } else if (++since_best >= options.patience) {
        break;
      }
    }
    // Restore the best epoch's weights and BatchNorm statistics.
    torch::NoGradGuard no_grad;
    std::size_t i = 0;
    for (auto& p : d.net->parameters()) p.copy_(best_state[i++]);
    for (auto& b : d.net->buffers()) b.copy_(best_state[i++]);
    d.net->eval();
    report.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return report;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("training failed: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<Prediction> TerrainClassifier::predict(const float* windows, int count,
                                                      int mc_samples) const {
  auto& d = *impl_;
  if (count < 0) return absl::InvalidArgumentError("negative window count");
  const int passes = stochastic() ? std::max(1, mc_samples) : 1;
  std::vector<float> probs(static_cast<std::size_t>(passes) * count * d.classes);
  std::lock_guard lock(d.mutex);
  try {
    torch::NoGradGuard no_grad;
    d.net->eval();
    for (int begin = 0; begin < count; begin += kInferenceChunk) {
      const int n = std::min(kInferenceChunk, count - begin);
      const auto x = asTensor(windows + static_cast<std::size_t>(begin) * d.channels * d.window, n,
                              d.channels, d.window);
      // All M passes in one batch: [M * n, C, W]; each copy draws its own dropout mask.
      const auto p = torch::softmax(d.net->forward(x.repeat({passes, 1, 1}), true), 1)
                         .reshape({passes, n, d.classes})
                         .contiguous();
      const float* src = p.data_ptr<float>();
      for (int m = 0; m < passes; ++m) {
        std::copy(src + static_cast<std::size_t>(m) * n * d.classes,
                  src + static_cast<std::size_t>(m + 1) * n * d.classes,
                  probs.data() + (static_cast<std::size_t>(m) * count + begin) * d.classes);
      }
    }
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("inference failed: ", e.what_without_backtrace()));
  }
  return summarisePasses(probs.data(), passes, count, d.classes);
}

absl::StatusOr<Prediction> TerrainClassifier::predict(const WindowBatch& batch) const {
  if (batch.channels != impl_->channels || batch.window != impl_->window) {
    return absl::InvalidArgumentError(absl::StrCat("batch shape [", batch.channels, ", ",
                                                   batch.window, "] does not match the network's [",
                                                   impl_->channels, ", ", impl_->window, "]"));
  }
  return predict(batch.data.data(), batch.count, impl_->spec.mc_samples);
}

const ModelSpec& TerrainClassifier::spec() const { return impl_->spec; }
int TerrainClassifier::channels() const { return impl_->channels; }
int TerrainClassifier::windowSamples() const { return impl_->window; }
int TerrainClassifier::classes() const { return impl_->classes; }
bool TerrainClassifier::stochastic() const { return impl_->spec.uq_method == "mc-dropout"; }

}  // namespace regolith::classifier
