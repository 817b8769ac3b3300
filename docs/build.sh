#!/usr/bin/env bash
# Build the documentation as CI does: warnings are errors, the gallery runs, and the pages
# generated from the code and docs/results are written afresh. Output: docs/_build/html (or $1).
# Needs the docs, gym and fuzzylite extras: pip install -e ".[docs,gym,fuzzylite]"
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/_build/html}"
rm -rf docs/_generated docs/auto_examples docs/api/generated docs/sg_execution_times.rst "$out"
start=$SECONDS
MPLBACKEND=Agg python -m sphinx -W --keep-going -b html docs "$out"
echo "docs: built in $((SECONDS - start)) s, $out/index.html"
