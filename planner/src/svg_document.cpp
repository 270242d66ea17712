// SVG documents: XML walk, styling that hides content, basic shapes, the root viewport and the
// mapping to world metres, and path selection.
#include <tinyxml2.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "armop/planner/svg.hpp"
#include "svg_scanner.hpp"

namespace armop::planner {
namespace {

using Eigen::Vector2d;
using svg_detail::NumberStatus;
using svg_detail::Scanner;

constexpr std::size_t kMaxDocumentBytes = 64u << 20;
constexpr double kMetresPerPx = 0.0254 / 96.0;  // CSS reference pixel, 1/96 in
constexpr std::size_t kMaxListedCandidates = 20;

constexpr std::string_view kPrefix = "SVG: ";

// A message that already went through SvgError keeps its text (and location) when rethrown.
std::string decorate(const std::string& message, int line, const std::string& id) {
  if (message.starts_with(kPrefix)) return message;
  std::string out = std::string(kPrefix) + message;
  if (!id.empty() || line > 0) {
    out += " (";
    if (!id.empty()) out += "element '" + id + "'";
    if (!id.empty() && line > 0) out += ", ";
    if (line > 0) out += "line " + std::to_string(line);
    out += ")";
  }
  return out;
}

// The message of an SvgError without its prefix, to add a location to it.
std::string raw(const SvgError& e) {
  std::string_view m = e.what();
  if (m.starts_with(kPrefix)) m.remove_prefix(kPrefix.size());
  return std::string(m);
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && svg_detail::is_wsp(s.front())) s.remove_prefix(1);
  while (!s.empty() && svg_detail::is_wsp(s.back())) s.remove_suffix(1);
  return s;
}

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           auto lower = [](char c) { return c >= 'A' && c <= 'Z' ? char(c - 'A' + 'a') : c; };
           return lower(x) == lower(y);
         });
}

// Tag name without an "svg:" prefix; tinyxml2 does not resolve namespaces, and drawings written
// with a prefixed SVG namespace are otherwise identical.
std::string_view local_name(const tinyxml2::XMLElement& e) {
  std::string_view name = e.Name();
  if (name.starts_with("svg:")) name.remove_prefix(4);
  return name;
}

std::optional<std::string_view> attribute(const tinyxml2::XMLElement& e, const char* name) {
  const char* value = e.Attribute(name);
  if (value == nullptr) return std::nullopt;
  return std::string_view(value);
}

// A CSS declaration from a style attribute; the last one wins, as in CSS.
std::optional<std::string_view> style_declaration(std::string_view style, std::string_view name) {
  std::optional<std::string_view> found;
  while (!style.empty()) {
    const std::size_t end = std::min(style.find(';'), style.size());
    const std::string_view decl = style.substr(0, end);
    style.remove_prefix(std::min(end + 1, style.size()));
    const std::size_t colon = decl.find(':');
    if (colon == std::string_view::npos) continue;
    if (!iequals(trim(decl.substr(0, colon)), name)) continue;
    std::string_view value = trim(decl.substr(colon + 1));
    if (const std::size_t bang = value.find('!'); bang != std::string_view::npos) {
      value = trim(value.substr(0, bang));
    }
    found = value;
  }
  return found;
}

// A presentation property: the style attribute overrides the attribute of the same name.
std::optional<std::string_view> property(const tinyxml2::XMLElement& e, const char* name) {
  if (const auto style = attribute(e, "style")) {
    if (auto v = style_declaration(*style, name)) return v;
  }
  if (auto v = attribute(e, name)) return trim(*v);
  return std::nullopt;
}

bool displayed(const tinyxml2::XMLElement& e) {
  const auto display = property(e, "display");
  return !(display && iequals(*display, "none"));
}

// visibility is inherited and a child may make itself visible again inside a hidden group.
bool visible(const tinyxml2::XMLElement& e, bool parent_visible) {
  const auto v = property(e, "visibility");
  if (!v || iequals(*v, "inherit")) return parent_visible;
  return !(iequals(*v, "hidden") || iequals(*v, "collapse"));
}

