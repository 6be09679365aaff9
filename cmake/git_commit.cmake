# Run at every build (the lockstep_git_commit target): writes the commit the
# sources are at, "-dirty" when they differ from it, into OUT. configure_file
# leaves OUT untouched when the text is the same, so nothing recompiles then.
execute_process(COMMAND git -C ${SOURCE_DIR} rev-parse --short=12 HEAD
  OUTPUT_VARIABLE LOCKSTEP_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET
  RESULT_VARIABLE failed)
if(failed OR NOT LOCKSTEP_GIT_COMMIT)
  set(LOCKSTEP_GIT_COMMIT "unknown")
else()
  execute_process(COMMAND git -C ${SOURCE_DIR} diff --quiet HEAD --
    RESULT_VARIABLE dirty OUTPUT_QUIET ERROR_QUIET)
  if(dirty)
    set(LOCKSTEP_GIT_COMMIT "${LOCKSTEP_GIT_COMMIT}-dirty")
  endif()
endif()
configure_file(${SOURCE_DIR}/engine/git_commit.cpp.in ${OUT} @ONLY)
