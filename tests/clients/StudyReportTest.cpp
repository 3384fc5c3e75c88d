#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/StudyReport.h"

namespace regolith::clients {
namespace {
namespace fs = std::filesystem;

void writeStudy(const fs::path& dir, const std::string& uq, const std::vector<std::string>& runs) {
  fs::create_directories(dir);
  std::ofstream(dir / "study.json") << R"({"max_budget": 9, "method": "bohb"})";
  std::ofstream(dir / "summary.json")
      << R"({"architecture": "cnn", "uq_method": ")" << uq
      << R"(", "inputs": "imu", "window": 85, "step": 5, "subsample": 1, "method": "bohb",)"
      << R"( "best_loss_vs_epochs": [[3, 0.6], [12, 0.3], [30, 0.1]]})";
  std::ofstream log(dir / "runs.jsonl");
  for (const auto& r : runs) log << r << "\n";
}

std::string run(const std::string& id, double budget, double loss, double f1a, double f1b,
                double entropy, bool selected, bool failed = false) {
  std::ostringstream s;
  s << R"({"config_id": ")" << id << R"(", "budget": )" << budget << R"(, "loss": )" << loss
    << R"(, "failed": )" << (failed ? "true" : "false")
    << R"(, "config": {"dropout": 0.2, "filters_1": 32, "optimizer": "adam"}, "metrics": {"accuracy": )"
    << (f1a + f1b) / 2 << R"(, "f1_per_class": {"rock": )" << f1a << R"(, "sand": )" << f1b
    << R"(}, "f1_weighted": )" << (f1a + f1b) / 2 << R"(, "ece_top_label": 0.05, "entropy_mean": )"
    << entropy << R"(, "selected": )" << (selected ? "true" : "false") << "}}";
  return s.str();
}

TEST(StudyReport, CandidatesAreFullBudgetRunsAndTheRuleSelects) {
  const auto dir = fs::temp_directory_path() / "regolith_study_report";
  fs::remove_all(dir);
  writeStudy(
      dir / "imu-mc-dropout-cnn", "mc-dropout",
      {run("0-0", 1, 0.5, 0.5, 0.5, 0.6, false),  // low budget: not a candidate
       run("0-1", 9, 0.1, 0.95, 0.93, 0.05, true), run("0-2", 9, 0.2, 0.95, 0.85, 0.05, false),
       run("0-3", 9, 0.0, 0.0, 0.0, 0.0, false, /*failed=*/true)});
  writeStudy(dir / "imu-flipout-cnn", "flipout", {run("0-0", 9, 0.3, 0.92, 0.91, 0.2, false)});
  auto candidates = collectCandidates(dir.string());
  ASSERT_TRUE(candidates.ok()) << candidates.status();
  EXPECT_EQ(candidates->size(), 3u);
  const auto json = studyReportJson(*candidates);
  EXPECT_EQ(json["selected"], 1);
  ASSERT_EQ(json["table"].size(), 1u) << "only the selected candidate";
  EXPECT_EQ(json["table"][0]["config_id"], "0-1");
  EXPECT_EQ(json["table"][0]["study"], "imu-mc-dropout-cnn");
  std::vector<StudyCurve> curves;
  ASSERT_TRUE(collectCandidates(dir.string(), &curves).ok());
  ASSERT_EQ(curves.size(), 2u);
  EXPECT_EQ(curves[1].study, "imu-mc-dropout-cnn");
  EXPECT_EQ(curves[1].method, "bohb");
  ASSERT_EQ(curves[1].best_loss_vs_epochs.size(), 3u);
  EXPECT_DOUBLE_EQ(curves[1].best_loss_vs_epochs[2].second, 0.1);
  auto report = studyReportHtml(*candidates, curves);
  ASSERT_TRUE(report.ok()) << report.status();
  const std::string& html = *report;
  EXPECT_NE(html.find("F1 rock"), std::string::npos);
  EXPECT_NE(html.find("flipout / cnn"), std::string::npos);
  // One chart per hyperparameter; a categorical one gets a category axis.
  for (const char* id : {"f1", "ece", "entropy", "loss-vs-epochs", "parameter-dropout",
                         "parameter-filters_1", "parameter-optimizer"}) {
    EXPECT_NE(html.find(std::string("data-chart=\"") + id + "\""), std::string::npos) << id;
  }
  EXPECT_NE(html.find(R"("x_categories":["adam"])"), std::string::npos);
  EXPECT_NE(html.find(R"j("label":"imu-mc-dropout-cnn (bohb)")j"), std::string::npos);

  auto written = writeStudyReport(dir.string());
  ASSERT_TRUE(written.ok());
  EXPECT_TRUE(fs::exists(dir / "report.html"));
  EXPECT_EQ(collectCandidates((dir / "nothing").string()).status().code(),
            absl::StatusCode::kNotFound);
  fs::remove_all(dir);
}


}  // namespace
}  // namespace regolith::clients
