#!/usr/bin/env bash
# expect_no_run.sh RUN_DIR STATUS PATTERN COMMAND...: as expect_exit.sh, and
# afterwards neither RUN_DIR nor a temporary RUN_DIR.tmp-* may exist.
set -u
run=$1
shift
rm -rf "$run" "$run".tmp-*
"$(dirname "$0")/expect_exit.sh" "$@" || exit 1
if compgen -G "$run*" >/dev/null; then
  echo "a run folder was left behind: $(ls -d "$run"*)"; exit 1
fi
exit 0
