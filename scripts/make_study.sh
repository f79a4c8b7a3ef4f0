#!/usr/bin/env bash
# The study of the README: every method on both shipped problems, at the paper's
# tolerance (1e-2) and at 1e-6. Writes docs/study/<problem>_tol<tol>/.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p docs/study
for problem in two_link_lift talos_arm_reach; do
    for tol in 1e-2 1e-6; do
        motionopt compare "robots/$problem.toml" --tol "$tol" --quiet --out-dir "docs/study/${problem}_tol${tol}"
    done
done
# The per-method result files are reproducible and machine-specific (absolute robot paths): keep the tables and figures.
rm -f docs/study/*/*.json docs/study/*/*.npz
