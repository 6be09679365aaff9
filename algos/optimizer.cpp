#include "algos/optimizer.h"

#include <algorithm>

#include "kernels/params.h"

namespace lockstep::algos {

BlockOptimizer::BlockOptimizer(const OptimizerConfig& c,
                               const std::vector<std::span<float>>& blocks, uint64_t total_updates)
    : config_(c) {
  schedule_.kind =
      c.anneal_lr ? kernels::LrSchedule::Kind::Linear : kernels::LrSchedule::Kind::Constant;
  schedule_.initial = c.lr;
  schedule_.final = c.final_lr;
  schedule_.steps = std::max<uint64_t>(total_updates, 1);
  for (const auto& block : blocks) {
    if (c.kind == "adam")
      adam_.emplace_back(block.size(),
                         kernels::AdamConfig{c.beta1, c.beta2, c.adam_eps, c.weight_decay, false});
    else
      rmsprop_.emplace_back(
          block.size(), kernels::RmsPropConfig{
                            c.kind == "rmsprop_tf1"        ? kernels::RmsPropConfig::Style::TF1
                            : c.kind == "rmsprop_centered" ? kernels::RmsPropConfig::Style::Centered
                                                           : kernels::RmsPropConfig::Style::Torch,
                            c.rmsprop_alpha, c.rmsprop_momentum, c.rmsprop_eps});
  }
}

double BlockOptimizer::step(const std::vector<std::span<float>>& params,
                            const std::vector<std::span<float>>& grads, uint64_t update) {
  const double norm = config_.max_grad_norm > 0
                          ? kernels::clip_global_norm(grads, config_.max_grad_norm)
                          : kernels::global_norm(grads);
  const double lr = schedule_.at(update);
  for (size_t b = 0; b < params.size(); ++b) {
    if (!adam_.empty()) {
      adam_[b].step(params[b], grads[b], lr);
    } else {
      if (config_.weight_decay > 0)
        for (size_t i = 0; i < params[b].size(); ++i)
          grads[b][i] += static_cast<float>(config_.weight_decay) * params[b][i];
      rmsprop_[b].step(params[b], grads[b], lr);
    }
  }
  return norm;
}

std::vector<BufferView> BlockOptimizer::state_buffers() {
  std::vector<BufferView> views;
  auto add = [&](std::vector<BufferView> block_views, size_t block) {
    const std::string suffix = "_block" + std::to_string(block);
    for (BufferView& v : block_views) {
      v.name.append(suffix);
      views.push_back(std::move(v));
    }
  };
  for (size_t b = 0; b < adam_.size(); ++b) add(adam_[b].state_buffers(), b);
  for (size_t b = 0; b < rmsprop_.size(); ++b) add(rmsprop_[b].state_buffers(), b);
  return views;
}

}  // namespace lockstep::algos
