#pragma once
// A minimal SVG plot (axes, bars, lines, points, legend) for the HTML reports; no scripts.
// Internal to regolith_clients.

#include <algorithm>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_format.h"

namespace regolith::clients::svg {

inline constexpr int kPlotW = 420, kPlotH = 300, kPad = 45;

inline std::string escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// An SVG plot frame with axes [x0, x1] x [y0, y1]; maps data to pixels.
struct Plot {
  double x0, x1, y0, y1;
  std::ostringstream svg;
  Plot(double x0, double x1, double y0, double y1, const std::string& xlabel,
       const std::string& ylabel)
      : x0(x0), x1(x1), y0(y0), y1(y1) {
    svg << absl::StrFormat(
        "<svg width=\"%d\" height=\"%d\" xmlns=\"http://www.w3.org/2000/svg\" "
        "font-family=\"sans-serif\" font-size=\"11\">",
        kPlotW, kPlotH);
    svg << absl::StrFormat(
        "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" stroke=\"#444\"/>", kPad,
        10, kPlotW - kPad - 10, kPlotH - kPad - 10);
    for (int i = 0; i <= 4; ++i) {
      const double xv = x0 + (x1 - x0) * i / 4, yv = y0 + (y1 - y0) * i / 4;
      svg << absl::StrFormat("<text x=\"%.1f\" y=\"%d\" text-anchor=\"middle\">%.2g</text>", px(xv),
                             kPlotH - kPad + 14, xv);
      svg << absl::StrFormat("<text x=\"%d\" y=\"%.1f\" text-anchor=\"end\">%.2g</text>", kPad - 4,
                             py(yv) + 4, yv);
    }
    svg << absl::StrFormat("<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">%s</text>",
                           (kPlotW + kPad) / 2, kPlotH - 8, escape(xlabel));
    svg << absl::StrFormat(
        "<text transform=\"translate(12 %d) rotate(-90)\" text-anchor=\"middle\">%s</text>",
        kPlotH / 2, escape(ylabel));
  }
  double px(double x) const { return kPad + (x - x0) / (x1 - x0) * (kPlotW - kPad - 10); }
  double py(double y) const { return 10 + (y1 - y) / (y1 - y0) * (kPlotH - kPad - 10); }
  void bar(double xa, double xb, double h, const std::string& fill, double opacity = 1) {
    svg << absl::StrFormat(
        "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"%s\" "
        "fill-opacity=\"%.2f\"/>",
        px(xa), py(h), std::max(0.0, px(xb) - px(xa) - 1), py(y0) - py(h), fill, opacity);
  }
  void polyline(const std::vector<std::pair<double, double>>& pts, const std::string& stroke,
                const std::string& dash = "") {
    svg << "<polyline fill=\"none\" stroke=\"" << stroke << "\" stroke-width=\"2\"";
    if (!dash.empty()) svg << " stroke-dasharray=\"" << dash << "\"";
    svg << " points=\"";
    for (const auto& [x, y] : pts) svg << absl::StrFormat("%.1f,%.1f ", px(x), py(y));
    svg << "\"/>";
  }
  void point(double x, double y, const std::string& fill, const std::string& title = "") {
    svg << absl::StrFormat(
        "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"3.5\" fill=\"%s\" fill-opacity=\"0.75\">", px(x),
        py(y), fill);
    if (!title.empty()) svg << "<title>" << escape(title) << "</title>";
    svg << "</circle>";
  }
  void text(double x, double y, const std::string& t) {
    svg << absl::StrFormat("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%s</text>", px(x),
                           py(y), escape(t));
  }
  void legend(int row, const std::string& color, const std::string& text) {
    svg << absl::StrFormat(
        "<rect x=\"%d\" y=\"%d\" width=\"10\" height=\"10\" fill=\"%s\"/><text x=\"%d\" "
        "y=\"%d\">%s</text>",
        kPad + 8, 16 + row * 14, color, kPad + 22, 25 + row * 14, escape(text));
  }
  std::string done() {
    svg << "</svg>";
    return svg.str();
  }
};

}  // namespace regolith::clients::svg
