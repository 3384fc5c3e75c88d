#pragma once
// Text drawn into an RGBA raster with FreeType (libfreetype-dev) and the DejaVu Sans font
// (fonts-dejavu-core), for the labels of the PNG previews' legend strips. Anti-aliased glyphs
// are blended over what is already there. UTF-8 text; a code point the font lacks draws its
// box glyph.

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::mapping {

// Where the font is expected; FailedPrecondition from TextRaster::open when it is not there.
inline constexpr const char* kLegendFont = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

// An RGBA image, row-major, 4 bytes per pixel.
struct RgbaImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> pixels;
};

class TextRaster {
 public:
  static absl::StatusOr<TextRaster> open(int pixel_size, const std::string& font = kLegendFont);
  ~TextRaster();
  TextRaster(TextRaster&&) noexcept;
  TextRaster& operator=(TextRaster&&) noexcept;

  // Width of `text` in pixels.
  int measure(const std::string& text) const;
  // Draws `text` with its left end at `x` and its baseline at row `baseline`; clipped.
  void draw(RgbaImage& image, int x, int baseline, const std::string& text,
            std::array<std::uint8_t, 3> rgb) const;
  int pixelSize() const { return pixel_size_; }

 private:
  struct Face;
  TextRaster(std::unique_ptr<Face> face, int pixel_size);
  std::unique_ptr<Face> face_;
  int pixel_size_;
};

}  // namespace regolith::mapping
