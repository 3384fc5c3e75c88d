#include "regolith/tuning/Fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>

#include "FinalFit.h"
#include "FitChoices.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/tuning/Study.h"
#include "regolith/tuning/TrainingStudy.h"

namespace regolith::tuning {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

std::string minutes(double seconds) {
  const auto s = static_cast<long>(std::lround(std::max(0.0, seconds)));
  return absl::StrFormat("%dm%02ds", s / 60, s % 60);
}

absl::StatusOr<Candidate> trainAndValidate(const classifier::ModelSpec& spec,
                                           const classifier::TrainOptions& training,
                                           const classifier::TrainingData& l, bool with_threshold) {
  Candidate c;
  c.spec = spec, c.training = training;
  auto model = classifier::TerrainClassifier::create(
      spec, static_cast<int>(l.channels.size()), l.parts.train.window,
      static_cast<int>(l.dataset.class_names.size()), training.seed);
  if (!model.ok()) return model.status();
  auto report = model->train(l.parts.train, l.parts.validation, training);
  if (!report.ok()) return report.status();
  for (const auto& e : report->epochs) {
    c.validation_loss = std::min(c.validation_loss, e.validation_loss);
  }
  c.best_epoch = std::max(1, report->best_epoch);
  c.member_best_epochs = report->member_best_epochs;
  c.temperature = report->temperature;
  c.temperature_at_lower_bound = report->temperature_at_lower_bound;
  c.seconds = report->seconds;
  if (with_threshold) {
    auto seen = classifier::windowsSeen(*model, l.parts.validation);
    if (!seen.ok()) return seen.status();
    c.validation_seen = std::move(*seen);
  }
  return c;
}

nlohmann::json candidateJson(const Candidate& c) {
  nlohmann::json j = {{"validation_loss", c.validation_loss},
                      {"best_epoch", c.best_epoch},
                      {"member_best_epochs", c.member_best_epochs},
                      {"temperature", c.temperature},
                      {"temperature_at_lower_bound", c.temperature_at_lower_bound},
                      {"filters", c.spec.filters},
                      {"kernels", c.spec.kernels},
                      {"pool", c.spec.pool},
                      {"head", c.spec.head},
                      {"dropout_at", c.spec.dropout_at},
                      {"front_end", c.spec.front_end},
                      {"dropout", c.spec.dropout},
                      {"learning_rate", c.training.learning_rate},
                      {"batch_size", c.training.batch_size},
                      {"epochs", c.training.epochs},
                      {"augment_offsets", c.training.augment_offsets}};
  if (c.training.augment_offsets == "measured")
    j["augment_offset_scale"] = c.training.augment_offset_scale;
  if (!c.spec.member_front_ends.empty()) j["member_front_ends"] = c.spec.member_front_ends;
  if (!c.validation_seen.entropy.empty()) {
    // Rounded: runs.jsonl keeps these for the run that may win, not for reading.
    std::vector<double> rounded;
    for (double h : c.validation_seen.entropy) rounded.push_back(std::round(h * 1e6) / 1e6);
    j["validation_entropy_nats"] = rounded;
    j["validation_predicted"] = c.validation_seen.predicted;
  }
  return j;
}

// Step 2: BOHB over fitSpace() until `search_s` has passed. `better` is set when the incumbent
// beat the defaults' validation loss (and its run kept what the final fit needs).
struct Search {
  nlohmann::json study = {{"runs", 0}, {"seconds", 0.0}, {"stopped_at_deadline", false}};
  std::optional<Candidate> better;
  double smallest_budget_s = 0;  // the least budget in which this job's search runs
};

// `parts`: the final fit's training windows over the training part's, for a run's retraining
// time.
absl::StatusOr<Search> searchPastDefaults(const FitJob& c, const classifier::TrainingData& l,
                                          const Candidate& defaults, double search_s,
                                          Clock::time_point budget_end, double parts,
                                          std::ostream& progress) {
  auto space = fitSpace(c);
  if (!space.ok()) return space.status();
  StudyOptions so;
  so.method = Method::kBohb;
  so.max_budget = c.train.training.epochs;
  so.min_budget = std::max(1.0, so.max_budget / 9.0);
  so.eta = 3;
  so.iterations = 1000;  // the deadline ends it
  so.workers = c.workers;
  so.seed = c.train.training.seed;
  so.out_dir = (fs::path(c.train.out_dir) / "study").string();
  so.deadline = Clock::now() + std::chrono::milliseconds(static_cast<long>(search_s * 1000));
  progress << absl::StrFormat("  BOHB for %s (budgets %.3g..%.3g epochs)\n", minutes(search_s),
                              so.min_budget, so.max_budget);
  const Objective objective = [&](const Config& cfg,
                                  const RunContext& ctx) -> absl::StatusOr<RunOutcome> {
    classifier::ModelSpec spec = c.train.model;
    classifier::TrainOptions training = c.train.training;
    configureRun(cfg, ctx, spec, training);
    auto run = trainAndValidate(spec, training, l, ctx.max_budget);
    if (!run.ok()) return run.status();
    RunOutcome out;
    out.loss = run->validation_loss;  // the test part stays untouched
    out.metrics = candidateJson(*run);
    return out;
  };
  const auto start = Clock::now();
  auto result = runStudy(*space, so, objective, progress);
  if (!result.ok()) return result.status();
  Search search;
  search.study = {{"runs", result->runs.size()},
                  {"seconds", std::chrono::duration<double>(Clock::now() - start).count()},
                  {"stopped_at_deadline", result->stopped_at_deadline},
                  {"out_dir", so.out_dir}};
  if (result->incumbent >= 0)
    search.study["incumbent"] = runJson(result->runs[static_cast<std::size_t>(result->incumbent)]);
  const double left_s = std::chrono::duration<double>(budget_end - Clock::now()).count();
  const auto untimed =
      runToRetrain(result->runs, so.max_budget, defaults.validation_loss, parts, INFINITY);
  const auto chosen =
      runToRetrain(result->runs, so.max_budget, defaults.validation_loss, parts, left_s);
  if (untimed && untimed != chosen) {
    const auto& passed = result->runs[*untimed];
    progress << absl::StrFormat(
        "  config %s at %.3g epochs (validation loss %.4f) would take about %s to retrain, past "
        "the budget (%s left): %s\n",
        passed.config_id, passed.budget, passed.loss, minutes(retrainSeconds(passed, parts)),
        minutes(left_s),
        chosen ? absl::StrCat("config ", result->runs[*chosen].config_id, " instead")
               : std::string("the defaults stand"));
    search.study["passed_over_for_time"] = passed.config_id;
  }
  if (chosen) {
    const auto& best = result->runs[*chosen];
    search.study["retrained"] = best.config_id;
    Candidate inc;
    inc.spec = c.train.model, inc.training = c.train.training;
    applyConfig(best.config, inc.spec, inc.training);
    inc.validation_loss = best.loss;
    inc.best_epoch = best.metrics.value("best_epoch", inc.training.epochs);
    inc.member_best_epochs = best.metrics.value("member_best_epochs", std::vector<int>{});
    inc.temperature = best.metrics.value("temperature", 1.0);
    inc.temperature_at_lower_bound = best.metrics.value("temperature_at_lower_bound", false);
    inc.validation_seen.entropy =
        best.metrics["validation_entropy_nats"].get<std::vector<double>>();
    if (best.metrics.contains("validation_predicted"))
      inc.validation_seen.predicted =
          best.metrics["validation_predicted"].get<std::vector<std::int32_t>>();
    search.better = std::move(inc);
  }
  return search;
}

// The time held back from the search for the final fit [s]: the larger of `held_back_s` (the
// defaults' training time on the final fit's windows, with room for a larger network) and a
// share of the budget for the runs still under way at the deadline (measured on Vulpi: 8 min
// with 5 s held back overran by 23 s). A search runs when what is left exceeds half the
// defaults' training time.
constexpr double kReservedShare = 0.1;
double heldBackSeconds(double defaults_s, double parts) { return 2.0 * defaults_s * parts + 5; }
double searchSeconds(double budget_s, double elapsed, double defaults_s, double parts) {
  return budget_s - elapsed -
         std::max(heldBackSeconds(defaults_s, parts), kReservedShare * budget_s);
}
bool searchFits(double search_s, double defaults_s) { return search_s > defaults_s / 2; }

// The least budget [s] for which searchFits(searchSeconds(...)): searchSeconds solved for the
// budget with either term of the reserve the larger.
double smallestSearchBudget(double elapsed, double defaults_s, double parts) {
  const double needed = elapsed + defaults_s / 2;
  return std::max(needed + heldBackSeconds(defaults_s, parts), needed / (1 - kReservedShare));
}

// Step 2 within the budget: the search runs until the time the final fit needs, or not at all
// when that leaves too little.
// `parts`: the final fit's training windows over the training part's.
absl::StatusOr<Search> searchWithinBudget(const FitJob& c, const classifier::TrainingData& l,
                                          const Candidate& defaults, double parts,
                                          Clock::time_point start,
                                          const std::function<std::string()>& stamp,
                                          std::ostream& progress) {
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  const double search_s = searchSeconds(c.budget_s, elapsed, defaults.seconds, parts);
  Search search;
  search.smallest_budget_s = smallestSearchBudget(elapsed, defaults.seconds, parts);
  if (searchFits(search_s, defaults.seconds)) {
    progress << stamp();
    // One LibTorch thread per run while runs share the cores; the defaults and the final fit,
    // which run alone, keep every thread.
    const int threads = classifier::libTorchThreads();
    if (c.workers > 1) classifier::setLibTorchThreads(1);
    auto s = searchPastDefaults(
        c, l, defaults, search_s,
        start + std::chrono::milliseconds(static_cast<long>(std::lround(c.budget_s * 1000))), parts,
        progress);
    classifier::setLibTorchThreads(threads);
    if (!s.ok()) return s.status();
    search = std::move(*s);
    progress << absl::StrFormat(
        "%s %s: validation loss %.4f (defaults %.4f)\n", stamp(),
        search.better ? "the incumbent wins" : "the defaults stand",
        search.better ? search.better->validation_loss : defaults.validation_loss,
        defaults.validation_loss);
  } else {
    progress << stamp()
             << absl::StrFormat(
                    " no time left for a search within the budget: the defaults stand (a search "
                    "needs a budget of at least %s here)\n",
                    minutes(std::ceil(search.smallest_budget_s)));
  }
  return search;
}

// The defaults' final fit [s] at their pace (retrainSeconds' rule for a study run).
double finalFitSeconds(const Candidate& defaults, double parts) {
  return retrainSeconds(defaults.seconds, defaults.training.epochs,
                        meanBestEpoch(defaults.best_epoch, defaults.member_best_epochs), parts);
}

// A budget that cannot hold even the defaults' final fit is overrun whatever fit does: say so
// when it is known, not only at the end.
void warnOfOverrun(double budget_s, double elapsed_s, double final_fit_s, const std::string& stamp,
                   std::ostream& progress) {
  const double over_s = elapsed_s + final_fit_s - budget_s;
  if (over_s <= 0) return;
  progress << absl::StrFormat(
      "%s warning: the budget cannot hold the defaults' final fit (about %s more): fit will end "
      "about %s past it\n",
      stamp, minutes(std::ceil(final_fit_s)), minutes(std::ceil(over_s)));
}

// fit.json: the budget and time used, both candidates, the study, the test figures and any
// unseen terrain.
nlohmann::json summaryJson(const FitJob& c, double seconds, const Candidate& defaults,
                           const Search& search, const FitResult& result) {
  const Candidate& chosen = search.better ? *search.better : defaults;
  nlohmann::json j = {{"budget_s", c.budget_s},
                      {"seconds", seconds},
                      {"over_budget_s", std::max(0.0, seconds - c.budget_s)},
                      {"smallest_search_budget_s", search.smallest_budget_s},
                      {"chosen", search.better ? "incumbent" : "defaults"},
                      {"defaults", candidateJson(defaults)},
                      {"model", candidateJson(chosen)},
                      {"study", search.study},
                      {"test", classifier::metricsJson(result.test, result.class_names)},
                      {"bundle", c.train.out_dir}};
  const auto& r = result.retrained;
  j["retrained"] = {{"train_windows", r.train_windows},
                    {"calibration_windows", r.calibration_windows},
                    {"epochs", r.epochs},
                    {"member_epochs", r.member_epochs},
                    {"schedule_epochs", r.schedule_epochs},
                    {"temperature", r.temperature},
                    {"temperature_at_lower_bound", r.temperature_at_lower_bound}};
  if (result.unseen) j["unseen_terrain"] = classifier::unseenJson(*result.unseen);
  if (result.known_flagged_share) j["known_flagged_share"] = *result.known_flagged_share;
  return j;
}

}  // namespace

