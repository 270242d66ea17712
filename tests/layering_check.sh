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
# The operator server's JSON is written and read at its edge (server/src/http/: requests.hpp,
# documents.hpp); the services below it work on typed requests and results. Files whose format
# is JSON are the exceptions: the MCAP log's JSON channels, the tokens file, `armop simulate
# --dump-qp`'s lines.
hits=$(grep -ln 'nlohmann' "$root"/server/src/app/* "$root"/server/include/armop/server/* \
  "$root"/server/src/*.cpp 2>/dev/null | grep -v -E '/(mcap_writer|tokens|simulation)\.cpp$')
if [ -n "$hits" ]; then
  echo "layering violation: JSON outside server/src/http/ (use its requests/documents):"
  echo "$hits"
  status=1
fi
# The edge sits on the services; of it, the services use only the documents they store and stream.
hits=$(grep -rn -E '#include "(\.\./http/)?(http_server|http_policy|connection_gate|requests)\.hpp"' \
  "$root/server/src/app" 2>/dev/null)
if [ -n "$hits" ]; then echo "layering violation: server/src/app must not include the HTTP layer:"; echo "$hits"; status=1; fi
[ $status -eq 0 ] && echo "layering ok"
exit $status
