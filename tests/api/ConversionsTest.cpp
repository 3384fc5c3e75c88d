// The API conversions: every enum round-trips through its one table, and a rehearsal export's
// pricing: the cost options go into REGOLITH_PLANNER_* metadata with the
// planner's own cost band, and come back from it exactly; malformed metadata is an error that
// names the item.
#include <gtest/gtest.h>

#include <cmath>

#include "regolith/api/Conversions.h"

namespace regolith::api {
namespace {

std::shared_ptr<const mapping::MapSnapshot> emptyMap() {
  mapping::GridGeometry g;
  g.origin_m = {-5, -5};
  g.resolution_m = 0.5;
  g.rows = g.columns = 20;
  auto frame = mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0);
  return std::make_shared<mapping::MapSnapshot>(
      g, std::make_shared<const mapping::GeoFrame>(*frame),
      mapping::ClassCatalogue({{"firm", 0.2}, {"soft", 1.0 / 3}}), 1,
      std::make_shared<mapping::CellStore>(2, 1.0f));
}

TEST(Enums, EveryValueRoundTripsAndUnspecifiedMeansTheDefault) {
  for (const auto kind : planner::plannerKinds()) {
    const v1::Planner p = protoPlanner(kind);
    EXPECT_NE(p, v1::PLANNER_UNSPECIFIED) << planner::plannerName(kind);
    EXPECT_EQ(*plannerOf(p), kind);
  }
  EXPECT_EQ(*plannerOf(v1::PLANNER_UNSPECIFIED), planner::PlannerKind::kInformedRrtStar);
  EXPECT_EQ(plannerOf(static_cast<v1::Planner>(99)).status().code(), absl::StatusCode::kNotFound);

  for (const auto& [name, layer] : namedLayers()) {
    google::protobuf::RepeatedField<int> one;
    one.Add(layer);
    auto back = layersOf(one, 2);
    ASSERT_TRUE(back.ok()) << name;
    EXPECT_EQ(protoLayer(back->front().kind), layer) << name;
    EXPECT_EQ(mapping::layerKindName(back->front().kind), name);
  }
  EXPECT_EQ(namedLayers().size(), 12u);
  google::protobuf::RepeatedField<int> unspecified;
  unspecified.Add(v1::MAP_LAYER_UNSPECIFIED);
  EXPECT_EQ(layersOf(unspecified, 2).status().code(), absl::StatusCode::kInvalidArgument);

  v1::ExportMapRequest request;
  for (const auto codec : {mapping::TiffCompression::kDeflate, mapping::TiffCompression::kZstd,
                           mapping::TiffCompression::kLzw, mapping::TiffCompression::kNone}) {
    request.set_compression(protoCompression(codec));
    EXPECT_EQ(compressionOf(request)->compression, codec);
  }
  request.set_compression(v1::TIFF_COMPRESSION_UNSPECIFIED);
  EXPECT_EQ(compressionOf(request)->compression, mapping::TiffCompression::kDeflate);

  for (const auto p :
       {planner::UnknownCellPolicy::kPrior, planner::UnknownCellPolicy::kForbidden}) {
    EXPECT_EQ(*unknownCellsOf(protoUnknownCells(p)), p);
    EXPECT_EQ(planner::unknownCellPolicyFromName(planner::policyName(p)), p);
  }
  for (const auto p : {planner::NovelCellPolicy::kAsUnknown, planner::NovelCellPolicy::kTrust}) {
    EXPECT_EQ(*novelCellsOf(protoNovelCells(p)), p);
    EXPECT_EQ(planner::novelCellPolicyFromName(planner::policyName(p)), p);
  }
  EXPECT_EQ(unknownCellsOf(static_cast<v1::UnknownCellPolicy>(7)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A model's card says what its network reads, as its bundle does.
TEST(ModelCard, CarriesTheSpecAndItsFrontEnd) {
  classifier::BundleInfo info;
  info.model_id = "m1";
  info.spec.architecture = "cnn";
  info.spec.front_end = "raw+spectrogram";
  info.spec.inference_precision = "fp32";
  info.class_names = {"firm", "soft"};
  v1::ModelInfo m;
  modelToProto("site-a", info, 3, &m);
  EXPECT_EQ(m.name(), "site-a");
  EXPECT_EQ(m.generation(), 3u);
  EXPECT_EQ(m.architecture(), "cnn");
  EXPECT_EQ(m.front_end(), "raw+spectrogram");
  EXPECT_EQ(m.class_names_size(), 2);
  EXPECT_EQ(m.member_front_ends_size(), 0);
  info.spec.front_end = "raw";
  modelToProto("site-a", info, 3, &m);
  EXPECT_EQ(m.front_end(), "raw");
  v1::ModelInfo mixed;
  info.spec.uq_method = "ensemble";
  info.spec.ensemble_members = 2;
  info.spec.member_front_ends = {"raw", "raw+spectrogram"};
  modelToProto("site-a", info, 3, &mixed);
  ASSERT_EQ(mixed.member_front_ends_size(), 2);
  EXPECT_EQ(mixed.member_front_ends(1), "raw+spectrogram");
}

// The card's metrics are the bundle's measured figures; one that was not measured (a test
// part with no error to rank leaves its AUROC NaN) is absent, not NaN on the wire.
TEST(ModelCard, LeavesOutFiguresThatWereNotMeasured) {
  classifier::BundleInfo info;
  info.model_id = "m1";
  info.provenance.test.accuracy = 1.0;
  info.provenance.test.auroc_error_entropy = std::nan("");
  info.provenance.test.auroc_error_mutual_information = std::nan("");
  v1::ModelInfo m;
  modelToProto("site-a", info, 1, &m);
  ASSERT_TRUE(m.metrics().contains("test_accuracy"));
  EXPECT_DOUBLE_EQ(m.metrics().at("test_accuracy"), 1.0);
  EXPECT_FALSE(m.metrics().contains("test_auroc_error_entropy"));
  EXPECT_FALSE(m.metrics().contains("test_auroc_error_mutual_information"));
  for (const auto& [k, v] : m.metrics()) EXPECT_FALSE(std::isnan(v)) << k;
}

TEST(Pricing, RoundTripsThroughExportMetadataExactly) {
  v1::RoutePricing pricing;
  pricing.set_risk_weight(2.0 / 3);  // not a short decimal: the metadata must keep every bit
  pricing.set_cvar_alpha(0.2);
  pricing.set_unknown_cells(v1::UNKNOWN_CELL_POLICY_FORBIDDEN);
  pricing.set_novel_cells(v1::NOVEL_CELL_POLICY_TRUST);
  auto options = costOptionsOf(pricing);
  ASSERT_TRUE(options.ok()) << options.status();
  // Unknown cells are forbidden here, so the uniform map is all obstacle: NaN in the band.
  auto field = planner::CostField::build(emptyMap(), *options);
  ASSERT_TRUE(field.ok()) << field.status();
  const auto extras = pricingExtras(*field);
  ASSERT_EQ(extras.bands.size(), 1u);
  EXPECT_EQ(extras.bands[0].name, "planner_cost_per_m");
  EXPECT_TRUE(extras.bands[0].values.array().isNaN().all());

  auto back = pricingOfExport(extras.metadata);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_TRUE(back->has_value());
  EXPECT_EQ((*back)->risk_weight, 2.0 / 3);
  EXPECT_EQ((*back)->cvar_alpha, 0.2);
  EXPECT_EQ((*back)->unknown_cells, planner::UnknownCellPolicy::kForbidden);
  EXPECT_EQ((*back)->novel_cells, planner::NovelCellPolicy::kTrust);
  EXPECT_EQ((*back)->novelty_share, options->novelty_share);

  // With the prior policy the band is the field's own 1 + cost.
  pricing.set_unknown_cells(v1::UNKNOWN_CELL_POLICY_PRIOR);
  auto priced = planner::CostField::build(emptyMap(), *costOptionsOf(pricing));
  ASSERT_TRUE(priced.ok());
  const auto band = pricingExtras(*priced).bands[0].values;
  EXPECT_NEAR(band(3, 4), 1 + priced->cellCost({3, 4}), 1e-6);
}

TEST(Pricing, AnExportWithoutItHasNoneAndAMalformedOneNamesTheItem) {
  auto none = pricingOfExport({{"REGOLITH_CLASSES", "firm,soft"}});
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());

  std::map<std::string, std::string> metadata = {{"REGOLITH_PLANNER_RISK_WEIGHT", "2"},
                                                 {"REGOLITH_PLANNER_CVAR_ALPHA", "zero"},
                                                 {"REGOLITH_PLANNER_NOVELTY_SHARE", "0.5"},
                                                 {"REGOLITH_PLANNER_UNKNOWN_CELLS", "prior"},
                                                 {"REGOLITH_PLANNER_NOVEL_CELLS", "unknown"}};
  auto bad = pricingOfExport(metadata);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("REGOLITH_PLANNER_CVAR_ALPHA"), std::string::npos);
  metadata["REGOLITH_PLANNER_CVAR_ALPHA"] = "0";
  metadata["REGOLITH_PLANNER_UNKNOWN_CELLS"] = "maybe";
  bad = pricingOfExport(metadata);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("REGOLITH_PLANNER_UNKNOWN_CELLS"), std::string::npos);
  metadata["REGOLITH_PLANNER_UNKNOWN_CELLS"] = "prior";
  EXPECT_TRUE(pricingOfExport(metadata).ok());
}

}  // namespace
}  // namespace regolith::api
