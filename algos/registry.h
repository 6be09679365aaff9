#pragma once
// Every algorithm lockstep trains, by the name a config gives in `algo`.
#include <span>
#include <string_view>

#include "algos/algorithm.h"

namespace lockstep::algos {

std::span<const Algorithm> algorithms();
// InputError naming the algorithm and the known ones when it is not registered.
const Algorithm& find_algorithm(std::string_view name);

}  // namespace lockstep::algos
