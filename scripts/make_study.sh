#!/usr/bin/env bash
# The study of the README: every method on both shipped problems, at the paper's
# tolerance (1e-2) and at 1e-6. Writes docs/study/<problem>_tol<tol>/. The 7-dof problem is
# run as the paper's unconstrained problem (--no-limits), and once within its joint limits
# (the default) at 1e-6: docs/study/talos_arm_reach_limits_tol1e-6/.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p docs/study
for problem in two_link_lift talos_arm_reach; do
    for tol in 1e-2 1e-6; do
        motionopt compare "robots/$problem.toml" --tol "$tol" --no-limits --quiet --out-dir "docs/study/${problem}_tol${tol}"
    done
done
motionopt compare robots/talos_arm_reach.toml --tol 1e-6 --quiet --out-dir docs/study/talos_arm_reach_limits_tol1e-6
# The per-method result files are reproducible and machine-specific (absolute robot paths): keep the tables and figures.
rm -f docs/study/*/*.json docs/study/*/*.npz
