// The aligner's time arithmetic: samples with arbitrary int64 timestamps pushed into a
// two-stream StreamAligner. Each record of the input is 1 byte (stream) + 8 bytes (time, little
// endian). Before every drain the harness asks framesUntil() what it would emit, as the server
// does, drains only a bounded number, and checks that the prediction is exact and that frame
// times rise by exactly one period without wrapping round.
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "regolith/telemetry/StreamAligner.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using regolith::telemetry::StreamAligner;
  using regolith::telemetry::Timestamp;
  if (size < 1) return 0;
  const double rate_hz = 1 + data[0] % 200;  // 1-200 Hz
  ++data, --size;
  StreamAligner aligner({1, 2}, rate_hz);
  const Timestamp period = static_cast<Timestamp>(1e9 / rate_hz + 0.5);
  Timestamp first[2] = {0, 0}, last[2] = {0, 0};
  bool seen[2] = {false, false};
  std::vector<Timestamp> times;
  std::vector<float> frames;
  Timestamp previous_frame = 0;
  bool any_frame = false;
  while (size >= 9) {
    const std::size_t stream = data[0] & 1;
    std::int64_t t = 0;
    std::memcpy(&t, data + 1, 8);
    data += 9, size -= 9;
    const float v[2] = {1.f, 2.f};
    if (!aligner.push(stream, t, v).ok()) continue;  // time not increasing: refused, as it must
    if (!seen[stream]) first[stream] = t;
    seen[stream] = true;
    last[stream] = t;
    if (!seen[0] || !seen[1]) continue;
    const Timestamp start = std::max(first[0], first[1]);
    const Timestamp end = std::min(last[0], last[1]);
    const std::uint64_t predicted = aligner.framesUntil(start, end);
    if (predicted > 100000) return 0;  // the server refuses such a chunk before draining
    times.clear();
    frames.clear();
    aligner.drain(times, frames);
    if (times.size() != predicted) __builtin_trap();
    for (const Timestamp f : times) {
      if (any_frame && f - previous_frame != period) __builtin_trap();  // no wrap, no skip
      if (f > end) __builtin_trap();
      previous_frame = f;
      any_frame = true;
    }
  }
  return 0;
}
