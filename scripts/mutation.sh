#!/usr/bin/env bash
# Mutation testing of the planner's core with mutmut (not part of CI: tens of minutes on 2 cores).
#
#   scripts/mutation.sh [MUTANT_GLOB ...]      e.g. 'gmd_ros.goals.*'
#
# mutmut makes one small change at a time (a flipped comparison, a changed constant, a dropped
# argument) and runs the tests that reach the changed function; a mutant no test notices
# "survives".  The run happens in a scratch copy of this tree (tracked and untracked files), so
# the checkout stays clean.  Scope (default globs below): best-of-N selection and the result,
# the goal functions, the sampler, the signed distance field, and the node's error paths;
# the tests are the fast ones on tiny models that cover that code.
#
# mutmut does not mutate decorated functions; the scratch copy drops the `@torch.no_grad()`
# line above `select`, which changes nothing for its inputs (they never require grad).
#
# Environment: MUTATION_DIR (scratch folder, default a new /tmp/gmd_mutation.*), MUTATION_JOBS
# (parallel mutants, default 2), MUTATION_NODE=0 leaves the node (rclpy tests) out.
# Output: mutmut's per-mutant results, then a summary with the kill rate and every survivor.
set -euo pipefail

TOP="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="${MUTATION_DIR:-$(mktemp -d /tmp/gmd_mutation.XXXXXX)}"
JOBS="${MUTATION_JOBS:-2}"
PY="${PYTHON:-python}"
MUTMUT="${MUTMUT:-mutmut}"  # the console script: `python -m mutmut` breaks mutmut's trampolines

CORE_GLOBS=(
  'gmd_ros.planning.select.x_select__mutmut_*'
  'gmd_ros.planning.select.x_to_result__mutmut_*'
  'gmd_ros.planning.select.x__heading_report__mutmut_*'
  'gmd_ros.goals.*'
  'gmd_ros.diffusion.sampling.*'
  'gmd_ros.maps.xǁSignedDistanceFieldǁ*'
  'gmd_ros.maps.x_sdf_from_grid__mutmut_*'
)
NODE_GLOBS=(
  'gmd_ros.ros.node.xǁGmdPlannerNodeǁ_submit_and_wait__mutmut_*'
  'gmd_ros.ros.node.xǁGmdPlannerNodeǁ_answer__mutmut_*'
  'gmd_ros.ros.node.xǁGmdPlannerNodeǁ_fill_response__mutmut_*'
  'gmd_ros.ros.node.xǁGmdPlannerNodeǁ_check_limits__mutmut_*'
  'gmd_ros.ros.node.xǁGmdPlannerNodeǁ_run_plan__mutmut_*'
)
TESTS="test/test_gates.py test/test_goals.py test/test_sampling.py test/test_maps.py test/test_planner.py"
if [ "${MUTATION_NODE:-1}" = "1" ]; then
  CORE_GLOBS+=("${NODE_GLOBS[@]}")
  TESTS="$TESTS test/test_node_topics.py"
fi
if [ "$#" -gt 0 ]; then CORE_GLOBS=("$@"); fi

echo "[mutation] scratch copy: $WORK"
mkdir -p "$WORK"
(cd "$TOP" && git ls-files -co --exclude-standard -z | tar --null -T - -cf -) | tar -C "$WORK" -xf -
cd "$WORK"
sed -i '/^@torch.no_grad()$/{N;s/^@torch.no_grad()\ndef select(/def select(/}' gmd_ros/planning/select.py
grep -q '^def select(' gmd_ros/planning/select.py

cat > setup.cfg <<EOF
[mutmut]
source_paths = gmd_ros/
only_mutate =
    gmd_ros/planning/select.py
    gmd_ros/goals.py
    gmd_ros/diffusion/sampling.py
    gmd_ros/maps.py
    gmd_ros/ros/node.py
pytest_add_cli_args_test_selection = ${TESTS// /
    }
also_copy =
    config/
    maps/
    models/
    scripts/
    pytest.ini
pytest_add_cli_args = -p no:cacheprovider
use_git_change_detection = false
EOF
# The ROS interfaces come from the checkout's install/ through PYTHONPATH (. ./env.sh).

export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
nice -n 10 "$MUTMUT" run --max-children "$JOBS" "${CORE_GLOBS[@]}" || true
"$MUTMUT" results --all true > results.txt || true
"$PY" - "${CORE_GLOBS[@]}" <<'EOF'
import fnmatch
import sys

globs = sys.argv[1:]
rows = []
for line in open("results.txt"):
    if ":" not in line:
        continue
    name, status = (s.strip() for s in line.rsplit(":", 1))
    if any(fnmatch.fnmatch(name, g) for g in globs):
        rows.append((name, status))
counts = {}
for _, status in rows:
    counts[status] = counts.get(status, 0) + 1
judged = sum(v for k, v in counts.items() if k in ("killed", "survived", "timeout", "suspicious"))
killed = counts.get("killed", 0) + counts.get("timeout", 0)
print("[mutation] per status:", ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
if judged:
    print(f"[mutation] killed {killed} of {judged} ({100.0 * killed / judged:.1f} %)")
for name, status in rows:
    if status not in ("killed", "timeout"):
        print(f"[mutation] {status}: {name}")
EOF
echo "[mutation] diff of a survivor: cd $WORK && $MUTMUT show NAME"
