#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "regolith/tuning/Bohb.h"
#include "regolith/tuning/Hyperband.h"
#include "regolith/tuning/SearchSpace.h"
#include "regolith/tuning/Study.h"

namespace regolith::tuning {
namespace {

namespace fs = std::filesystem;

TEST(Hyperband, BracketsAreHpBandSters) {
  auto b = hyperbandBrackets(1, 50, 3);
  ASSERT_TRUE(b.ok());
  ASSERT_EQ(b->size(), 4u);
  const std::vector<std::vector<int>> configs = {{27, 9, 3, 1}, {9, 3, 1}, {6, 2}, {4}};
  for (std::size_t i = 0; i < 4; ++i) {
    ASSERT_EQ((*b)[i].rungs.size(), configs[i].size());
    for (std::size_t k = 0; k < configs[i].size(); ++k)
      EXPECT_EQ((*b)[i].rungs[k].configs, configs[i][k]);
  }
  const auto& first = (*b)[0].rungs;
  EXPECT_NEAR(first[0].budget, 50.0 / 27, 1e-9);
  EXPECT_NEAR(first[1].budget, 50.0 / 9, 1e-9);
  EXPECT_NEAR(first[2].budget, 50.0 / 3, 1e-9);
  EXPECT_NEAR(first[3].budget, 50.0, 1e-9);
  EXPECT_NEAR((*b)[3].rungs[0].budget, 50.0, 1e-9);
  EXPECT_EQ(bracketOfIteration(*b, 5).s, 2);
  EXPECT_NEAR((*b)[0].totalBudget(), 27 * 50.0 / 27 + 9 * 50.0 / 9 + 3 * 50.0 / 3 + 50, 1e-9);
}

TEST(Hyperband, RejectsBadBudgets) {
  EXPECT_EQ(hyperbandBrackets(0, 50, 3).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(hyperbandBrackets(60, 50, 3).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(hyperbandBrackets(1, 50, 1).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(SearchSpace, PaperSpaceIsConditionalOnTheLayerCount) {
  auto s = SearchSpace::paperSpace("cnn");
  ASSERT_TRUE(s.ok()) << s.status();
  std::mt19937_64 rng(3);
  int saw_inactive = 0;
  for (int i = 0; i < 200; ++i) {
    const auto c = s->decode(s->sampleUniform(rng));
    const int layers = static_cast<int>(c.number("conv_layers", -1));
    ASSERT_GE(layers, 1);
    ASSERT_LE(layers, 3);
    EXPECT_EQ(c.numbers.count("filters_3") == 1, layers >= 3);
    EXPECT_EQ(c.numbers.count("kernel_2") == 1, layers >= 2);
    saw_inactive += layers < 3;
    const double f = c.number("filters_1", 0), d = c.number("dropout", -1);
    EXPECT_TRUE(f >= 16 && f <= 128 && f == std::floor(f)) << f;
    EXPECT_TRUE(d >= 0 && d <= 0.5);
  }
  EXPECT_GT(saw_inactive, 50);
}

TEST(SearchSpace, RejectsInconsistentParametersByName) {
  SearchSpace s;
  EXPECT_TRUE(s.validate().code() == absl::StatusCode::kInvalidArgument) << "empty space";
  Parameter p;
  p.name = "dropout";
  p.low = 0.6, p.high = 0.1;
  auto st = s.add(p);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("dropout"), std::string::npos);
  p.low = 0.1, p.high = 0.6, p.parent = "layers";
  st = s.add(p);
  EXPECT_NE(st.message().find("parent 'layers'"), std::string::npos) << st;

  const auto yaml = fs::temp_directory_path() / "regolith_space.yaml";
  std::ofstream(yaml) << "parameters:\n  - {name: magic, type: float, low: 0, high: 1}\n";
  auto base = SearchSpace::paperSpace("cnn");
  auto bad = SearchSpace::fromYaml(yaml.string(), *base, {"dropout"});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("unknown parameter 'magic'"), std::string::npos);
  std::ofstream(yaml) << "parameters:\n  - {name: dropout, type: float, low: 0.1, high: 0.3}\n"
                         "remove: [pool]\n";
  auto good = SearchSpace::fromYaml(yaml.string(), *base, {"dropout"});
  ASSERT_TRUE(good.ok()) << good.status();
  EXPECT_EQ(good->dimensions(), base->dimensions() - 1);
  std::mt19937_64 rng(1);
  const auto c = good->decode(good->sampleUniform(rng));
  EXPECT_GE(c.number("dropout", 0), 0.1);
  EXPECT_LE(c.number("dropout", 1), 0.3);
  EXPECT_EQ(c.numbers.count("pool"), 0u);
  fs::remove(yaml);
}

TEST(KernelDensity, NormalReferenceBandwidthAndGaussianPdf) {
  // One dimension, data {0.2, 0.4, 0.6}: std (ddof 0) = sqrt(0.08 / 3); bw = 1.06 std 3^(-1/5).
  KernelDensity kde({{0.2}, {0.4}, {0.6}}, {0}, 1e-3);
  const double bw = 1.06 * std::sqrt(0.08 / 3) * std::pow(3.0, -0.2);
  EXPECT_NEAR(kde.bandwidths()[0], bw, 1e-12);
  double expected = 0;
  for (double m : {0.2, 0.4, 0.6}) {
    expected += std::exp(-0.5 * std::pow((0.5 - m) / bw, 2)) / (bw * std::sqrt(2 * M_PI));
  }
  EXPECT_NEAR(kde.pdf({0.5}), expected / 3, 1e-9);
  // Categorical: Aitchison-Aitken with lambda = bw.
  KernelDensity cat({{0}, {0}, {1}}, {3}, 1e-3);
  const double lambda = cat.bandwidths()[0];
  EXPECT_NEAR(cat.pdf({0}), (2 * (1 - lambda) + lambda / 2) / 3, 1e-12);
  // Identical points: bandwidth clipped at the minimum.
  KernelDensity flat({{0.3}, {0.3}}, {0}, 1e-3);
  EXPECT_DOUBLE_EQ(flat.bandwidths()[0], 1e-3);
}

// A synthetic task: the loss is a bowl in two numeric dimensions plus a categorical one, with
// noise that shrinks with the budget (low budgets rank configurations roughly).
SearchSpace bowlSpace() {
  SearchSpace s;
  Parameter x{"x", ParameterType::kFloat, 0, 1, {}, "", 0};
  Parameter y{"y", ParameterType::kFloat, 0, 1, {}, "", 0};
  Parameter k{"kind", ParameterType::kCategorical, 0, 0, {"a", "b", "c"}, "", 0};
  EXPECT_TRUE(s.add(x).ok() && s.add(y).ok() && s.add(k).ok());
  return s;
}

absl::StatusOr<RunOutcome> bowl(const Config& c, const RunContext& ctx) {
  std::mt19937_64 rng(ctx.seed);
  const double noise = std::normal_distribution<double>(0, 0.3 / std::sqrt(ctx.budget))(rng);
  const double dx = c.number("x", 0) - 0.83, dy = c.number("y", 0) - 0.21;
  const double penalty = c.category("kind", "a") == "b" ? 0 : 0.2;
  return RunOutcome{dx * dx + dy * dy + penalty + 0.01 * noise, {}};
}

StudyOptions quickOptions(const std::string& name, Method m, std::uint64_t seed) {
  StudyOptions o;
  o.method = m;
  o.min_budget = 1, o.max_budget = 27, o.eta = 3;
  o.iterations = 8;
  o.seed = seed;
  o.out_dir = (fs::temp_directory_path() / ("regolith_study_" + name)).string();
  fs::remove_all(o.out_dir);
  return o;
}

TEST(Study, BohbFindsBetterConfigurationsThanHyperbandOnTheSameBudget) {
  const auto space = bowlSpace();
  double bohb = 0, hyperband = 0;
  std::ostringstream quiet;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    auto a = runStudy(space, quickOptions("bohb", Method::kBohb, seed), bowl, quiet);
    auto b = runStudy(space, quickOptions("hb", Method::kHyperband, seed), bowl, quiet);
    ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
    EXPECT_DOUBLE_EQ(a->total_epochs, b->total_epochs);
    bohb += a->runs[a->incumbent].loss;
    hyperband += b->runs[b->incumbent].loss;
    int model_based = 0;
    for (const auto& r : a->runs) model_based += r.model_based;
    EXPECT_GT(model_based, 0) << "BOHB never used its model";
  }
  EXPECT_LT(bohb, hyperband) << "mean best loss over 5 seeds";
  std::cout << "mean best loss: bohb " << bohb / 5 << ", hyperband " << hyperband / 5 << "\n";
}

TEST(Study, ResumesWithoutRedoingFinishedRunsAndMatchesAnUninterruptedStudy) {
  const auto space = bowlSpace();
  std::atomic<int> calls{0};
  const Objective counted = [&](const Config& c, const RunContext& ctx) {
    ++calls;
    return bowl(c, ctx);
  };
  std::ostringstream out;
  auto o = quickOptions("resume", Method::kBohb, 4);
  o.iterations = 4;
  auto full = runStudy(space, o, counted, out);
  ASSERT_TRUE(full.ok()) << full.status();
  const int total = calls.load();
  EXPECT_EQ(total, static_cast<int>(full->runs.size()));

  // Same command again: everything is found, nothing is run.
  calls = 0;
  std::ostringstream again;
  auto second = runStudy(space, o, counted, again);
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(calls.load(), 0);
  EXPECT_EQ(second->resumed_runs, total);
  EXPECT_NE(again.str().find(absl::StrCat("resuming the study in ", o.out_dir, ": ", total,
                                          " finished runs found")),
            std::string::npos)
      << again.str();

  // A crash mid-study: keep the first half of the log and half of the next line.
  const auto log = fs::path(o.out_dir) / "runs.jsonl";
  std::vector<std::string> lines;
  {
    std::ifstream in(log);
    for (std::string l; std::getline(in, l);) lines.push_back(l);
  }
  {
    std::ofstream cut(log, std::ios::trunc);
    for (std::size_t i = 0; i < lines.size() / 2; ++i) cut << lines[i] << "\n";
    cut << lines[lines.size() / 2].substr(0, 20);
  }
  calls = 0;
  std::ostringstream third_out;
  auto third = runStudy(space, o, counted, third_out);
  ASSERT_TRUE(third.ok()) << third.status();
  EXPECT_EQ(calls.load(), total - static_cast<int>(lines.size() / 2));
  EXPECT_NE(third_out.str().find("incomplete"), std::string::npos);
  EXPECT_DOUBLE_EQ(third->runs[third->incumbent].loss, full->runs[full->incumbent].loss);

  // A corrupt record in the middle is an error naming the line; another seed is another study.
  {
    std::ofstream bad(log, std::ios::trunc);
    bad << lines[0] << "\n{not json\n" << lines[1] << "\n";
  }
  auto corrupt = runStudy(space, o, counted, out);
  EXPECT_EQ(corrupt.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(corrupt.status().message().find("line 2"), std::string::npos) << corrupt.status();
  auto other = o;
  other.seed = 99;
  EXPECT_EQ(runStudy(space, other, counted, out).status().code(),
            absl::StatusCode::kFailedPrecondition);
  fs::remove_all(o.out_dir);
}

TEST(Study, FailingRunsAreRecordedAndSkippedAndWorkersDoNotChangeTheResult) {
  const auto space = bowlSpace();
  const Objective flaky = [](const Config& c, const RunContext& ctx) -> absl::StatusOr<RunOutcome> {
    if (c.number("x", 0) < 0.2) return absl::InternalError("diverged");
    if (c.number("x", 0) > 0.95) return RunOutcome{std::nan(""), {}};
    if (c.number("y", 0) > 0.95) throw std::runtime_error("boom");
    return bowl(c, ctx);
  };
  std::ostringstream out;
  auto one = quickOptions("w1", Method::kBohb, 2);
  auto two = quickOptions("w2", Method::kBohb, 2);
  two.workers = 2;
  auto a = runStudy(space, one, flaky, out);
  auto b = runStudy(space, two, flaky, out);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
  int failed = 0;
  for (const auto& r : a->runs) {
    if (r.failed) {
      ++failed;
      EXPECT_TRUE(std::isinf(r.loss));
      EXPECT_FALSE(r.error.empty());
    }
  }
  EXPECT_GT(failed, 0);
  ASSERT_EQ(a->runs.size(), b->runs.size());
  for (std::size_t i = 0; i < a->runs.size(); ++i) {
    EXPECT_EQ(a->runs[i].config_id, b->runs[i].config_id);
    EXPECT_EQ(a->runs[i].loss, b->runs[i].loss);
  }
  fs::remove_all(one.out_dir);
  fs::remove_all(two.out_dir);
}

}  // namespace
}  // namespace regolith::tuning

namespace regolith::tuning {
namespace {

// A wall-clock deadline (regolith fit) ends the study with the runs finished by then; a study
// resumed past its deadline still has every recorded run and starts none.
TEST(Study, ADeadlineEndsTheStudyWithTheRunsFinishedByThen) {
  const auto space = bowlSpace();
  std::atomic<int> calls{0};
  const Objective slow = [&](const Config& c, const RunContext& ctx) {
    ++calls;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return bowl(c, ctx);
  };
  std::ostringstream out;
  auto o = quickOptions("deadline", Method::kBohb, 3);
  o.iterations = 50;  // thousands of runs: only the deadline can end it in time
  o.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(400);
  auto cut = runStudy(space, o, slow, out);
  ASSERT_TRUE(cut.ok()) << cut.status();
  EXPECT_TRUE(cut->stopped_at_deadline);
  EXPECT_GT(cut->runs.size(), 3u);
  EXPECT_LT(cut->runs.size(), 40u);
  EXPECT_EQ(static_cast<std::size_t>(calls.load()), cut->runs.size());
  EXPECT_NE(out.str().find("stopped at its deadline"), std::string::npos);
  // Progress counts down to the deadline, not to the end of a schedule it will never reach.
  EXPECT_NE(out.str().find("study ends at its deadline in "), std::string::npos) << out.str();
  EXPECT_EQ(out.str().find("study ETA"), std::string::npos) << out.str();

  calls = 0;
  o.deadline = std::chrono::steady_clock::now();  // already past
  auto resumed = runStudy(space, o, slow, out);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(calls.load(), 0) << "no run starts after the deadline";
  EXPECT_EQ(resumed->resumed_runs, static_cast<int>(resumed->runs.size()));
  EXPECT_GE(resumed->runs.size(), 1u);

  o.deadline.reset();  // without one, the same study runs its whole first bracket
  o.iterations = 1;
  auto whole = runStudy(space, o, bowl, out);
  ASSERT_TRUE(whole.ok());
  EXPECT_FALSE(whole->stopped_at_deadline);
}

// A run that this session's pace says would end past the deadline is not started. Runs take
// 20 ms per epoch of budget; the bracket's rungs (9 runs of 1 epoch, 3 of 3, 1 of 9) take 180 ms
// each. At about 360 ms, 60 ms before the deadline, the 9-epoch run would still have started
// (and ended near 540 ms); its configuration's pace at 3 epochs says it needs 180 ms, so the
// study ends instead.
TEST(Study, ARunPredictedToEndPastTheDeadlineIsNotStarted) {
  const auto space = bowlSpace();
  std::atomic<double> longest{0};
  const Objective paced = [&](const Config& c, const RunContext& ctx) {
    if (ctx.budget > longest.load()) longest = ctx.budget;
    std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(20 * ctx.budget)));
    return bowl(c, ctx);
  };
  std::ostringstream out;
  auto o = quickOptions("paced", Method::kHyperband, 1);
  o.max_budget = 9;  // budgets 1, 3, 9
  o.iterations = 1;  // the first bracket: 9 configurations
  const auto start = std::chrono::steady_clock::now();
  o.deadline = start + std::chrono::milliseconds(420);
  auto cut = runStudy(space, o, paced, out);
  const double took_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(cut.ok()) << cut.status();
  EXPECT_TRUE(cut->stopped_at_deadline);
  EXPECT_LT(longest.load(), 9.0) << "the 9-epoch run did not start\n" << out.str();
  EXPECT_LT(took_ms, 420 + 60) << out.str();
  EXPECT_NE(out.str().find("not started: at this study's pace they would end past its deadline"),
            std::string::npos)
      << out.str();

  o.deadline.reset();  // without a deadline the same bracket reaches its 9-epoch run
  longest = 0;
  fs::remove_all(o.out_dir);
  auto whole = runStudy(space, o, paced, out);
  ASSERT_TRUE(whole.ok()) << whole.status();
  EXPECT_DOUBLE_EQ(longest.load(), 9.0);
  fs::remove_all(o.out_dir);
}

}  // namespace
}  // namespace regolith::tuning