std::vector<double> parse_number_list(std::string_view text, const char* what) {
  Scanner s(text);
  std::vector<double> out;
  s.skip_wsp();
  while (!s.at_end()) {
    const auto n = s.number();
    if (n.status != NumberStatus::kOk) {
      throw SvgError(std::string(what) + ": expected a number at offset " +
                     std::to_string(s.pos()) + " (near " + s.context() + ")");
    }
    out.push_back(n.value);
    if (s.skip_comma_wsp() && s.at_end()) throw SvgError(std::string(what) + ": trailing ','");
  }
  return out;
}

struct Length {
  double value;
  std::string_view unit;
};

Length parse_length(std::string_view text, const char* what) {
  text = trim(text);
  Scanner s(text);
  const auto n = s.number();
  if (n.status != NumberStatus::kOk) {
    throw SvgError(std::string(what) + ": '" + std::string(text.substr(0, 32)) +
                   "' is not a length");
  }
  return {n.value, s.rest()};
}

// Metres per unit of an absolute length unit; nullopt for "%" (needs a reference length).
std::optional<double> metres_per_unit(std::string_view unit, const char* what) {
  if (unit.empty() || unit == "px") return kMetresPerPx;
  if (unit == "mm") return 1e-3;
  if (unit == "cm") return 1e-2;
  if (unit == "in") return 0.0254;
  if (unit == "pt") return 0.0254 / 72.0;
  if (unit == "pc") return 0.0254 / 6.0;
  if (unit == "%") return std::nullopt;
  throw SvgError(std::string(what) + ": unsupported unit '" + std::string(unit.substr(0, 16)) +
                 "' (use mm, cm, in, pt, pc, px or none)");
}

// Root viewport and the mapping of root user units onto the page (SVG 1.1 7.7-7.8).
struct PageMapping {
  Vector2d scale;          // metres per user unit on each axis
  Vector2d user_viewport;  // reference size for percentages, in user units
};

enum class Align { kMin, kMid, kMax };

PageMapping page_mapping(const tinyxml2::XMLElement& root) {
  // Percentages and "auto" of the outermost svg refer to a viewer window, not to paper: treat them
  // as absent so that the viewBox size (in px) defines the page.
  auto absolute = [&](const char* name) -> std::optional<double> {
    const auto text = attribute(root, name);
    if (!text || trim(*text) == "auto") return std::nullopt;
    const Length len = parse_length(*text, name);
    const auto per_unit = metres_per_unit(len.unit, name);
    if (!per_unit) return std::nullopt;
    if (len.value <= 0.0) {
      throw SvgError(std::string(name) + " must be > 0, got '" + std::string(*text) + "'");
    }
    return len.value * *per_unit;
  };
  std::optional<double> width = absolute("width");
  std::optional<double> height = absolute("height");

  const auto view_box_text = attribute(root, "viewBox");
  if (!view_box_text) {
    // Without a viewBox the user unit is the px of the viewport (7.3).
    const Vector2d size(width.value_or(0.0) / kMetresPerPx, height.value_or(0.0) / kMetresPerPx);
    return {Vector2d::Constant(kMetresPerPx), size};
  }
  const std::vector<double> vb = parse_number_list(*view_box_text, "viewBox");
  if (vb.size() != 4) {
    throw SvgError("viewBox needs 4 numbers, got " + std::to_string(vb.size()));
  }
  if (vb[2] <= 0.0 || vb[3] <= 0.0) {
    throw SvgError("viewBox width and height must be > 0, got " + std::to_string(vb[2]) + " x " +
                   std::to_string(vb[3]));
  }
  // A missing dimension follows the viewBox's aspect ratio, as for the intrinsic size of an image.
  if (!width && !height) {
    width = vb[2] * kMetresPerPx;
    height = vb[3] * kMetresPerPx;
  } else if (!width) {
    width = *height * vb[2] / vb[3];
  } else if (!height) {
    height = *width * vb[3] / vb[2];
  }

  // The alignment only places the page, which the world mapping does not use (README): it is
  // parsed so that a malformed value is still an error.
  bool none = false;
  bool slice = false;
  if (const auto par = attribute(root, "preserveAspectRatio")) {
    std::vector<std::string_view> words;
    std::string_view rest = trim(*par);
    while (!rest.empty()) {
      std::size_t end = 0;
      while (end < rest.size() && !svg_detail::is_wsp(rest[end])) ++end;
      words.push_back(rest.substr(0, end));
      rest = trim(rest.substr(end));
    }
    if (!words.empty() && words.front() == "defer") words.erase(words.begin());
    auto bad = [&]() {
      return SvgError("preserveAspectRatio: invalid value '" + std::string(par->substr(0, 64)) +
                      "'");
    };
    if (words.empty() || words.size() > 2) throw bad();
    const std::string_view align = words[0];
    if (align == "none") {
      none = true;
    } else {
      auto axis = [&](std::string_view w) {
        if (w == "Min") return Align::kMin;
        if (w == "Mid") return Align::kMid;
        if (w == "Max") return Align::kMax;
        throw bad();
      };
      if (align.size() != 8 || align[0] != 'x' || align[4] != 'Y') throw bad();
      axis(align.substr(1, 3));
      axis(align.substr(5, 3));
    }
    if (words.size() == 2) {
      if (words[1] == "slice") {
        slice = true;
      } else if (words[1] != "meet") {
        throw bad();
      }
    }
  }

  // The scale of 7.8's "equivalent transform" of viewBox + preserveAspectRatio.
  Vector2d scale(*width / vb[2], *height / vb[3]);
  if (!none) scale.setConstant(slice ? scale.maxCoeff() : scale.minCoeff());
  return {scale, Vector2d(vb[2], vb[3])};
}

