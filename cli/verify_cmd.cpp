// `lockstep verify RUN_DIR`: re-runs the run and compares its digest chain.
#include <cstdio>

#include "cli/commands.h"
#include "runner/verify.h"

namespace lockstep::cli {

int verify_command(const VerifyOptions& options) {
  runner::VerifyOptions o;
  o.run = options.run_dir;
  o.until_step = options.until_step;
  o.from_checkpoint = options.from_checkpoint;
  o.threads = options.threads;
  const runner::VerifyResult r = runner::verify(o);
  std::printf("%s\n", r.message.c_str());
  return r.reproduced ? 0 : 1;
}

}  // namespace lockstep::cli
