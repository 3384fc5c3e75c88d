// What ranks send each other, without MPI: messages, prepared windows, runs and fold metrics
// survive the trip unchanged, and a damaged message is refused, not misread.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "../SmallSite.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/cluster/Message.h"
#include "regolith/tuning/ClusterStudies.h"
#include "regolith/tuning/RunExecutor.h"

namespace regolith {
namespace {
namespace fs = std::filesystem;

TEST(ClusterMessage, RoundTripsHeaderAndBinaryBlobs) {
  cluster::Message m;
  m.header = {{"kind", "run"}, {"study", 3}};
  m.blobs = {std::string("\0\1\2\xff", 4), "", std::string(100000, 'x')};
  auto back = cluster::decodeMessage(cluster::encodeMessage(m));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->header, m.header);
  EXPECT_EQ(back->blobs, m.blobs);
}

TEST(ClusterMessage, RefusesCutAndForeignBytes) {
  const std::string bytes = cluster::encodeMessage({{{"a", 1}}, {"blob"}});
  for (std::size_t cut : {std::size_t{0}, std::size_t{3}, std::size_t{10}, bytes.size() - 1}) {
    auto r = cluster::decodeMessage(std::string_view(bytes).substr(0, cut));
    EXPECT_EQ(r.status().code(), absl::StatusCode::kDataLoss) << "cut at " << cut;
  }
  EXPECT_EQ(cluster::decodeMessage(bytes + "x").status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(std::string(cluster::decodeMessage("GET / HTTP/1.1").status().message()),
              ::testing::HasSubstr("RGM1"));
}

TEST(RunWire, RequestAndResultRoundTripWithFullSeedsAndFailures) {
  tuning::RunRequest q;
  q.config.numbers = {{"filters_1", 32}, {"dropout", 0.25}};
  q.config.categories = {{"head", "gap"}};
  q.context = {"2-7", 9, 0xfedcba9876543210ULL, true};  // beyond a double's 53 bits
  auto back = tuning::runRequestFromJson(tuning::runRequestJson(q));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->context.seed, q.context.seed);
  EXPECT_EQ(back->context.config_id, "2-7");
  EXPECT_EQ(back->config.numbers, q.config.numbers);
  EXPECT_EQ(back->config.categories, q.config.categories);

  tuning::RunResult failed;
  failed.failed = true, failed.loss = INFINITY, failed.error = "out of memory";
  auto f = tuning::runResultFromJson(tuning::runResultJson(failed));
  ASSERT_TRUE(f.ok());
  EXPECT_TRUE(f->failed);
  EXPECT_TRUE(std::isinf(f->loss));
  EXPECT_EQ(f->error, "out of memory");
  EXPECT_EQ(tuning::runRequestFromJson({{"config", {}}}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(PreparedWindows, SurviveTheTripAndTrainTheSameBundle) {
  const auto dir = fs::temp_directory_path() / ("regolith_wire_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto logs = regolith::testing::simulateSmallSite(dir);
  ASSERT_TRUE(logs.ok()) << logs.status();
  classifier::TrainingJob job;
  job.data = *logs;
  std::ostringstream quiet;
  job.training.epochs = 2;
  job.model.mc_samples = 4;
  auto d = classifier::loadTrainingData(job);
  ASSERT_TRUE(d.ok()) << d.status();
  auto back = tuning::trainingDataFromMessage(
      *cluster::decodeMessage(cluster::encodeMessage(tuning::trainingDataMessage(*d))));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->parts.train.labels, d->parts.train.labels);
  // The split units travel too: the temperature's prior counts the validation part's units.
  ASSERT_EQ(d->parts.validation.units.size(), static_cast<std::size_t>(d->parts.validation.count));
  EXPECT_EQ(back->parts.validation.units, d->parts.validation.units);
  ASSERT_EQ(d->parts.train.recordings.size(), static_cast<std::size_t>(d->parts.train.count));
  EXPECT_EQ(back->parts.train.recordings, d->parts.train.recordings);
  EXPECT_TRUE(std::equal(back->parts.test.data.begin(), back->parts.test.data.end(),
                         d->parts.test.data.begin(), d->parts.test.data.end()));
  EXPECT_EQ(back->parts.normalizer.mean(), d->parts.normalizer.mean());
  EXPECT_EQ(back->channels, d->channels);

  // Trained on what arrived, the fold's metrics equal those trained on the loaded data, and
  // they come back through JSON unchanged.
  job.out_dir = (dir / "a").string();
  auto a = classifier::trainBundle(job, *d, quiet);
  job.out_dir = (dir / "b").string();
  auto b = classifier::trainBundle(job, *back, quiet);
  ASSERT_TRUE(a.ok() && b.ok());
  const auto names = a->class_names;
  EXPECT_EQ(classifier::metricsJson(a->test, names), classifier::metricsJson(b->test, names));
  auto m = classifier::metricsFromJson(classifier::metricsJson(a->test, names), names);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(classifier::metricsJson(*m, names), classifier::metricsJson(a->test, names));
  // The per-window outcomes (for the out-of-fold figures) come back bit for bit.
  ASSERT_EQ(a->outcomes.size(), static_cast<std::size_t>(a->test.windows));
  auto o = classifier::outcomesFromJson(
      nlohmann::json::parse(classifier::outcomesJson(a->outcomes).dump()));
  ASSERT_TRUE(o.ok()) << o.status();
  ASSERT_EQ(o->size(), a->outcomes.size());
  for (std::size_t i = 0; i < o->size(); ++i) {
    EXPECT_EQ((*o)[i].confidence, a->outcomes[i].confidence);
    EXPECT_EQ((*o)[i].true_probability, a->outcomes[i].true_probability);
    EXPECT_EQ((*o)[i].predictive_entropy, a->outcomes[i].predictive_entropy);
    EXPECT_EQ((*o)[i].mutual_information, a->outcomes[i].mutual_information);
    EXPECT_EQ((*o)[i].correct, a->outcomes[i].correct);
  }
  auto bad = classifier::outcomesJson(a->outcomes);
  bad[3] = {0.5, 0.5, "x", 0.1, 1};
  EXPECT_THAT(std::string(classifier::outcomesFromJson(bad).status().message()),
              ::testing::HasSubstr("outcomes row 3"));

  // Classes left out of the model travel with their unseen test windows, and the scores of
  // those come back through JSON unchanged.
  auto left_out = *d;
  left_out.split_classes = {"rock", "sand", "gravel"};
  left_out.unseen_test = d->parts.test;
  auto returned = tuning::trainingDataFromMessage(
      *cluster::decodeMessage(cluster::encodeMessage(tuning::trainingDataMessage(left_out))));
  ASSERT_TRUE(returned.ok()) << returned.status();
  EXPECT_EQ(returned->split_classes, left_out.split_classes);
  EXPECT_EQ(returned->unseen_test.labels, left_out.unseen_test.labels);
  EXPECT_EQ(returned->unseen_test.count, left_out.unseen_test.count);
  classifier::UnseenTerrain u;
  u.classes = {"gravel"};
  u.windows = 12, u.auroc_entropy = 0.61, u.auroc_mutual_information = 0.58;
  u.auroc_novelty = 0.83;
  auto u_back = classifier::unseenFromJson(classifier::unseenJson(u));
  ASSERT_TRUE(u_back.ok()) << u_back.status();
  EXPECT_EQ(classifier::unseenJson(*u_back), classifier::unseenJson(u));
  EXPECT_FALSE(u_back->flagged_share.has_value());
  EXPECT_EQ(classifier::unseenFromJson({{"classes", {"gravel"}}}).status().code(),
            absl::StatusCode::kInvalidArgument);

  // A blob of the wrong size is refused, naming the part.
  auto msg = tuning::trainingDataMessage(*d);
  msg.blobs[8].pop_back();  // the test part's windows (4 blobs per part)
  EXPECT_THAT(std::string(tuning::trainingDataFromMessage(msg).status().message()),
              ::testing::HasSubstr("test"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace regolith
