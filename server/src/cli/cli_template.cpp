// armop template: an Inkscape drawing template of the scene's workspace in world millimetres,
// optionally over a rectified camera snapshot. Exit 0 ok, 1 failure, 2 bad usage.
#include <cstdio>
#include <memory>

#include "armop/server/drawing_template.hpp"
#include "armop/server/files.hpp"
#include "cli_commands.hpp"

namespace armop::cli {
namespace {

struct TemplateArgs {
  std::string scene = default_scene_path();
  std::string out, snapshot;
};

// The library's field names (TemplateRequest) as this command's flags.
const FlagNames kTemplateFlags = {{"snapshot", "--snapshot"}};

int run_template(const TemplateArgs& a) {
  return run_reporting_failures("template", kTemplateFlags, [&a] {
    const Scene scene = load_scene(a.scene);
    TemplateRequest req;
    if (!a.snapshot.empty()) {
      check_snapshot_support(scene);
      req.snapshot = read_file(a.snapshot, "snapshot");
      req.snapshot_name = a.snapshot;
    }
    write_file_atomically(a.out, drawing_template_svg(scene, req), "out");
    std::printf(
        "Wrote %s: draw one path in its layer \"draw here\", then run armop plan --svg %s "
        "--out <trajectory.csv>.\n",
        a.out.c_str(), a.out.c_str());
    return 0;
  });
}

}  // namespace

void register_template(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "template", "Write an Inkscape drawing template (world mm) of the scene's workspace");
  auto a = std::make_shared<TemplateArgs>();
  sub->add_option("--scene", a->scene, "Scene file (YAML)")->capture_default_str();
  sub->add_option("--out", a->out, "Output SVG template")->required();
  sub->add_option("--snapshot", a->snapshot,
                  "Camera image (PNG, JPEG, ...) rectified to the arm's plane as the background; "
                  "needs camera.plane_homography in the scene");
  commands.add(sub, [a] { return run_template(*a); });
}

}  // namespace armop::cli
