// The offline runner's closed loop in C++: measure, controller step, divergence stop, the plant
// node's effort check, plant step, for a run of steps, every step's values into one record row.
// It replaces jem_bringup.runner.offline's per-step Python loop when the measurement is the
// plant state itself (no sensor noise or quantisation, brakes released); the Python code stays
// the reference for every other case and produces the messages of the rare events.
#pragma once

#include <cstdint>

#include "controller.hpp"
#include "plant.hpp"

namespace jem {

// Columns of a record row (doubles), in this order; the controller's outputs follow
// jem_core.OUTPUT_LAYOUT from kRecOut on.
constexpr int kRecQ = 0, kRecV = 12, kRecQMotor = 24, kRecVMotor = 36, kRecEffort = 48,
              kRecOut = 60, kRecSize = 96;

enum class LoopStop : int {
  Count = 0,      // ran the n steps asked for
  End = 1,        // the last state (k + 1 == n_states) was answered: the run is over
  Diverged = 2,   // the controller latched a divergence at the last step recorded
  Refused = 3,    // the plant node would refuse the last step's effort (not applied)
  NonFinite = 4,  // the state to measure is not finite: nothing recorded for that step
};

struct LoopSpan {
  long k0;            // index of the first state of this call
  long n_states;      // states of the whole run (k = 0 .. n_states - 1)
  std::int64_t dt_ns; // step [ns]; state k is stamped k dt_ns
  std::int64_t first_ns;  // stamp of the controller's first state (its t = 0)
};

// Run up to n steps from state k0. ``tau`` is the torque applied over the coming step (what
// the measurement reports as effort) and is left as the last applied one. Row i of ``rec``
// (n x kRecSize, row-major) and ``flags[i]`` (the step_into flags: mode | switched << 2 |
// diverged << 3) hold step k0 + i. Returns the number of steps recorded; ``stop`` says why
// it ended. Allocates nothing (but the controller's switch and divergence texts).
long run_closed_loop(PlantCore & plant, ControllerCore & controller, Vec9 & tau,
                     const Vec9 & torque_limit, const LoopSpan & span, long n, double * rec,
                     std::int32_t * flags, LoopStop & stop);

}  // namespace jem
