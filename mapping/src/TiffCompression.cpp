// GeoTIFF compression: codec names, levels and the GDAL creation options they become.
#include <cpl_string.h>

#include <string>

#include "GdalSupport.h"
#include "absl/strings/str_cat.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {

namespace {

int maxLevel(TiffCompression compression) {
  return compression == TiffCompression::kDeflate ? 12
         : compression == TiffCompression::kZstd  ? 22
                                                  : 0;
}

}  // namespace

// GDAL creation options for the codec and its level (the GTiff driver names the level ZLEVEL or
// ZSTD_LEVEL, the COG driver LEVEL).
char** gdal::compressionOptions(const GeoTiffOptions& options, bool cog) {
  char** out = nullptr;
  out = CSLSetNameValue(out, "COMPRESS", tiffCompressionName(options.compression).c_str());
  if (maxLevel(options.compression) > 0) {
    const std::string level = std::to_string(options.level == 0 ? 1 : options.level);
    const char* key = cog                                                ? "LEVEL"
                      : options.compression == TiffCompression::kDeflate ? "ZLEVEL"
                                                                         : "ZSTD_LEVEL";
    out = CSLSetNameValue(out, key, level.c_str());
  }
  out = CSLSetNameValue(out, "NUM_THREADS", "ALL_CPUS");  // tiles compress in parallel
  return out;
}

absl::StatusOr<TiffCompression> parseTiffCompression(const std::string& name) {
  if (name == "deflate") return TiffCompression::kDeflate;
  if (name == "zstd") return TiffCompression::kZstd;
  if (name == "lzw") return TiffCompression::kLzw;
  if (name == "none") return TiffCompression::kNone;
  return absl::InvalidArgumentError(
      absl::StrCat("compression '", name, "' is not one of deflate, zstd, lzw, none"));
}

std::string tiffCompressionName(TiffCompression compression) {
  switch (compression) {
    case TiffCompression::kDeflate:
      return "DEFLATE";
    case TiffCompression::kZstd:
      return "ZSTD";
    case TiffCompression::kLzw:
      return "LZW";
    case TiffCompression::kNone:
      return "NONE";
  }
  return "NONE";
}

absl::Status checkGeoTiffOptions(const GeoTiffOptions& options) {
  const int max_level = maxLevel(options.compression);
  if (options.level == 0 || (max_level > 0 && options.level >= 1 && options.level <= max_level)) {
    return absl::OkStatus();
  }
  const std::string codec = tiffCompressionName(options.compression);
  return absl::InvalidArgumentError(
      max_level == 0
          ? absl::StrCat("compression level ", options.level, ": ", codec, " has no levels")
          : absl::StrCat("compression level ", options.level, ": ", codec, " takes 1-", max_level));
}

}  // namespace regolith::mapping
