#!/usr/bin/env bash
# The study of the README: every method on both shipped problems, at the paper's
# tolerance (1e-2) and at 1e-6. Writes docs/study/<problem>_tol<tol>/.
set -euo pipefail
cd "$(dirname "$0")/.."
for problem in two_link_lift talos_arm_reach; do
    for tol in 1e-2 1e-6; do
        motionopt compare "robots/$problem.toml" --tol "$tol" --quiet --out-dir "docs/study/${problem}_tol${tol}"
    done
done