absl::StatusOr<FitResult> fitBundle(const FitJob& c, std::ostream& progress) {
  const auto start = Clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  const auto stamp = [&] {
    return absl::StrFormat("[fit %s of %s]", minutes(elapsed()), minutes(c.budget_s));
  };
  if (!(c.budget_s > 0)) return absl::InvalidArgumentError("--budget must be > 0");
  if (c.workers < 1) return absl::InvalidArgumentError("--workers must be >= 1");
  if (auto s = classifier::validateModelSpec(c.train.model, 1, c.train.windows.window_samples, 2);
      !s.ok()) {
    return s;
  }
  std::error_code ec;
  fs::create_directories(c.train.out_dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(c.train.out_dir, ": ", ec.message()));
  auto loaded = classifier::loadTrainingData(c.train);
  if (!loaded.ok()) return loaded.status();
  const classifier::TrainingData& l = *loaded;
  if (l.parts.validation.count == 0 || l.parts.train.count == 0 || l.parts.test.count == 0) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "fit: the split leaves train %d / validation %d / test %d windows; every part needs some",
        l.parts.train.count, l.parts.validation.count, l.parts.test.count));
  }
  progress << absl::StrFormat(
      "fit: %d channels, windows train %d / validation %d / test %d; budget %s, %d workers\n",
      l.channels.size(), l.parts.train.count, l.parts.validation.count, l.parts.test.count,
      minutes(c.budget_s), c.workers);

  const FinalParts final_parts = finalParts(l.parts, c.hold_out_calibration);
  progress << stamp() << " training the defaults\n";
  progress.flush();
  auto defaults = trainAndValidate(c.train.model, c.train.training, l, /*with_threshold=*/true);
  if (!defaults.ok()) return defaults.status();
  progress << absl::StrFormat("%s defaults: validation loss %.4f (epoch %d), %.0f s\n", stamp(),
                              defaults->validation_loss, defaults->best_epoch, defaults->seconds);
  const double parts = static_cast<double>(final_parts.train.count) / l.parts.train.count;
  warnOfOverrun(c.budget_s, elapsed(), finalFitSeconds(*defaults, parts), stamp(), progress);
  auto searched = searchWithinBudget(c, l, *defaults, parts, start, stamp, progress);
  if (!searched.ok()) return searched.status();
  const Search& search = *searched;
  const Candidate& chosen = search.better ? *search.better : *defaults;
  const std::string epochs =
      chosen.member_best_epochs.size() > 1
          ? absl::StrCat(absl::StrJoin(chosen.member_best_epochs, "/"), " epochs per member")
          : absl::StrCat(chosen.best_epoch, " epochs");
  progress << stamp()
           << (c.hold_out_calibration
                   ? absl::StrFormat(" retraining on training + half the validation part (%d "
                                     "windows, %s); the other half (%d windows) calibrates\n",
                                     final_parts.train.count, epochs, final_parts.calibration.count)
                   : absl::StrFormat(" retraining on training + validation (%d windows, %s) with "
                                     "its run's temperature and novelty threshold\n",
                                     final_parts.train.count, epochs));
  progress.flush();
  auto result =
      retrainAndSave(c, l, final_parts, chosen, !search.better, search.study["runs"].get<int>());
  if (!result.ok()) return result.status();
  if (result->retrained.temperature_at_lower_bound) classifier::printTemperatureAtBound(progress);
  result->summary = summaryJson(c, elapsed(), *defaults, search, *result);
  if (result->known_flagged_share)
    classifier::printKnownFlagged(progress, *result->known_flagged_share);
  if (result->unseen) classifier::printUnseen(progress, *result->unseen);
  std::ofstream(fs::path(c.train.out_dir) / "fit.json") << result->summary.dump(2) << "\n";
  const double over_s = elapsed() - c.budget_s;
  progress << absl::StrFormat(
      "%s done%s: test accuracy %.3f, ECE %.3f, AUROC(entropy -> error) %s -> %s\n", stamp(),
      over_s > 0 ? absl::StrCat(" ", minutes(std::ceil(over_s)), " over the budget") : "",
      result->test.accuracy, result->test.ece_top_label,
      classifier::aurocText(result->test.auroc_error_entropy), c.train.out_dir);
  return result;
}

}  // namespace regolith::tuning
