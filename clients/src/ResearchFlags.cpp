// The flags the research commands share (train, fit, tune, eval, data summary).
#include "ResearchFlags.h"

#include <charconv>

#include "regolith/classifier/Novelty.h"

namespace regolith::clients {

void addWindowFlags(CLI::App* app, telemetry::WindowSpec& w, WindowSeconds& seconds) {
  auto* window = app->add_option("--window", w.window_samples,
                                 "network inputs per window [samples] (instead of --window-s)");
  auto* step = app->add_option("--step", w.step_samples,
                               "window start every N samples (instead of --step-s)");
  seconds.window_samples = window;
  seconds.step_samples = step;
  app->add_option("--window-s", seconds.window_s, "window length [s] at the dataset's rate")
      ->excludes(window)
      ->capture_default_str();
  app->add_option("--step-s", seconds.step_s, "window step [s] at the dataset's rate")
      ->excludes(step)
      ->capture_default_str();
  app->add_option("--subsample", w.stride, "take every F-th sample (window spans (window-1)*F+1)")
      ->capture_default_str();
}

void addSplitFlags(CLI::App* app, classifier::SplitOptions& o, std::string& split_by) {
  app->add_option("--split-by", split_by, "blocks or recording (hold out whole logs)")
      ->capture_default_str();
  app->add_option("--block-seconds", o.block_seconds, "split block length [s]")
      ->capture_default_str();
  app->add_option("--folds", o.folds, "K-fold cross-validation over units (0: one 70/30 split)")
      ->capture_default_str();
  app->add_option("--fold", o.fold, "the test fold, in [0, folds)")->capture_default_str();
  app->add_option("--split-seed", o.seed)->capture_default_str();
}

CLI::Range noveltyShares() {
  return CLI::Range(classifier::NoveltyModel::kLowestFalseAlarmSetting,
                    classifier::NoveltyModel::kHighestFalseAlarmSetting);
}

CLI::Option* addNoveltyFlag(CLI::App* cmd, double& false_alarm, const char* what) {
  return cmd->add_option("--novelty-false-alarm", false_alarm, what)->check(noveltyShares());
}

// The network's architecture and uncertainty flags (train).
void addModelFlags(CLI::App* cmd, classifier::ModelSpec& model, SpectrogramSeconds& spectrogram) {
  cmd->add_option("--front-end", model.front_end,
                  "what the conv blocks read: raw (samples), spectrogram (log STFT magnitudes "
                  "per channel), or raw+spectrogram (cnn: a second stack on the spectrogram)")
      ->check(oneOf(classifier::kFrontEnds))
      ->capture_default_str();
  cmd->add_option("--spectrogram-frame-s", spectrogram.frame_s,
                  "spectrogram frame [s] (Hann window; bins: frame / 2 + 1 per channel)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--spectrogram-hop-s", spectrogram.hop_s, "spectrogram frame step [s]")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--spectrogram-filters", model.spectrogram_filters,
                  "raw+spectrogram: the spectrogram stack's filters per block")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--spectrogram-kernels", model.spectrogram_kernels,
                  "raw+spectrogram: its kernels per block [frames]")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--filters", model.filters, "conv filters per block")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--kernels", model.kernels, "conv kernel per block")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--pool", model.pool, "max-pool size")->capture_default_str();
  cmd->add_option("--head", model.head, "cnn classifier input: gap or flatten")
      ->capture_default_str();
  cmd->add_option("--dropout-at", model.dropout_at,
                  "conv-block dropout: block (after each pool) or conv (the paper's)")
      ->capture_default_str();
  cmd->add_option("--dropout", model.dropout)->capture_default_str();
  cmd->add_option("--arch", model.architecture, "cnn, lstm, cnn-lstm, fcn, resnet, encoder")
      ->capture_default_str();
  cmd->add_option("--uq", model.uq_method, "none, mc-dropout, dropconnect, flipout, ensemble")
      ->capture_default_str();
  cmd->add_option("--lstm-units", model.lstm_units, "LSTM units per layer (lstm, cnn-lstm)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--members", model.ensemble_members, "ensemble members")->capture_default_str();
  cmd->add_option("--member-uq", model.member_uq,
                  "ensemble members' own method: none or mc-dropout (E x M passes)")
      ->capture_default_str();
  cmd->add_option("--member-front-ends", model.member_front_ends,
                  "ensembles: each member's front end, one per member (e.g. "
                  "raw,raw,raw+spectrogram); empty: every member reads --front-end")
      ->delimiter(',')
      ->check(oneOf(classifier::kFrontEnds));
  cmd->add_option("--prior-sigma", model.prior_sigma, "Flipout weight prior N(0, sigma^2)")
      ->capture_default_str();
  cmd->add_option("--inference-precision", model.inference_precision,
                  "the bundle's inference arithmetic: fp32, int16 (16-bit integer products "
                  "of the conv and LSTM layers; probabilities within a few 1e-3 of fp32's) or "
                  "bf16 (the direct conv products with BF16 operands, on AVX-512 BF16)")
      ->check(oneOf(classifier::kInferencePrecisions))
      ->capture_default_str();
}

