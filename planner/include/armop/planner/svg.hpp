#pragma once
// SVG import: a drawing (Inkscape or plain SVG 1.1) parsed into paths in world metres.
//
// Every parser takes bytes and returns a value or throws SvgError; none reads files, so each can be
// fuzzed directly. All calls allocate (setup-time code, never on the control loop).
//
// World mapping: SVG user units of the root element map to the world plane through the root
// viewport (width/height, viewBox, preserveAspectRatio) and then `origin + (x, -y)`: the top-left
// corner of the page is the world origin (by default the robot base), SVG y down is world y up.
// With viewBox="0 0 W H" matching the page's aspect ratio this is `origin + scale·(x, -y)`.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/planner/path_geometry.hpp"

namespace armop::planner {

/// Any failure to import a drawing. The message names the element (id, line) where known. Most
/// are a malformed document (InvalidInput, field "svg"); choosing a path that is not there is
/// NotFound on "path_id", and a bad mapping override is InvalidRequest on "svg_origin" or
/// "svg_scale".
class SvgError : public Error {
 public:
  /// line: 1-based line in the SVG file, 0 if unknown. element_id: empty if unknown.
  explicit SvgError(const std::string& message, int line = 0, std::string element_id = {},
                    ErrorKind kind = ErrorKind::InvalidInput, std::string field = "svg");
  [[nodiscard]] int line() const noexcept { return line_; }
  [[nodiscard]] const std::string& element_id() const noexcept { return element_id_; }

 private:
  int line_;
  std::string element_id_;
};

/// One subpath: a start point and connected segments (each starts where the previous one ends).
struct Subpath {
  Eigen::Vector2d start = Eigen::Vector2d::Zero();
  std::vector<Segment> segments;
  bool closed = false;  ///< ended by Z/z (the closing line, if not of zero length, is a segment)
};

/// First error in path data. SVG 1.1 F.2: the path is rendered up to, not including, the command
/// containing it.
struct PathDataError {
  std::size_t offset = 0;  ///< byte offset into the path data where the error was found
  std::string message;     ///< includes the offset and the text near it
};

/// Parsed path data in the element's own user units. Holds the geometry up to the first error and
/// that error, so both are visible to the caller.
struct PathData {
  std::vector<Subpath> subpaths;  ///< a moveto without drawing commands gives an empty subpath
  std::optional<PathDataError> error;
};

/// Parses SVG 1.1 path data (the `d` attribute): all commands, implicit repetition, packed numbers
/// and arc flags. Quadratics become exact cubics; arcs become cubics of at most 30° each (radial
/// error below 4e-7 of the larger radius). Never throws on bad data: see PathData::error. Stops
/// with an error after 4·10⁶ segments.
[[nodiscard]] PathData parse_path_data(std::string_view d);

/// Appends the SVG elliptical arc from p0 to p1 (SVG 1.1 F.6.5 endpoint parameters, F.6.6
/// corrections: radii taken absolute and scaled up by sqrt(Λ) when too small; a zero radius gives a
/// line; p0 == p1 gives nothing) as cubic Béziers of at most 30° each. The first piece starts
/// exactly at p0 and the last ends exactly at p1. x_axis_rotation in degrees.
void append_svg_arc(const Eigen::Vector2d& p0, double rx, double ry, double x_axis_rotation_deg,
                    bool large_arc, bool sweep, const Eigen::Vector2d& p1,
                    std::vector<Segment>& out);

/// Parses a `transform` attribute (matrix, translate, scale, rotate with optional centre, skewX,
/// skewY; lists separated by commas and/or whitespace). The result maps the element's user units to
/// its parent's. Throws SvgError on malformed text.
[[nodiscard]] Eigen::Affine2d parse_transform(std::string_view text);

/// Where the drawing sits in the world; the scene and CLI may override the document's placement.
/// Both directions of world = origin + s ⊙ (x, −y), where s is `scale` on both axes if set, else
/// `document_scale`: the metres per user unit the document's own width/height and viewBox give
/// (per axis; a document that armop writes in world millimetres has 1e-3 on both).
struct DrawingMapping {
  Eigen::Vector2d origin =
      Eigen::Vector2d::Zero();  ///< world position of root user point (0, 0) [m]
  /// Metres per root user unit on both axes, replacing the scale the document derives from
  /// width/height and viewBox (which then only places the page corner). Must be finite and > 0.
  std::optional<double> scale;

