#!/usr/bin/env bash
# Mutation testing of the planner's core with mutmut (not part of CI: tens of minutes on 2 cores).
#
#   scripts/mutation.sh [MUTANT_GLOB ...]      e.g. 'gmd_ros.goals.*'
#
# mutmut makes one small change at a time (a flipped comparison, a changed constant, a dropped
# argument) and runs the tests that reach the changed function; a mutant no test notices
# "survives".  The run happens in a scratch copy of this tree (tracked and untracked files), so
# the checkout stays clean.  Scope (default globs below): best-of-N selection and the result,
# the goal functions, the sampler's equations and imputers, the map checks (and with
# MUTATION_NODE=1 the node's error paths); the tests are the fast ones on tiny models.
#
# mutmut does not mutate decorated functions; the scratch copy drops the `@torch.no_grad()`
# line above `select`, which changes nothing for its inputs (they never require grad).
#
# Environment: MUTATION_DIR (scratch folder, default a new /tmp/gmd_mutation.*), MUTATION_JOBS
# (parallel mutants, default 2), MUTATION_NODE=1 adds the node's error paths
# (its rclpy tests in forked children: slow, and off by default).
# Output: mutmut's per-mutant results, then a summary with the kill rate and every survivor.
set -euo pipefail

TOP="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="${MUTATION_DIR:-$(mktemp -d /tmp/gmd_mutation.XXXXXX)}"
JOBS="${MUTATION_JOBS:-2}"
PY="${PYTHON:-python}"
MUTMUT="${MUTMUT:-mutmut}"  # the console script: `python -m mutmut` breaks mutmut's trampolines

SEL='gmd_ros.planning.best_of'
GOALS='gmd_ros.goals'
SAMP='gmd_ros.diffusion.sampling'
CORE_GLOBS=(
  "$SEL.x_select__mutmut_*" "$SEL.x__heading_report__mutmut_*" "$SEL.x_to_result__mutmut_*"
  "$GOALS.x__dist__mutmut_*" "$GOALS.xǁKeyframeGoalǁper_keyframe__mutmut_*" "$GOALS.xǁKeyframeGoalǁ__call__*"
  "$GOALS.xǁObstacleGoalǁsdf_values__*" "$GOALS.xǁObstacleGoalǁ__call__*" "$GOALS.xǁHeadingGoalǁ__call__*"
  "$GOALS.xǁWeightedSumǁ__call__*"
  "$SAMP.x_dense_goal_gradient__*" "$SAMP.x_normalize_gradient__*" "$SAMP.x_classifier_guidance__*"
  "$SAMP.x_masked_guidance__*" "$SAMP.x_masked_guidance_projected__*" "$SAMP.x_impute_sample__*"
  "$SAMP.x_impute_x0__*" "$SAMP.x_impute_x0_projected__*" "$SAMP.xǁImputerǁtargets__*"
  "$SAMP.xǁSampleImputerǁimpute_sample__*" "$SAMP.xǁX0Imputerǁimpute_x0__*" "$SAMP.xǁX0Imputerǁguide__*"
  'gmd_ros.maps.x_sdf_from_grid__*' 'gmd_ros.maps.xǁSignedDistanceFieldǁcontains__*'
)
NODE_GLOBS=(
  'gmd_ros.ros.node.xǁGmdPlannerNodeǁsubmit_and_wait__*'
  'gmd_ros.ros.node.xǁGmdPlannerNodeǁ_fill_response__*'
)
TESTS="test/planning/test_best_of.py test/test_planner_gates.py test/test_planner_switches.py test/test_goals.py test/diffusion/test_sampling.py test/test_maps.py"
NODE_FILE=""
if [ "${MUTATION_NODE:-0}" = "1" ]; then
  NODE_FILE="gmd_ros/ros/node.py"
  CORE_GLOBS+=("${NODE_GLOBS[@]}")
  TESTS="$TESTS test/ros/test_node_topics.py"
fi
if [ "$#" -gt 0 ]; then CORE_GLOBS=("$@"); fi

echo "[mutation] scratch copy: $WORK"
mkdir -p "$WORK"
(cd "$TOP" && git ls-files -co --exclude-standard -z | tar --null -T - -cf -) | tar -C "$WORK" -xf -
cd "$WORK"
sed -i '/^@torch.no_grad()$/{N;s/^@torch.no_grad()\ndef select(/def select(/}' gmd_ros/planning/best_of.py
grep -q '^def select(' gmd_ros/planning/best_of.py

cat > setup.cfg <<EOF
[mutmut]
source_paths = gmd_ros/
only_mutate =
    gmd_ros/planning/best_of.py
    gmd_ros/goals.py
    gmd_ros/diffusion/sampling.py
    gmd_ros/maps.py
    $NODE_FILE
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
