#!/usr/bin/env bash
# expect_exit.sh STATUS PATTERN COMMAND...: runs COMMAND, passes when it exits
# with STATUS and its stderr+stdout matches PATTERN (grep -E) on exactly one
# error line when STATUS is 2.
set -u
want=$1 pattern=$2
shift 2
out=$("$@" 2>&1)
got=$?
if [ "$got" != "$want" ]; then
  echo "expected exit $want, got $got: $*"; echo "$out"; exit 1
fi
if ! grep -Eq -- "$pattern" <<<"$out"; then
  echo "output does not match '$pattern': $*"; echo "$out"; exit 1
fi
if [ "$want" = 2 ] && [ "$(grep -c 'error' <<<"$out")" != 1 ]; then
  echo "expected one error line: $*"; echo "$out"; exit 1
fi
exit 0
