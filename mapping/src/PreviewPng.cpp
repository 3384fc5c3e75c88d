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
#include "TextRaster.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {

namespace {

// The legend under the map: a strip of swatches or the ramp, then a row of labels [px].
constexpr int kLegendGap = 4, kStripHeight = 22, kLabelRow = 18;
constexpr int kLegendHeight = kStripHeight + kLabelRow;
constexpr int kMinWidth = 512, kMaxScale = 16;     // upscaling: at least 512 px wide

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

// The observed part of `range`, with a margin of a tenth of its size (at least 4 cells) on
// every side, clipped to `range`; all of `range` when nothing in it is observed.
CellRange cropToData(const MapSnapshot& snapshot, const CellRange& range) {
  int r0 = INT32_MAX, r1 = -1, c0 = INT32_MAX, c1 = -1;
  for (int r = range.row0; r < range.row0 + range.rows; ++r) {
    for (int c = range.column0; c < range.column0 + range.columns; ++c) {
      if (!snapshot.observed({r, c})) continue;
      r0 = std::min(r0, r), r1 = std::max(r1, r), c0 = std::min(c0, c), c1 = std::max(c1, c);
    }
  }
  if (r1 < 0) return range;
  const int margin = std::max(4, std::max(r1 - r0, c1 - c0) / 10);
  CellRange out = range;
  out.row0 = std::max(range.row0, r0 - margin);
  out.column0 = std::max(range.column0, c0 - margin);
  out.rows = std::min(range.row0 + range.rows, r1 + margin + 1) - out.row0;
  out.columns = std::min(range.column0 + range.columns, c1 + margin + 1) - out.column0;
  const auto& g = snapshot.geometry();
  out.geometry = g;
  out.geometry.origin_m = g.origin_m + Position(out.column0, out.row0) * g.resolution_m;
  out.geometry.rows = out.rows, out.geometry.columns = out.columns;
  return out;
}

// A cell's colour: its class, faded towards white with its entropy but never below 40 % of
// the class colour (uncertain cells read paler, never as blank paper); or the ramp.
std::array<std::uint8_t, 3> cellColour(const MapSnapshot& snapshot, const Index& i,
                                       PreviewKind kind, float lo, float hi) {
  if (kind != PreviewKind::kClass) {
    const float v = kind == PreviewKind::kCost ? snapshot.expectedCost(i) : snapshot.entropy(i);
    return ramp((v - lo) / (hi - lo));
  }
  const auto colour = classColour(snapshot.argmax(i));
  const float max_entropy = std::log(static_cast<float>(snapshot.classes()));
  const float strength =
      0.4f + 0.6f * std::clamp(1.f - snapshot.entropy(i) / max_entropy, 0.f, 1.f);
  std::array<std::uint8_t, 3> rgb{};
  for (int ch = 0; ch < 3; ++ch)
    rgb[ch] = static_cast<std::uint8_t>(255 - strength * (255 - colour[ch]));
  return rgb;
}

void setPixel(RgbaImage& image, int r, int c, std::array<std::uint8_t, 3> rgb) {
  std::uint8_t* p = &image.pixels[(static_cast<std::size_t>(r) * image.width + c) * 4];
  p[0] = rgb[0], p[1] = rgb[1], p[2] = rgb[2], p[3] = 255;
}

void fill(RgbaImage& image, int r0, int r1, int c0, int c1, std::array<std::uint8_t, 3> rgb) {
  for (int r = std::max(0, r0); r < std::min(image.height, r1); ++r)
    for (int c = std::max(0, c0); c < std::min(image.width, c1); ++c) setPixel(image, r, c, rgb);
}

// Black text on light colours, white on dark ones.
std::array<std::uint8_t, 3> textOn(std::array<std::uint8_t, 3> rgb) {
  const double luminance = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2];
  if (luminance > 140) return {20, 20, 20};
  return {255, 255, 255};
}

// Round tick values from lo to hi: steps of 1, 2, 2.5 or 5 times a power of ten, at most 5.
std::vector<double> legendTicks(double lo, double hi) {
  const double raw = (hi - lo) / 4;
  if (!(raw > 0)) return {lo};
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = 10 * magnitude;
  for (double m : {1.0, 2.0, 2.5, 5.0}) {
    if (m * magnitude >= raw) {
      step = m * magnitude;
      break;
    }
  }
  std::vector<double> ticks;
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step)
    ticks.push_back(v);
  return ticks;
}

