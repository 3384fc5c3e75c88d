#include <gtest/gtest.h>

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
  const auto html = evalReportHtml("test <model>", m, {"rock", "sand"}, w);
  EXPECT_NE(html.find("<title>test &lt;model&gt;</title>"), std::string::npos) << "escaped title";
  EXPECT_EQ(html.find("<model>"), std::string::npos);
  std::size_t bars = 0;
  for (auto at = html.find("fill=\"#3b7dd8\""); at != std::string::npos;
       at = html.find("fill=\"#3b7dd8\"", at + 1)) {
    ++bars;
  }
  EXPECT_GE(bars, 3u) << "reliability bars for the occupied confidence bins";
  std::size_t svgs = 0;
  for (auto at = html.find("<svg"); at != std::string::npos; at = html.find("<svg", at + 1)) ++svgs;
  EXPECT_EQ(svgs, 3u) << "reliability, entropy histograms, accuracy vs entropy";
  EXPECT_NE(html.find("Confusion matrix"), std::string::npos);
  EXPECT_NE(html.find(">2<br><small>66.7 %"), std::string::npos) << "rock row: 2 of 3 right";
  EXPECT_NE(html.find("incorrect (2)"), std::string::npos);
  EXPECT_NE(html.find("ECE, binary"), std::string::npos);
  // Opens offline: no scripts, no external links or images.
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_EQ(html.find("src="), std::string::npos);
  EXPECT_EQ(html.find("href="), std::string::npos);
}

}  // namespace
}  // namespace regolith::clients
