// The shipped field and rules for driving the rules engine directly (tests
// and the fuzz target), with a short machine delay so short scripts reach
// the machines' outputs.
#pragma once

#include <stdexcept>

#include "raf/referee/engine.hpp"
#include "raf/runtime.hpp"

namespace raf::test {

struct EngineEnv {
  Field field;
  referee::Rules rules;
  explicit EngineEnv(double machine_delay_s) {
    const auto dir = raf::find_config_dir();
    auto f = load_field(dir / "field.json");
    auto r = raf::load_rules(dir / "rules.json");
    if (!f || !r) throw std::runtime_error("config does not load from " + dir.string());
    field = *f;
    rules = *r;
    rules.machine_processing_delay_s = machine_delay_s;
  }
  referee::Context ctx() const { return {field, rules}; }
};

}  // namespace raf::test
