#!/usr/bin/env bash
# Fails if a lower module includes a higher one. Layers, bottom to top:
#   model (control/model) -> planner | control | vision -> server
# planner, control and vision are siblings: none may include another, only armop/model.
set -u
root=${1:-$(git rev-parse --show-toplevel)}
status=0
check() {  # check <dir> <forbidden include prefixes...>
  local dir=$1; shift
  for prefix in "$@"; do
    hits=$(grep -rn --include='*.hpp' --include='*.cpp' -E "#include [<\"]armop/${prefix}/" "$root/$dir" 2>/dev/null)
    if [ -n "$hits" ]; then
      echo "layering violation: $dir must not include armop/$prefix/:"
      echo "$hits"
      status=1
    fi
  done
}
check control/model planner control vision server
check planner control vision server
check vision control planner server
# The hardware path (control/hardware) sits on control; the rest of control never includes it.
check control/src hardware
check control/include hardware
check control/model hardware
# control/ (outside control/model) may use the model only.
hits=$(grep -rn --include='*.hpp' --include='*.cpp' -E '#include [<"]armop/(planner|vision|server)/' \
  "$root/control" 2>/dev/null)
if [ -n "$hits" ]; then echo "layering violation: control must not include planner/vision/server:"; echo "$hits"; status=1; fi
[ $status -eq 0 ] && echo "layering ok"
exit $status