  /// s: metres per root user unit on each axis.
  [[nodiscard]] Eigen::Vector2d metres_per_unit(const Eigen::Vector2d& document_scale) const;
  /// Root user units to world metres, as an affine map.
  [[nodiscard]] Eigen::Affine2d world_from_drawing(const Eigen::Vector2d& document_scale) const;
  /// A point in root user units to world metres.
  [[nodiscard]] Eigen::Vector2d to_world(const Eigen::Vector2d& user,
                                         const Eigen::Vector2d& document_scale) const;
  /// A world point [m] to root user units: the exact inverse of to_world, for placing world
  /// things (the arm, its workspace) into a drawing.
  [[nodiscard]] Eigen::Vector2d to_drawing(const Eigen::Vector2d& world,
                                           const Eigen::Vector2d& document_scale) const;
};

/// A drawable element (path, rect, circle, ellipse, line, polyline, polygon) in world metres.
struct DrawnPath {
  std::string id;                    ///< `id` attribute, may be empty
  std::string label;                 ///< `inkscape:label`, may be empty
  std::string element;               ///< tag name, e.g. "path", "rect"
  int line = 0;                      ///< 1-based line of the element in the file
  std::vector<Subpath> subpaths;     ///< world metres; subpaths that draw nothing are dropped
  std::optional<std::string> error;  ///< data error; subpaths hold the geometry before it
};

struct SvgDocument {
  std::vector<DrawnPath> paths;  ///< visible drawable elements in document order
  /// Maps root user units to world metres (includes the mapping override), for callers that want
  /// to place other things drawn in the same document.
  Eigen::Affine2d world_from_user = Eigen::Affine2d::Identity();
};

/// Marks content that is not the operator's drawing: an element with the attribute
/// `armop:role="template"`, where the prefix is bound to this namespace on the root element
/// (`xmlns:armop="https://armop.dev/ns"`; "armop" if the root binds neither that namespace nor
/// the prefix "armop"), is ignored with everything it contains. `armop template` puts it on every
/// layer but "draw here", so a template the operator drew into imports with only the operator's
/// paths as candidates.
inline constexpr std::string_view kArmopNamespace = "https://armop.dev/ns";

/// Parses a whole SVG document. Ignores what cannot be a robot path: <defs>, <metadata>, <image>
/// (however large), <text>, sodipodi/inkscape elements, display:none and visibility:hidden
/// content, and template content (kArmopNamespace). Throws SvgError on malformed XML, a root
/// other than <svg>, bad width/height/viewBox/preserveAspectRatio or transforms, documents above
/// 64 MiB or a bad mapping override. Errors in the geometry data of a single element go into its
/// DrawnPath::error instead.
[[nodiscard]] SvgDocument parse_svg(std::string_view svg, const DrawingMapping& mapping = {});

/// The path to follow: the only drawable element if `id_or_label` is empty, else the element whose
/// `id` (preferred) or `inkscape:label` equals it. Throws SvgError listing the candidates when
/// there is none, several, or no match.
[[nodiscard]] const DrawnPath& select_path(const SvgDocument& document,
                                           std::string_view id_or_label = {});

/// The segments of a selected path, in world metres. Throws SvgError if the path has a data error
/// or does not consist of exactly one drawing subpath.
[[nodiscard]] std::vector<Segment> single_subpath_segments(const DrawnPath& path);

/// parse_svg + select_path + single_subpath_segments: what the planner calls.
[[nodiscard]] std::vector<Segment> import_svg_path(std::string_view svg,
                                                   std::string_view id_or_label = {},
                                                   const DrawingMapping& mapping = {});

}  // namespace armop::planner