// Length in the element's user units (1 px = 1 user unit, 7.10). Percentages refer to the root
// viewport: nested viewports are not supported, so the root's is the only one.
double user_length(const tinyxml2::XMLElement& e, const char* name, double fallback,
                   double percent_base) {
  const auto text = attribute(e, name);
  if (!text) return fallback;
  const Length len = parse_length(*text, name);
  const auto per_unit = metres_per_unit(len.unit, name);
  if (!per_unit) return len.value / 100.0 * percent_base;
  return len.value * *per_unit / kMetresPerPx;
}

// Builds one subpath of straight lines and arcs, the outline of a basic shape (SVG 1.1 9.x).
class Outline {
 public:
  explicit Outline(const Vector2d& start) { sub_.start = current_ = start; }
  void line_to(const Vector2d& p) {
    if (p != current_) sub_.segments.push_back(LineSegment{current_, p});
    current_ = p;
  }
  void arc_to(double rx, double ry, const Vector2d& p) {
    append_svg_arc(current_, rx, ry, 0.0, false, true, p, sub_.segments);
    current_ = p;
  }
  Subpath close() {
    line_to(sub_.start);
    sub_.closed = true;
    return std::move(sub_);
  }
  Subpath open() { return std::move(sub_); }

 private:
  Subpath sub_;
  Vector2d current_;
};

struct Geometry {
  std::vector<Subpath> subpaths;
  std::optional<std::string> error;
};

void require_non_negative(double v, const char* name) {
  if (v < 0.0)
    throw SvgError(std::string(name) + " must not be negative, got " + std::to_string(v));
}

struct Viewport {
  double width;
  double height;
  double diagonal;  // sqrt((w² + h²)/2), the percentage base of radii (7.10)
};

Geometry rect_geometry(const tinyxml2::XMLElement& e, const Viewport& vp) {
  const double x = user_length(e, "x", 0.0, vp.width);
  const double y = user_length(e, "y", 0.0, vp.height);
  const double w = user_length(e, "width", 0.0, vp.width);
  const double h = user_length(e, "height", 0.0, vp.height);
  require_non_negative(w, "width");
  require_non_negative(h, "height");
  if (w == 0.0 || h == 0.0) return {};  // zero disables rendering
  auto radius = [&](const char* name, double base) -> std::optional<double> {
    const auto text = attribute(e, name);
    if (!text || trim(*text) == "auto") return std::nullopt;
    const double r = user_length(e, name, 0.0, base);
    require_non_negative(r, name);
    return r;
  };
  // 9.2: a missing radius takes the other's value; both are clamped to half the side.
  const std::optional<double> rx_attr = radius("rx", vp.width);
  const std::optional<double> ry_attr = radius("ry", vp.height);
  const double rx = std::min(rx_attr.value_or(ry_attr.value_or(0.0)), w / 2.0);
  const double ry = std::min(ry_attr.value_or(rx_attr.value_or(0.0)), h / 2.0);
  if (rx == 0.0 || ry == 0.0) {
    Outline o({x, y});
    o.line_to({x + w, y});
    o.line_to({x + w, y + h});
    o.line_to({x, y + h});
    return {{o.close()}, std::nullopt};
  }
  Outline o({x + rx, y});
  o.line_to({x + w - rx, y});
  o.arc_to(rx, ry, {x + w, y + ry});
  o.line_to({x + w, y + h - ry});
  o.arc_to(rx, ry, {x + w - rx, y + h});
  o.line_to({x + rx, y + h});
  o.arc_to(rx, ry, {x, y + h - ry});
  o.line_to({x, y + ry});
  o.arc_to(rx, ry, {x + rx, y});
  return {{o.close()}, std::nullopt};
}

