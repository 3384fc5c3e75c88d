#include "TextRaster.h"

#include <ft2build.h>
#include FT_FREETYPE_H

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace regolith::mapping {

struct TextRaster::Face {
  FT_Library library = nullptr;
  FT_Face face = nullptr;
  ~Face() {
    if (face) FT_Done_Face(face);
    if (library) FT_Done_FreeType(library);
  }
};

namespace {

// Code points of UTF-8 text; a malformed byte stands for itself.
std::vector<char32_t> codePoints(const std::string& text) {
  std::vector<char32_t> out;
  for (std::size_t i = 0; i < text.size();) {
    const auto b = static_cast<unsigned char>(text[i]);
    const int extra = b >= 0xF0 ? 3 : b >= 0xE0 ? 2 : b >= 0xC0 ? 1 : 0;
    char32_t cp = extra == 0 ? b : b & (0x3F >> extra);
    bool ok = i + extra < text.size() + (extra == 0 ? 1 : 0);
    for (int k = 1; ok && k <= extra; ++k) {
      const auto c = static_cast<unsigned char>(text[i + k]);
      ok = (c & 0xC0) == 0x80;
      cp = (cp << 6) | (c & 0x3F);
    }
    out.push_back(ok ? cp : b);
    i += ok ? extra + 1 : 1;
  }
  return out;
}

}  // namespace

TextRaster::TextRaster(std::unique_ptr<Face> face, int pixel_size)
    : face_(std::move(face)), pixel_size_(pixel_size) {}
TextRaster::~TextRaster() = default;
TextRaster::TextRaster(TextRaster&&) noexcept = default;
TextRaster& TextRaster::operator=(TextRaster&&) noexcept = default;

absl::StatusOr<TextRaster> TextRaster::open(int pixel_size, const std::string& font) {
  auto face = std::make_unique<Face>();
  if (FT_Init_FreeType(&face->library) != 0)
    return absl::InternalError("FreeType does not initialise");
  if (FT_New_Face(face->library, font.c_str(), 0, &face->face) != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat(font, ": the legend font does not load (install fonts-dejavu-core)"));
  }
  FT_Set_Pixel_Sizes(face->face, 0, static_cast<FT_UInt>(pixel_size));
  return TextRaster(std::move(face), pixel_size);
}

int TextRaster::measure(const std::string& text) const {
  int width = 0;
  for (char32_t cp : codePoints(text)) {
    if (FT_Load_Char(face_->face, cp, FT_LOAD_DEFAULT) == 0)
      width += static_cast<int>(face_->face->glyph->advance.x >> 6);
  }
  return width;
}

void TextRaster::draw(RgbaImage& image, int x, int baseline, const std::string& text,
                      std::array<std::uint8_t, 3> rgb) const {
  int pen = x;
  for (char32_t cp : codePoints(text)) {
    if (FT_Load_Char(face_->face, cp, FT_LOAD_RENDER) != 0) continue;
    const FT_GlyphSlot g = face_->face->glyph;
    const FT_Bitmap& bitmap = g->bitmap;
    for (unsigned r = 0; r < bitmap.rows; ++r) {
      const int y = baseline - g->bitmap_top + static_cast<int>(r);
      if (y < 0 || y >= image.height) continue;
      for (unsigned c = 0; c < bitmap.width; ++c) {
        const int px = pen + g->bitmap_left + static_cast<int>(c);
        if (px < 0 || px >= image.width) continue;
        const float a = bitmap.buffer[r * static_cast<unsigned>(bitmap.pitch) + c] / 255.f;
        if (a <= 0) continue;
        std::uint8_t* p = &image.pixels[(static_cast<std::size_t>(y) * image.width + px) * 4];
        for (int ch = 0; ch < 3; ++ch)
          p[ch] = static_cast<std::uint8_t>(p[ch] * (1 - a) + rgb[ch] * a + 0.5f);
        p[3] = std::max<std::uint8_t>(p[3], static_cast<std::uint8_t>(255 * a));
      }
    }
    pen += static_cast<int>(g->advance.x >> 6);
  }
}

}  // namespace regolith::mapping
