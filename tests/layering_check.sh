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
hits=$(grep -ln 'nlohmann' "$root"/server/src/services/* "$root"/server/include/armop/server/* \
  "$root"/server/src/scene/* "$root"/server/src/commands/* 2>/dev/null |
  grep -v -E '/(mcap_writer|tokens|simulation)\.cpp$')
if [ -n "$hits" ]; then
  echo "layering violation: JSON outside server/src/http/ (use its requests/documents):"
  echo "$hits"
  status=1
fi
# The edge sits on the services; of it, the services use only the documents they store and stream.
hits=$(grep -rn -E '#include "(\.\./http/)?(http_server|http_policy|connection_gate|requests)\.hpp"' \
  "$root/server/src/services" 2>/dev/null)
if [ -n "$hits" ]; then echo "layering violation: server/src/services must not include the HTTP layer:"; echo "$hits"; status=1; fi

# control's rooms: the controllers (control/src, control/include) <- the loop (control/loop) <-
# the backends (control/backends). The watchdog is the loop's, not the hardware's.
loop_headers='loop|run_log|spsc_ring|watchdog'
backend_headers='simulated_robot|camera_feedback|camera_faults|feedback_switch|closed_loop'
room() {  # room <what> <dirs...> -- <forbidden header names (regex alternation)>
  local what=$1; shift
  local dirs=()
  while [ "$1" != "--" ]; do dirs+=("$root/$1"); shift; done
  shift
  local found
  found=$(grep -rn --include='*.hpp' --include='*.cpp' -E "#include [<\"](armop/[a-z]+/)?($1)\.hpp[>\"]" "${dirs[@]}" 2>/dev/null)
  if [ -n "$found" ]; then
    echo "layering violation: $what:"
    echo "$found"
    status=1
  fi
}
room "the controllers must not include the loop or the backends" control/src control/include -- "$loop_headers|$backend_headers"
room "the loop must not include the backends" control/loop -- "$backend_headers"

# server's rooms: scene <- commands <- services <- http <- cli (headers in include/armop/server).
scene_headers='scene|vision_feedback'
command_headers='planning|simulation|hardware_run|sweep|files|drawing_template|run_session'
service_headers='operator|camera_service|event_hub|mcap_writer|run_store|tokens|plan_service|robot_loop|loop_state'
http_headers='http_server|http_policy|connection_gate|requests'
room "the scene room must not include commands, services or http" server/src/scene -- "$command_headers|$service_headers|$http_headers"
room "commands must not include services or http" server/src/commands -- "$service_headers|$http_headers"
for h in scene vision_feedback; do
  room "include/armop/server/$h.hpp is the scene room's" server/include/armop/server/$h.hpp -- "$command_headers|$service_headers|$http_headers"
done
for h in planning simulation hardware_run sweep files drawing_template run_session; do
  room "include/armop/server/$h.hpp is a command's" server/include/armop/server/$h.hpp -- "$service_headers|$http_headers"
done
[ $status -eq 0 ] && echo "layering ok"
exit $status
