// `lockstep render RUN_DIR --out FILE.gif`: watch the trained policy play.
#include <cstdio>

#include "cli/commands.h"
#include "runner/render.h"

namespace lockstep::cli {

int render_command(const runner::RenderOptions& options) {
  const runner::RenderResult r = runner::render(options);
  std::printf("%s: %zu frames of %zu episode(s) written to %s\n", r.env_id.c_str(), r.frames,
              r.returns.size(), options.out.string().c_str());
  for (size_t k = 0; k < r.returns.size(); ++k)
    std::printf("  episode %zu: return %g\n", k, r.returns[k]);
  if (r.cut)
    std::printf("  stopped at --max-frames %zu before episode %zu ended\n", options.max_frames,
                r.returns.size());
  return 0;
}

}  // namespace lockstep::cli
