// PNG previews of a snapshot (class, cost, entropy) with a legend strip and a .legend.json.
#include <cpl_string.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>

#include "GdalSupport.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {

namespace {

constexpr int kLegendGap = 4, kLegendHeight = 20;

// The legend in words (the PNG's REGOLITH_LEGEND item) and in `legend` (the .legend.json).
std::string describeLegend(const MapSnapshot& snapshot, PreviewKind kind, float lo, float hi,
                           nlohmann::json& legend) {
  const int K = snapshot.classes();
  std::string text;
  if (kind == PreviewKind::kClass) {
    legend["kind"] = "class";
    legend["note"] = "swatches left to right; colours fade to white with the cell's entropy";
    for (int k = 0; k < K; ++k) {
      const auto rgb = classColour(k);
      legend["classes"].push_back(
          {{"name", snapshot.catalogue().classes()[k].name}, {"rgb", {rgb[0], rgb[1], rgb[2]}}});
      absl::StrAppend(&text, k ? ", " : "", snapshot.catalogue().classes()[k].name,
                      absl::StrFormat(" #%02x%02x%02x", rgb[0], rgb[1], rgb[2]));
    }
  } else {
    legend["kind"] = kind == PreviewKind::kCost ? "cost" : "entropy";
    legend["ramp"] = {{"min", lo},
                      {"max", hi},
                      {"unit", kind == PreviewKind::kCost ? "" : "nats"},
                      {"left_to_right", "dark blue (min) to yellow (max)"}};
    text = absl::StrFormat("%s from %.3g (left, dark blue) to %.3g (right, yellow)%s",
                           kind == PreviewKind::kCost ? "expected cost" : "entropy", lo, hi,
                           kind == PreviewKind::kEntropy ? " nats" : "");
  }
  return text;
}

}  // namespace

absl::Status writePreviewPng(const std::string& path, const MapSnapshot& snapshot,
                             const Region& region, PreviewKind kind) {
  gdal::registerDrivers();
  auto range = cellsIn(snapshot.geometry(), region);
  if (!range.ok()) return range.status();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* png = GetGDALDriverManager()->GetDriverByName("PNG");
  if (!mem || !png) return absl::InternalError("GDAL lacks the MEM or PNG driver");
  const int K = snapshot.classes();
  const float max_entropy = std::log(static_cast<float>(K));
  float max_cost = 0;
  for (const auto& c : snapshot.catalogue().classes())
    max_cost = std::max(max_cost, static_cast<float>(c.cost));
  const float lo = 0, hi = kind == PreviewKind::kEntropy ? max_entropy : std::max(max_cost, 1e-6f);
  const int width = range->columns, map_rows = range->rows;
  const int height = map_rows + kLegendGap + kLegendHeight;
  std::vector<std::uint8_t> rgba(static_cast<std::size_t>(width) * height * 4, 0);
  const auto put = [&](int r, int c, std::array<std::uint8_t, 3> rgb, std::uint8_t a = 255) {
    const std::size_t o = (static_cast<std::size_t>(r) * width + c) * 4;
    rgba[o] = rgb[0], rgba[o + 1] = rgb[1], rgba[o + 2] = rgb[2], rgba[o + 3] = a;
  };
  for (int r = 0; r < map_rows; ++r) {
    for (int c = 0; c < width; ++c) {
      const Index i{range->row0 + map_rows - 1 - r, range->column0 + c};  // north-up
      if (!snapshot.observed(i)) continue;                                // transparent
      if (kind == PreviewKind::kClass) {
        const auto colour = classColour(snapshot.argmax(i));
        // Fade towards white with the cell's entropy so uncertain cells read as pale.
        const float certainty = 1.f - snapshot.entropy(i) / max_entropy;
        std::array<std::uint8_t, 3> rgb{};
        for (int ch = 0; ch < 3; ++ch) {
          rgb[ch] = static_cast<std::uint8_t>(255 - certainty * (255 - colour[ch]));
        }
        put(r, c, rgb);
      } else {
        const float v = kind == PreviewKind::kCost ? snapshot.expectedCost(i) : snapshot.entropy(i);
        put(r, c, ramp((v - lo) / (hi - lo)));
      }
    }
  }
  // Legend strip under the map: one swatch per class, or the colour ramp from lo to hi.
  nlohmann::json legend = {{"image_rows_map", map_rows},
                           {"legend_rows", {map_rows + kLegendGap, height}}};
  for (int r = map_rows + kLegendGap; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      if (kind == PreviewKind::kClass) {
        put(r, c, classColour(std::min(K - 1, c * K / std::max(1, width))));
      } else {
        put(r, c, ramp(static_cast<float>(c) / std::max(1, width - 1)));
      }
    }
  }
  const std::string text = describeLegend(snapshot, kind, lo, hi, legend);
  gdal::DatasetPtr ds(mem->Create("", width, height, 4, GDT_Byte, nullptr));
  if (ds->RasterIO(GF_Write, 0, 0, width, height, rgba.data(), width, height, GDT_Byte, 4, nullptr,
                   4, static_cast<GSpacing>(width) * 4, 1) != CE_None) {
    return absl::InternalError(CPLGetLastErrorMsg());
  }
  ds->SetMetadataItem("REGOLITH_LEGEND", text.c_str());
  char** options = CSLSetNameValue(nullptr, "WRITE_METADATA_AS_TEXT", "YES");
  gdal::DatasetPtr out(png->CreateCopy(path.c_str(), ds.get(), FALSE, options, nullptr, nullptr));
  CSLDestroy(options);
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  std::ofstream(path + ".legend.json") << legend.dump(2) << "\n";
  return absl::OkStatus();
}

}  // namespace regolith::mapping