Geometry ellipse_geometry(const Vector2d& c, double rx, double ry) {
  require_non_negative(rx, "rx");
  require_non_negative(ry, "ry");
  if (rx == 0.0 || ry == 0.0) return {};
  // Starts at (cx + rx, cy) and runs in the positive angle direction, as SVG 2 specifies.
  Outline o({c.x() + rx, c.y()});
  o.arc_to(rx, ry, {c.x() - rx, c.y()});
  o.arc_to(rx, ry, {c.x() + rx, c.y()});
  return {{o.close()}, std::nullopt};
}

Geometry points_geometry(const tinyxml2::XMLElement& e, bool closed) {
  const auto text = attribute(e, "points");
  if (!text) return {};
  Geometry g;
  std::vector<double> xy;
  // Like path data, render up to the first error and report it.
  try {
    xy = parse_number_list(*text, "points");
  } catch (const SvgError& error) {
    g.error = raw(error);
    Scanner s(*text);
    s.skip_wsp();
    while (!s.at_end()) {
      const auto n = s.number();
      if (n.status != NumberStatus::kOk) break;
      xy.push_back(n.value);
      s.skip_comma_wsp();
    }
  }
  if (xy.size() % 2 != 0) {
    if (!g.error) g.error = "points: odd number of coordinates (" + std::to_string(xy.size()) + ")";
    xy.pop_back();
  }
  if (xy.size() < 2) return g;
  Outline o({xy[0], xy[1]});
  for (std::size_t i = 2; i + 1 < xy.size(); i += 2) o.line_to({xy[i], xy[i + 1]});
  g.subpaths.push_back(closed && !g.error ? o.close() : o.open());
  return g;
}

// Geometry of a drawable element in its own user units; nullopt if the element is not drawable.
std::optional<Geometry> element_geometry(const tinyxml2::XMLElement& e, std::string_view name,
                                         const Viewport& vp) {
  if (name == "path") {
    const auto d = attribute(e, "d");
    if (!d) return Geometry{};
    PathData data = parse_path_data(*d);
    Geometry g{std::move(data.subpaths), std::nullopt};
    if (data.error) g.error = "path data: " + data.error->message;
    return g;
  }
  if (name == "rect") return rect_geometry(e, vp);
  if (name == "circle") {
    const double r = user_length(e, "r", 0.0, vp.diagonal);
    return ellipse_geometry(
        {user_length(e, "cx", 0.0, vp.width), user_length(e, "cy", 0.0, vp.height)}, r, r);
  }
  if (name == "ellipse") {
    const bool has_rx = attribute(e, "rx") && trim(*attribute(e, "rx")) != "auto";
    const bool has_ry = attribute(e, "ry") && trim(*attribute(e, "ry")) != "auto";
    double rx = has_rx ? user_length(e, "rx", 0.0, vp.width) : 0.0;
    double ry = has_ry ? user_length(e, "ry", 0.0, vp.height) : 0.0;
    // SVG 2: an auto radius takes the other one.
    if (!has_rx) rx = ry;
    if (!has_ry) ry = rx;
    return ellipse_geometry(
        {user_length(e, "cx", 0.0, vp.width), user_length(e, "cy", 0.0, vp.height)}, rx, ry);
  }
  if (name == "line") {
    Outline o({user_length(e, "x1", 0.0, vp.width), user_length(e, "y1", 0.0, vp.height)});
    o.line_to({user_length(e, "x2", 0.0, vp.width), user_length(e, "y2", 0.0, vp.height)});
    return Geometry{{o.open()}, std::nullopt};
  }
  if (name == "polyline") return points_geometry(e, false);
  if (name == "polygon") return points_geometry(e, true);
  return std::nullopt;
}

