#include <gtest/gtest.h>

#include "absl/strings/str_format.h"
#include "regolith/clients/EvalReport.h"

namespace regolith::clients {
namespace {

TEST(EvalReport, ShowsTheConfusionMatrixAndPlotsWithNoExternalResources) {
  // 6 windows, 2 classes: 4 right, 2 wrong (one confident error).
  const std::vector<std::vector<float>> p = {{0.9f, 0.1f},   {0.8f, 0.2f}, {0.3f, 0.7f},
                                             {0.05f, 0.95f}, {0.6f, 0.4f}, {0.02f, 0.98f}};
  const std::vector<std::int32_t> labels = {0, 0, 1, 1, 1, 0};
  std::vector<float> passes;
  for (const auto& row : p) passes.insert(passes.end(), row.begin(), row.end());
  EvaluatedWindows w{classifier::summarisePasses(passes.data(), 1, 6, 2), labels};
  const auto m = classifier::computeMetrics(w.prediction, labels, 2);
  ASSERT_EQ(m.confusion[0][1], 1);
  ASSERT_EQ(m.confusion[1][0], 1);
  auto report = evalReportHtml({"test <model>", "models/m1", "data/specs/x.yaml", "2026-12-17T00:00:00Z"},
                               m, {"rock", "sand"}, w);
  ASSERT_TRUE(report.ok()) << report.status();
  const std::string& html = *report;
  EXPECT_NE(html.find("<title>test &lt;model&gt;</title>"), std::string::npos) << "escaped title";
  EXPECT_EQ(html.find("<model>"), std::string::npos);
  EXPECT_NE(html.find("data/specs/x.yaml"), std::string::npos) << "the dataset in the header";
  EXPECT_NE(html.find("2026-12-17T00:00:00Z"), std::string::npos) << "and the date";
  EXPECT_NE(html.find("Confusion matrix"), std::string::npos);
  EXPECT_NE(html.find(">2<br><small>66.7 %"), std::string::npos) << "rock row: 2 of 3 right";
  EXPECT_NE(html.find("ECE, binary"), std::string::npos);
  // Opens offline: the chart script is inlined, nothing is linked.
  EXPECT_EQ(html.find("src="), std::string::npos);
  EXPECT_EQ(html.find("href="), std::string::npos);
  for (const char* id : {"reliability", "entropy", "accuracy-vs-entropy", "coverage"}) {
    EXPECT_NE(html.find(std::string("data-chart=\"") + id + "\""), std::string::npos) << id;
  }

  // The charts as data: 15 reliability bins with their counts, the ECE in the title.
  const auto charts = evalCharts(m, 2, w);
  ASSERT_EQ(charts.size(), 4u);
  const auto& bins = charts[0]["bins"];
  ASSERT_EQ(bins.size(), 15u);
  int windows = 0;
  for (const auto& b : bins) windows += b["count"].get<int>();
  EXPECT_EQ(windows, 6);
  // Confidence 0.98 and 0.95 fall in the top bin: one right (0.95, sand), one wrong (0.98).
  EXPECT_EQ(bins[14]["count"], 2);
  EXPECT_DOUBLE_EQ(bins[14]["accuracy"].get<double>(), 0.5);
  EXPECT_NE(charts[0]["title"].get<std::string>().find(absl::StrFormat("%.3f", m.ece_top_label)),
            std::string::npos);
  EXPECT_EQ(charts[1]["series"][1]["label"], "incorrect (2)");
  // Coverage ends at all windows answered, at the overall accuracy.
  const auto& coverage = charts[3]["series"][0]["points"];
  EXPECT_DOUBLE_EQ(coverage.back()[0].get<double>(), 1.0);
  EXPECT_NEAR(coverage.back()[1].get<double>(), m.accuracy, 1e-9);
}

}  // namespace
}  // namespace regolith::clients
