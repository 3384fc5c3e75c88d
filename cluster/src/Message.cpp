#include "regolith/cluster/Message.h"

#include <cstdint>

#include "absl/strings/str_cat.h"

namespace regolith::cluster {
namespace {

constexpr std::string_view kMagic = "RGM1";

void putLength(std::string& out, std::uint64_t n) {
  for (int b = 0; b < 8; ++b) out.push_back(static_cast<char>((n >> (8 * b)) & 0xff));
}

bool takeLength(std::string_view& in, std::uint64_t& n) {
  if (in.size() < 8) return false;
  n = 0;
  for (int b = 0; b < 8; ++b) n |= std::uint64_t(static_cast<unsigned char>(in[b])) << (8 * b);
  in.remove_prefix(8);
  return true;
}

// Reads a length and the bytes after it; false when the input is cut short.
bool takeChunk(std::string_view& in, std::string_view& chunk) {
  std::uint64_t n = 0;
  if (!takeLength(in, n) || n > in.size()) return false;
  chunk = in.substr(0, n);
  in.remove_prefix(n);
  return true;
}

}  // namespace

std::string encodeMessage(const Message& m) {
  const std::string header = m.header.dump();
  std::size_t size = kMagic.size() + 16 + header.size();
  for (const auto& b : m.blobs) size += 8 + b.size();
  std::string out;
  out.reserve(size);
  out.append(kMagic);
  putLength(out, header.size());
  out.append(header);
  putLength(out, m.blobs.size());
  for (const auto& b : m.blobs) {
    putLength(out, b.size());
    out.append(b);
  }
  return out;
}

absl::StatusOr<Message> decodeMessage(std::string_view in) {
  if (in.substr(0, kMagic.size()) != kMagic)
    return absl::DataLossError("cluster message: no RGM1 frame");
  in.remove_prefix(kMagic.size());
  std::string_view header;
  if (!takeChunk(in, header)) return absl::DataLossError("cluster message: header cut short");
  Message m;
  try {
    m.header = nlohmann::json::parse(header);
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat("cluster message: header: ", e.what()));
  }
  std::uint64_t count = 0;
  if (!takeLength(in, count)) return absl::DataLossError("cluster message: blob count cut short");
  if (count > in.size() / 8) return absl::DataLossError("cluster message: blob count too large");
  for (std::uint64_t i = 0; i < count; ++i) {
    std::string_view blob;
    if (!takeChunk(in, blob)) {
      return absl::DataLossError(absl::StrCat("cluster message: blob ", i, " cut short"));
    }
    m.blobs.emplace_back(blob);
  }
  if (!in.empty()) return absl::DataLossError("cluster message: trailing bytes");
  return m;
}

}  // namespace regolith::cluster