bool is_container(std::string_view name) { return name == "g" || name == "a" || name == "switch"; }

// The name of the template-role attribute as written in this document, empty if it cannot occur:
// tinyxml2 does not resolve namespaces, so find the prefix the root binds to kArmopNamespace.
std::string template_role_attribute(const tinyxml2::XMLElement& root) {
  bool armop_bound_elsewhere = false;
  for (const tinyxml2::XMLAttribute* a = root.FirstAttribute(); a != nullptr; a = a->Next()) {
    const std::string_view name = a->Name();
    if (!name.starts_with("xmlns:")) continue;
    if (std::string_view(a->Value()) == kArmopNamespace) {
      return std::string(name.substr(6)) + ":role";
    }
    armop_bound_elsewhere = armop_bound_elsewhere || name == "xmlns:armop";
  }
  return armop_bound_elsewhere ? std::string() : std::string("armop:role");
}

class Walker {
 public:
  Walker(SvgDocument& doc, const Viewport& vp, std::string template_role)
      : doc_(doc), vp_(vp), template_role_(std::move(template_role)) {}

  // Group transforms that fail to parse poison only what they contain, so that a bad transform
  // elsewhere in the drawing does not stop the import of a valid path.
  void visit_children(const tinyxml2::XMLElement& parent, const Eigen::Affine2d& ctm,
                      bool parent_visible, const std::optional<std::string>& parent_error) {
    for (const tinyxml2::XMLElement* child = parent.FirstChildElement(); child != nullptr;
         child = child->NextSiblingElement()) {
      const std::string_view name = local_name(*child);
      // Everything else (defs, metadata, image, text, sodipodi:*, use, nested svg ...) is ignored
      // without reading its attributes, which keeps multi-megabyte data: URIs cheap.
      const bool container = is_container(name);
      if (!container && !is_drawable(name)) continue;
      if (!displayed(*child) || is_template(*child)) continue;
      const bool vis = visible(*child, parent_visible);
      Eigen::Affine2d child_ctm = ctm;
      std::optional<std::string> error = parent_error;
      if (const auto t = attribute(*child, "transform"); t && !error) {
        try {
          child_ctm = ctm * parse_transform(*t);
        } catch (const SvgError& e) {
          error = decorate(raw(e), child->GetLineNum(), id_of(*child));
        }
      }
      if (container) {
        visit_children(*child, child_ctm, vis, error);
      } else if (vis) {
        add_drawable(*child, name, child_ctm, error);
      }
    }
  }

 private:
  static bool is_drawable(std::string_view name) {
    static constexpr std::array<std::string_view, 7> kNames{"path", "rect",     "circle", "ellipse",
                                                            "line", "polyline", "polygon"};
    return std::find(kNames.begin(), kNames.end(), name) != kNames.end();
  }

  bool is_template(const tinyxml2::XMLElement& e) const {
    if (template_role_.empty()) return false;
    const auto role = attribute(e, template_role_.c_str());
    return role && trim(*role) == "template";
  }

  static std::string id_of(const tinyxml2::XMLElement& e) {
    return std::string(attribute(e, "id").value_or(""));
  }

  void add_drawable(const tinyxml2::XMLElement& e, std::string_view name,
                    const Eigen::Affine2d& ctm, const std::optional<std::string>& inherited) {
    DrawnPath path;
    path.id = id_of(e);
    path.label = std::string(attribute(e, "inkscape:label").value_or(""));
    path.element = std::string(name);
    path.line = e.GetLineNum();
    Geometry g;
    try {
      if (auto eg = element_geometry(e, name, vp_)) g = std::move(*eg);
    } catch (const SvgError& error) {
      g.error = raw(error);
    }
    if (inherited) {
      path.error = *inherited;
    } else if (g.error) {
      path.error = decorate(*g.error, path.line, path.id);
    }
    const Eigen::Affine2d world = doc_.world_from_user * ctm;
    for (const Subpath& sub : g.subpaths) {
      if (sub.segments.empty()) continue;
      Subpath mapped{world * sub.start, {}, sub.closed};
      mapped.segments.reserve(sub.segments.size());
      for (const Segment& seg : sub.segments) mapped.segments.push_back(transformed(seg, world));
      path.subpaths.push_back(std::move(mapped));
    }
    // An element that draws nothing is no candidate, unless it failed: then its error is news.
    if (path.subpaths.empty() && !path.error) return;
    doc_.paths.push_back(std::move(path));
  }

