#pragma once
// The frame of every HTML report (eval, tune-report): a header naming what was evaluated, on
// which dataset and when, the body, and charts drawn by the bundled Chart.js script
// (web/src/report.js), inlined so that the file opens offline and on its own. Charts are
// declared as data (ChartSpec JSON: kind reliability | lines | bars | scatter, see report.js);
// the body places each with chartFigure().

#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::clients {

// Where the built page and report script live: $REGOLITH_WEB_DIR, else the build's web/.
std::string webAssetsDir();

struct ReportPage {
  std::string title;
  std::vector<std::pair<std::string, std::string>> facts;  // header lines: dataset, date, ...
  std::string body_html;
  nlohmann::json charts = nlohmann::json::array();  // each with a unique "id"
};

// <figure> holding the canvas chart `id` draws into, with its caption (HTML).
std::string chartFigure(const std::string& id, const std::string& caption_html, bool wide = false);
std::string htmlEscape(const std::string& text);
// The current UTC time, ISO 8601 to the second.
std::string utcNow();

// NotFound when the chart script is not built (web/ with scripts/setup.sh and make).
absl::StatusOr<std::string> renderReport(const ReportPage& page);
// Writes a report file; PermissionDenied naming it when it cannot.
absl::Status writeText(const std::string& path, const std::string& text);

}  // namespace regolith::clients