// The strip under the map, with its words: class swatches named inside, or the colour ramp
// with its quantity inside and round ticks under it.
absl::Status drawLegend(RgbaImage& image, int top, const MapSnapshot& snapshot, PreviewKind kind,
                        float lo, float hi) {
  auto text = TextRaster::open(13);
  if (!text.ok()) return text.status();
  const int width = image.width, K = snapshot.classes();
  const int strip_bottom = top + kStripHeight, baseline = top + kStripHeight / 2 + 5;
  const std::array<std::uint8_t, 3> ink{40, 40, 40};
  if (kind == PreviewKind::kClass) {
    for (int k = 0; k < K; ++k) {
      const int c0 = k * width / K, c1 = (k + 1) * width / K;
      const auto rgb = classColour(k);
      fill(image, top, strip_bottom, c0, c1, rgb);
      const std::string& name = snapshot.catalogue().classes()[k].name;
      text->draw(image, (c0 + c1 - text->measure(name)) / 2, baseline, name, textOn(rgb));
    }
    fill(image, strip_bottom, image.height, 0, width, {255, 255, 255});
    text->draw(image, 4, image.height - 4, "paler: less certain (40 % at full entropy)", ink);
    return absl::OkStatus();
  }
  for (int c = 0; c < width; ++c)
    fill(image, top, strip_bottom, c, c + 1, ramp(static_cast<float>(c) / std::max(1, width - 1)));
  const std::string title = kind == PreviewKind::kCost ? "expected cost" : "entropy [nats]";
  text->draw(image, 6, baseline, title, {255, 255, 255});
  fill(image, strip_bottom, image.height, 0, width, {255, 255, 255});
  for (double v : legendTicks(lo, hi)) {
    const int x = static_cast<int>(std::lround((v - lo) / (hi - lo) * (width - 1)));
    fill(image, strip_bottom, strip_bottom + 4, x, x + 1, ink);
    const std::string label = absl::StrFormat("%g", v);
    const int w = text->measure(label);
    text->draw(image, std::clamp(x - w / 2, 0, width - w), image.height - 3, label, ink);
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status writePreviewPng(const std::string& path, const MapSnapshot& snapshot,
                             const Region& region, PreviewKind kind) {
  gdal::registerDrivers();
  auto asked = cellsIn(snapshot.geometry(), region);
  if (!asked.ok()) return asked.status();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* png = GetGDALDriverManager()->GetDriverByName("PNG");
  if (!mem || !png) return absl::InternalError("GDAL lacks the MEM or PNG driver");
  const CellRange range = cropToData(snapshot, *asked);
  const int K = snapshot.classes();
  float max_cost = 0;
  for (const auto& c : snapshot.catalogue().classes())
    max_cost = std::max(max_cost, static_cast<float>(c.cost));
  const float lo = 0, hi = kind == PreviewKind::kEntropy ? std::log(static_cast<float>(K))
                                                         : std::max(max_cost, 1e-6f);
  // Upscaled so that the picture is at least kMinWidth pixels wide: a track one or two cells
  // wide stays visible. Each cell is a square of `scale` pixels.
  const int scale = std::clamp((kMinWidth + range.columns - 1) / range.columns, 1, kMaxScale);
  const int width = range.columns * scale, map_rows = range.rows * scale;
  const int height = map_rows + kLegendGap + kLegendHeight;
  RgbaImage image{width, height, std::vector<std::uint8_t>(static_cast<std::size_t>(width) * height * 4, 0)};
  const auto put = [&](int r, int c, std::array<std::uint8_t, 3> rgb) { setPixel(image, r, c, rgb); };
  for (int r = 0; r < range.rows; ++r) {
    for (int c = 0; c < range.columns; ++c) {
      const Index i{range.row0 + range.rows - 1 - r, range.column0 + c};  // north-up
      if (!snapshot.observed(i)) continue;                                // transparent
      const auto rgb = cellColour(snapshot, i, kind, lo, hi);
      for (int dr = 0; dr < scale; ++dr) {
        for (int dc = 0; dc < scale; ++dc) put(r * scale + dr, c * scale + dc, rgb);
      }
    }
  }
  // Legend strip under the map: one swatch per class, or the colour ramp from lo to hi.
  const auto& g = range.geometry;
  nlohmann::json legend = {
      {"image_rows_map", map_rows},
      {"legend_rows", {map_rows + kLegendGap, height}},
      {"pixels_per_cell", scale},
      {"extent_m", {g.origin_m.x(), g.origin_m.y(), g.max_m().x(), g.max_m().y()}},
      {"cropped_to_observed", range.rows != asked->rows || range.columns != asked->columns}};
  if (auto drawn = drawLegend(image, map_rows + kLegendGap, snapshot, kind, lo, hi); !drawn.ok())
    return drawn;
  const std::string text = describeLegend(snapshot, kind, lo, hi, legend);
  gdal::DatasetPtr ds(mem->Create("", width, height, 4, GDT_Byte, nullptr));
  if (ds->RasterIO(GF_Write, 0, 0, width, height, image.pixels.data(), width, height, GDT_Byte, 4, nullptr,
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
