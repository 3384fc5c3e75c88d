#include "regolith/clients/ReportPage.h"

#include <chrono>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"

namespace regolith::clients {

std::string webAssetsDir() {
  if (const char* dir = std::getenv("REGOLITH_WEB_DIR"); dir && *dir) return dir;
  return REGOLITH_WEB_DIR;
}

std::string htmlEscape(const std::string& text) {
  return absl::StrReplaceAll(
      text, {{"&", "&amp;"}, {"<", "&lt;"}, {">", "&gt;"}, {"\"", "&quot;"}, {"'", "&#39;"}});
}

std::string utcNow() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

std::string chartFigure(const std::string& id, const std::string& caption_html, bool wide) {
  return absl::StrCat("<figure class=\"", wide ? "chart wide" : "chart",
                      "\"><div class=\"canvas\"><canvas data-chart=\"", htmlEscape(id),
                      "\"></canvas></div><figcaption>", caption_html, "</figcaption></figure>");
}

absl::StatusOr<std::string> renderReport(const ReportPage& page) {
  const std::string script_path = webAssetsDir() + "/report.js";
  std::ifstream in(script_path);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(
        script_path, ": the reports' chart script is not built (scripts/setup.sh, then make)"));
  }
  std::stringstream script;
  script << in.rdbuf();
  // Inside <script>, only "</" could end the element early: JSON and the bundle escape it.
  const auto inline_safe = [](const std::string& text) {
    return absl::StrReplaceAll(text, {{"</", "<\\/"}});
  };
  std::ostringstream h;
  h << "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" "
       "content=\"width=device-width, initial-scale=1\"><title>"
    << htmlEscape(page.title)
    << "</title><style>body{font:15px/1.4 system-ui,sans-serif;margin:1.5em auto;max-width:1400px;"
       "padding:0 1.5em;color:#1b1b1b}table{border-collapse:collapse;margin:1em 0;font-size:92%}"
       "td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}td.l,th.l{text-align:left}"
       ".cm td{text-align:center;min-width:5em}.facts{color:#444}.facts b{color:#111}"
       ".charts{display:flex;flex-wrap:wrap;gap:1.5em}figure.chart{margin:0;flex:1 1 640px;"
       "max-width:100%}figure.wide{flex-basis:100%}.canvas{position:relative;height:420px}"
       "figcaption{font-size:92%;color:#333;margin-top:0.4em}</style></head><body><h1>"
    << htmlEscape(page.title) << "</h1><p class=\"facts\">";
  for (std::size_t i = 0; i < page.facts.size(); ++i) {
    h << (i ? " &middot; " : "") << htmlEscape(page.facts[i].first) << " <b>"
      << htmlEscape(page.facts[i].second) << "</b>";
  }
  h << "</p>" << page.body_html << "<script type=\"application/json\" id=\"regolith-charts\">"
    << inline_safe(page.charts.dump()) << "</script><script>" << inline_safe(script.str())
    << "</script></body></html>\n";
  return h.str();
}

absl::Status writeText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  out.close();
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write"));
  return absl::OkStatus();
}

}  // namespace regolith::clients