  SvgDocument& doc_;
  Viewport vp_;
  std::string template_role_;  // attribute name, e.g. "armop:role"; empty: none
};

std::string describe(const DrawnPath& p) {
  std::string out = "<" + p.element + ">";
  if (!p.id.empty()) out += " id '" + p.id + "'";
  if (!p.label.empty()) out += " label '" + p.label + "'";
  out += " (line " + std::to_string(p.line) + ")";
  return out;
}

std::string list(const std::vector<const DrawnPath*>& paths) {
  std::string out;
  for (std::size_t i = 0; i < paths.size() && i < kMaxListedCandidates; ++i) {
    out += (i == 0 ? "" : ", ") + describe(*paths[i]);
  }
  if (paths.size() > kMaxListedCandidates) {
    out += ", and " + std::to_string(paths.size() - kMaxListedCandidates) + " more";
  }
  return out;
}

}  // namespace

SvgError::SvgError(const std::string& message, int line, std::string element_id, ErrorKind kind,
                   std::string field)
    : Error(kind, std::move(field), decorate(message, line, element_id)),
      line_(line),
      element_id_(std::move(element_id)) {}

Vector2d DrawingMapping::metres_per_unit(const Vector2d& document_scale) const {
  return scale ? Vector2d::Constant(*scale) : document_scale;
}

Eigen::Affine2d DrawingMapping::world_from_drawing(const Vector2d& document_scale) const {
  const Vector2d s = metres_per_unit(document_scale);
  Eigen::Affine2d world = Eigen::Affine2d::Identity();
  world.linear() = Vector2d(s.x(), -s.y()).asDiagonal();
  world.translation() = origin;
  return world;
}

Vector2d DrawingMapping::to_world(const Vector2d& user, const Vector2d& document_scale) const {
  const Vector2d s = metres_per_unit(document_scale);
  return origin + Vector2d(s.x() * user.x(), -s.y() * user.y());
}

Vector2d DrawingMapping::to_drawing(const Vector2d& world, const Vector2d& document_scale) const {
  const Vector2d s = metres_per_unit(document_scale);
  return Vector2d((world.x() - origin.x()) / s.x(), -(world.y() - origin.y()) / s.y());
}

namespace {

// tinyxml2's error names are for programmers; the operator gets what is wrong in words (the line
// comes with SvgError).
const char* xml_problem(tinyxml2::XMLError err) {
  switch (err) {
    case tinyxml2::XML_ERROR_PARSING_ELEMENT:
      return "an element is not closed or badly written";
    case tinyxml2::XML_ERROR_PARSING_ATTRIBUTE:
      return "an attribute is badly written";
    case tinyxml2::XML_ERROR_PARSING_TEXT:
      return "text outside any element";
    case tinyxml2::XML_ERROR_PARSING_CDATA:
      return "a CDATA section is not closed";
    case tinyxml2::XML_ERROR_PARSING_COMMENT:
      return "a comment is not closed";
    case tinyxml2::XML_ERROR_PARSING_DECLARATION:
      return "the XML declaration is badly written";
    case tinyxml2::XML_ERROR_EMPTY_DOCUMENT:
      return "the document has no element";
    case tinyxml2::XML_ERROR_MISMATCHED_ELEMENT:
      return "a closing tag does not match its opening tag";
    default:
      return "not well-formed XML";
  }
}

}  // namespace

