#pragma once
// Errors the user caused (bad file, key, id, index): the CLI prints the message
// on one line and exits with status 2. Everything else is a bug or an
// environment failure and exits 1.
#include <stdexcept>
#include <string>

namespace lockstep {

struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace lockstep
