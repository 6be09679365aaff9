#!/usr/bin/env bash
# version_commit.sh SOURCE_DIR LOCKSTEP: the binary's --version names the
# commit the sources are at now (so a build after a new commit records it).
# Outside a git checkout there is nothing to compare: skipped (exit 77).
set -u
head=$(git -C "$1" rev-parse --short=12 HEAD 2>/dev/null) || exit 77
version=$("$2" --version | head -1)
case "$version" in
  *"(commit $head)"* | *"(commit $head-dirty)"*) exit 0 ;;
esac
echo "--version says '$version'; the sources are at $head (rebuild after committing)"
exit 1
