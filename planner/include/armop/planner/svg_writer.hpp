#pragma once
// Writing SVG, the other direction of svg.hpp: numbers as SVG writes them, XML-escaped text, base64
// for embedded images, and a writer of elements whose coordinates are world metres, placed
// through a drawing mapping run backwards. The drawing template (armop template) is written with
// it, so a stroke drawn on the template is read back (parse_svg) where it was drawn.
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/types.hpp"
#include "armop/planner/svg.hpp"

namespace armop::planner {

/// Up to 3 decimals, trailing zeros dropped, never "-0".
std::string svg_number(double v);
/// Text or an attribute value (in double quotes) for XML 1.0; control characters it forbids are
/// dropped.
std::string xml_escaped(std::string_view text);
std::string base64(std::string_view bytes);

/// A drawing mapping run backwards, to place world things in a document whose own user unit is
/// `unit` metres (a template's width/height in mm equal to its viewBox size: 1e-3).
struct SvgUserMapping {
  DrawingMapping drawing;
  double unit;
  double scale;  ///< metres per user unit, the same on both axes

  SvgUserMapping(const DrawingMapping& d, double document_unit)
      : drawing(d),
        unit(document_unit),
        scale(drawing.metres_per_unit(Vec2::Constant(document_unit)).x()) {}
  Vec2 user(const Vec2& world) const { return drawing.to_drawing(world, Vec2::Constant(unit)); }
  double length(double metres) const { return metres / scale; }
  std::string point(const Vec2& world) const {
    const Vec2 u = user(world);
    return svg_number(u.x()) + "," + svg_number(u.y());
  }
};

/// Appends SVG elements; coordinates are world metres, converted on the way out.
class SvgWriter {
 public:
  explicit SvgWriter(const SvgUserMapping& m) : m_(m) {}

  void raw(std::string_view text) { out_ += text; }

  // Locked, and marked for the importer: template content is never a candidate path.
  void open_template_layer(const std::string& id, const std::string& label) {
    out_ += "  <g id=\"" + id + "\" inkscape:groupmode=\"layer\" inkscape:label=\"" +
            xml_escaped(label) + "\" sodipodi:insensitive=\"true\" armop:role=\"template\">\n";
  }
  void close_layer() { out_ += "  </g>\n"; }

  // A dense polyline, closed if `closed`.
  void polyline(const std::vector<Vec2>& points, bool closed, const std::string& style,
                const std::string& id = {}, const std::string& label = {}) {
    if (points.size() < 2) return;
    std::string d = "M ";
    d += m_.point(points.front());
    for (std::size_t i = 1; i < points.size(); ++i) (d += ' ') += m_.point(points[i]);
    if (closed) d += " Z";
    path(d, style, id, label);
  }

  void line(const Vec2& a, const Vec2& b, const std::string& style) {
    const Vec2 ua = m_.user(a), ub = m_.user(b);
    out_ += "    <line x1=\"" + svg_number(ua.x()) + "\" y1=\"" + svg_number(ua.y()) + "\" x2=\"" +
            svg_number(ub.x()) + "\" y2=\"" + svg_number(ub.y()) + "\" style=\"" + style + "\"/>\n";
  }

  void circle(const Vec2& centre, double radius, const std::string& style,
              const std::string& label = {}) {
    const Vec2 c = m_.user(centre);
    out_ += "    <circle cx=\"" + svg_number(c.x()) + "\" cy=\"" + svg_number(c.y()) + "\" r=\"" +
            svg_number(m_.length(radius)) + "\" style=\"" + style + "\"" + label_attribute(label) +
            "/>\n";
  }

  // `corner` is the top-left in the drawing (max world y).
  void rect(const Vec2& corner, double width, double height, const std::string& style) {
    const Vec2 c = m_.user(corner);
    out_ += "    <rect x=\"" + svg_number(c.x()) + "\" y=\"" + svg_number(c.y()) + "\" width=\"" +
            svg_number(m_.length(width)) + "\" height=\"" + svg_number(m_.length(height)) +
            "\" style=\"" + style + "\"/>\n";
  }

  void path(const std::string& d, const std::string& style, const std::string& id = {},
            const std::string& label = {}) {
    out_ += "    <path";
    if (!id.empty()) out_ += " id=\"" + id + "\"";
    out_ += label_attribute(label) + " style=\"" + style + "\" d=\"" + d + "\"/>\n";
  }

  // anchor: start, middle or end.
  void text(const Vec2& at, const std::string& content, double size, const char* anchor = "start",
            const std::string& fill = "#333333") {
    const Vec2 u = m_.user(at);
    out_ += "    <text x=\"" + svg_number(u.x()) + "\" y=\"" + svg_number(u.y()) +
            "\" style=\"font-family:sans-serif;font-size:" + svg_number(m_.length(size)) +
            "px;text-anchor:" + anchor + ";fill:" + fill + "\">" + xml_escaped(content) +
            "</text>\n";
  }

  // A circle as two arcs, for an even-odd annulus in one path.
  std::string circle_data(const Vec2& centre, double radius) const {
    const Vec2 c = m_.user(centre);
    const std::string r = svg_number(m_.length(radius));
    const std::string right = svg_number(c.x() + m_.length(radius)) + "," + svg_number(c.y());
    const std::string left = svg_number(c.x() - m_.length(radius)) + "," + svg_number(c.y());
    return "M " + right + " A " + r + " " + r + " 0 1 0 " + left + " A " + r + " " + r + " 0 1 0 " +
           right + " Z";
  }

  const SvgUserMapping& mapping() const { return m_; }
  std::string take() { return std::move(out_); }

 private:
  static std::string label_attribute(const std::string& label) {
    return label.empty() ? std::string() : " inkscape:label=\"" + xml_escaped(label) + "\"";
  }

  SvgUserMapping m_;
  std::string out_;
};

}  // namespace armop::planner