void addWeightChoiceFlags(CLI::App* cmd, classifier::TrainOptions& training) {
  cmd->add_option("--best-epoch-window", training.best_epoch_window,
                  "the best epoch is the middle of the K (odd) consecutive epochs with the "
                  "lowest mean validation loss (1: the lowest loss itself)")
      ->check(CLI::PositiveNumber)
      ->check(CLI::Validator(
          [](std::string& value) {
            long long k = 0;
            const auto [end, error] = std::from_chars(value.data(), value.data() + value.size(), k);
            const bool odd = error == std::errc() && end == value.data() + value.size() && k % 2;
            return odd ? std::string() : std::string("an odd number of epochs, e.g. 5");
          },
          "ODD"))
      ->capture_default_str();
  cmd->add_option("--average-epochs", training.average_last_epochs,
                  "average each member's weights over its last N epochs (stochastic weight "
                  "averaging; BatchNorm statistics recomputed) instead of keeping the best "
                  "validation epoch's (0: off)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_flag("--precise-bn", training.precise_batch_norm,
                "recompute BatchNorm's statistics over the training windows for the weights "
                "kept (on with --average-epochs)");
}

void addAugmentFlags(CLI::App* cmd, classifier::TrainOptions& training) {
  cmd->add_option("--augment", training.augment,
                  "augmentation strength a: per-window channel gain 1 + a N(0,1), offset and "
                  "noise a/2 N(0,1) (0: off)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--augment-gain", training.augment_gain,
                  "the gain's spread alone (-1: --augment's; 0: no gain, offsets and noise only)")
      ->check(CLI::Range(-1.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--augment-noise", training.augment_noise,
                  "the per-sample noise's spread alone (-1: half --augment's; 0: no noise)")
      ->check(CLI::Range(-1.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--augment-offsets", training.augment_offsets,
                  "the per-window channel offsets' spread: uniform (half --augment's on every "
                  "channel) or measured (each channel's own: how far its level moves between "
                  "the training part's recordings of one class; on even at --augment 0)")
      ->check(oneOf(classifier::kAugmentOffsets))
      ->capture_default_str();
  cmd->add_option("--augment-offset-scale", training.augment_offset_scale,
                  "with --augment-offsets measured: each channel's offset spread times this")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  cmd->add_option("--member-offset-scales", training.member_offset_scales,
                  "with --augment-offsets measured and an ensemble: one scale per member in "
                  "place of --augment-offset-scale, e.g. 0,0,1 (members that read the "
                  "recordings' levels and one that may not)")
      ->delimiter(',')
      ->check(CLI::Range(0.0, 10.0));
}

}  // namespace regolith::clients