SvgDocument parse_svg(std::string_view svg, const DrawingMapping& mapping) {
  if (svg.size() > kMaxDocumentBytes) {
    throw SvgError("document of " + std::to_string(svg.size()) + " bytes exceeds the limit of " +
                       std::to_string(kMaxDocumentBytes),
                   0, {}, ErrorKind::TooLarge);
  }
  if (!mapping.origin.allFinite()) {
    throw SvgError("the drawing's origin must be finite", 0, {}, ErrorKind::InvalidRequest,
                   "svg_origin");
  }
  if (mapping.scale && !(std::isfinite(*mapping.scale) && *mapping.scale > 0.0)) {
    throw SvgError(
        "the drawing's scale must be finite and > 0, got " + std::to_string(*mapping.scale), 0, {},
        ErrorKind::InvalidRequest, "svg_scale");
  }
  if (svg.empty()) throw SvgError("empty document");
  tinyxml2::XMLDocument xml;
  if (const tinyxml2::XMLError err = xml.Parse(svg.data(), svg.size());
      err != tinyxml2::XML_SUCCESS) {
    throw SvgError(std::string("malformed XML (") + xml_problem(err) +
                       "); is this the SVG file as Inkscape saved it?",
                   xml.ErrorLineNum());
  }
  const tinyxml2::XMLElement* root = xml.RootElement();
  if (root == nullptr || local_name(*root) != "svg") {
    throw SvgError(
        "root element is <" + std::string(root ? root->Name() : "") + ">, expected <svg>",
        root ? root->GetLineNum() : 0);
  }
  PageMapping page;
  try {
    page = page_mapping(*root);
  } catch (const SvgError& e) {
    throw SvgError(raw(e), root->GetLineNum());
  }

  SvgDocument doc;
  // The documented contract (README): world = origin + s ⊙ (x, -y) for a point (x, y) in root
  // user units. s comes from width/height over the viewBox (preserveAspectRatio decides uniform
  // or per-axis); the viewBox offset and alignment only move the page, not the drawing, so a
  // template whose user units are world millimetres places every stroke where it was drawn.
  doc.world_from_user = mapping.world_from_drawing(page.scale);

  if (!displayed(*root)) return doc;
  Eigen::Affine2d ctm = Eigen::Affine2d::Identity();
  std::optional<std::string> error;
  // SVG 2 allows a transform on the root; it applies inside the viewBox mapping.
  if (const auto t = attribute(*root, "transform")) {
    try {
      ctm = parse_transform(*t);
    } catch (const SvgError& e) {
      error = decorate(raw(e), root->GetLineNum(), "");
    }
  }
  const Vector2d vp = page.user_viewport;
  Walker(doc, {vp.x(), vp.y(), std::sqrt(0.5 * vp.squaredNorm())}, template_role_attribute(*root))
      .visit_children(*root, ctm, visible(*root, true), error);
  return doc;
}

const DrawnPath& select_path(const SvgDocument& document, std::string_view id_or_label) {
  std::vector<const DrawnPath*> all;
  for (const DrawnPath& p : document.paths) all.push_back(&p);
  if (id_or_label.empty()) {
    if (all.size() == 1) return *all.front();
    if (all.empty()) throw SvgError("the drawing has no visible path or shape");
    throw SvgError("the drawing has " + std::to_string(all.size()) +
                       " paths; choose one by id or inkscape:label: " + list(all),
                   0, {}, ErrorKind::InvalidInput, "path_id");
  }
  for (auto field : {&DrawnPath::id, &DrawnPath::label}) {
    std::vector<const DrawnPath*> matches;
    for (const DrawnPath* p : all) {
      if ((p->*field) == id_or_label) matches.push_back(p);
    }
    if (matches.size() == 1) return *matches.front();
    if (matches.size() > 1) {
      throw SvgError(std::to_string(matches.size()) + " paths match '" + std::string(id_or_label) +
                         "': " + list(matches),
                     0, {}, ErrorKind::InvalidInput, "path_id");
    }
  }
  throw SvgError("no visible path with id or inkscape:label '" + std::string(id_or_label) +
                     "'; candidates: " + (all.empty() ? std::string("none") : list(all)),
                 0, {}, ErrorKind::NotFound, "path_id");
}

std::vector<Segment> single_subpath_segments(const DrawnPath& path) {
  if (path.error) throw SvgError(*path.error, path.line, path.id);
  if (path.subpaths.size() != 1) {
    throw SvgError(describe(path) + " has " + std::to_string(path.subpaths.size()) +
                       " subpaths; the arm draws one continuous stroke (join them, or use Path > "
                       "Break Apart in Inkscape and select one)",
                   path.line, path.id);
  }
  return path.subpaths.front().segments;
}

std::vector<Segment> import_svg_path(std::string_view svg, std::string_view id_or_label,
                                     const DrawingMapping& mapping) {
  return single_subpath_segments(select_path(parse_svg(svg, mapping), id_or_label));
}

}  // namespace armop::planner
