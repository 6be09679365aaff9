#!/usr/bin/env bash
# No library of lockstep's holds a fused add-subtract (vfmaddsub/vfmsubadd):
# GCC's SLP vectoriser emits them for complex-multiply shapes despite
# -ffp-contract=off, and their bits differ from the separate multiply and
# add the source asks for (envs/CMakeLists.txt). Eigen's explicit FMAs
# (vfmadd*) in the kernels are intended and not matched.
# Usage: tests/fused_ops.sh LIBRARY...
set -euo pipefail
found=0
for lib in "$@"; do
  count=$(objdump -d --no-show-raw-insn "$lib" | grep -c -E 'vfmaddsub|vfmsubadd' || true)
  if [ "$count" != "0" ]; then
    echo "$lib: $count fused add-subtract instructions:"
    objdump -d --no-show-raw-insn "$lib" | grep -E '^[0-9a-f]+ <|vfmaddsub|vfmsubadd' |
      grep -B1 -E 'vfmaddsub|vfmsubadd' | head -20
    found=1
  fi
done
[ "$found" = 0 ] && echo "no fused add-subtract instructions in $# libraries"
exit "$found"
