#include "regolith/clients/Duration.h"

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace regolith::clients {

absl::StatusOr<double> parseDuration(const std::string& text, const std::string& flag) {
  const auto bad = [&] {
    return absl::InvalidArgumentError(
        absl::StrCat(flag, ": '", text, "' is not a duration such as 20m, 90s, 1.5h or 1h30m"));
  };
  double total = 0, number = 0;
  std::string digits;
  bool any = false;
  for (std::size_t i = 0; i <= text.size(); ++i) {
    const char ch = i < text.size() ? text[i] : '\0';
    if ((ch >= '0' && ch <= '9') || ch == '.') {
      digits += ch;
      continue;
    }
    if (digits.empty()) {
      if (ch == '\0' && any) break;
      return bad();
    }
    if (ch == '\0' && any) return bad();  // "1h30": a bare number only stands alone
    if (!absl::SimpleAtod(digits, &number) || !std::isfinite(number)) return bad();
    const double unit = ch == 'h' ? 3600 : ch == 'm' ? 60 : (ch == 's' || ch == '\0') ? 1 : -1;
    if (unit < 0) return bad();
    total += number * unit;
    digits.clear();
    any = true;
    if (ch == '\0') break;
  }
  if (!(total > 0)) return bad();
  return total;
}

}  // namespace regolith::clients
