// The SVG importer (planner/svg.hpp) on arbitrary bytes: the document parser and, on the same
// bytes, the path-data and transform parsers it calls for attributes. Promised: SvgError or a
// value, never another exception or a crash; imported geometry is finite (the planner takes it
// as is).
#include <cmath>
#include <variant>

#include "armop/planner/svg.hpp"
#include "fuzz_target.hpp"

namespace {

using namespace armop::planner;

bool finite(const Eigen::Vector2d& p) { return std::isfinite(p.x()) && std::isfinite(p.y()); }

bool finite(const Segment& s) {
  if (const auto* l = std::get_if<LineSegment>(&s)) return finite(l->p0) && finite(l->p1);
  const auto& c = std::get<CubicSegment>(s);
  return finite(c.p0) && finite(c.p1) && finite(c.p2) && finite(c.p3);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text = armop::fuzz::text_of(data, size);
  try {
    const SvgDocument doc = parse_svg(text);
    for (const DrawnPath& p : doc.paths) {
      for (const Subpath& s : p.subpaths) {
        ARMOP_FUZZ_CHECK(finite(s.start));
        for (const Segment& seg : s.segments) ARMOP_FUZZ_CHECK(finite(seg));
      }
      try {
        (void)single_subpath_segments(p);
      } catch (const SvgError&) {
      }
    }
    try {
      (void)select_path(doc);
    } catch (const SvgError&) {
    }
  } catch (const SvgError&) {
  }
  // Path data never throws (errors are in the result); F.2: geometry before the error is kept.
  const PathData d = parse_path_data(text);
  for (const Subpath& s : d.subpaths) {
    for (const Segment& seg : s.segments) ARMOP_FUZZ_CHECK(finite(seg));
  }
  try {
    (void)parse_transform(text);
  } catch (const SvgError&) {
  }
  return 0;
}
