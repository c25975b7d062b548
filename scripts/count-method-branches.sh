#!/usr/bin/env bash
# The places outside tests that branch on the method (docs/architecture.md, "Methods"): lines
# naming a `Method::` variant, comparing `method ==` / `!=`, asking the method's predicates
# (`is_hierarchical`, `learns_subgoal_space`), or testing the learner's per-method fields of
# before the method seam (HRAC's `adjacency`, HESS's `active`, HLPS's `gp`). A file's lines
# after its first `#[cfg(test)]` and the integration tests are not counted.
# Usage: scripts/count-method-branches.sh [--lines]
set -euo pipefail
cd "$(dirname "$0")/.."
pattern='Method::|method (==|!=)|\.is_hierarchical\(\)|\.learns_subgoal_space\(\)|(self|subgoals|upper)\.(adjacency|active|gp)[^_a-z]'
hits=$(git ls-files '*.rs' | grep -v -e '^tests/' -e '/tests/' | while read -r f; do
    awk -v f="$f" -v p="$pattern" '/^#\[cfg\(test\)\]/ { exit } $0 ~ p { print f ": " $0 }' "$f"
done)
if [[ "${1:-}" == "--lines" ]]; then
    printf '%s\n' "$hits"
fi
printf '%s\n' "$hits" | cut -d: -f1 | sort | uniq -c
echo "$(printf '%s\n' "$hits" | cut -d: -f1 | sort -u | wc -l) files, $(printf '%s\n' "$hits" | wc -l) lines"
