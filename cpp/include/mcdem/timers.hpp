// mcdem/timers.hpp — optional wall-clock timers of the stages of a step.
//
// Off by default. When off, each timed stage costs one predictable branch per step (the
// clock is never read). When on (Simulation::set_stage_timing), every stage adds its wall
// time and one call to its slot; Python reads them from diagnostics()["stage_seconds"] and
// ["stage_calls"], and the benchmark divides them by pairs and particles. The names are the
// stages of Simulation::step (simulation.hpp) in pipeline order.
#pragma once

#include <chrono>
#include <cstdint>

namespace mcdem {

enum class Stage : int {
    kick_drift,    // first half kick + drift + wrap + displacement bookkeeping
    sort,          // spatial re-sort of the working copy at a neighbour rebuild
    neighbors,     // neighbour-list build + history transfer
    mc_geometry,   // multi-contact: pair geometry pass
    mc_aggregate,  // multi-contact: kernel aggregation (and the implicit fixed point)
    pairs,         // pair forces
    gather,        // per-particle force/torque gather + wall contacts
    kick,          // second half kick + non-finite guard
    sync,          // user-order state <-> working copy at the start and end of run/evaluate
    count
};
constexpr int kNumStages = static_cast<int>(Stage::count);
inline const char* const kStageNames[kNumStages] = {"kick_drift",  "sort",         "neighbors",
                                                    "mc_geometry", "mc_aggregate", "pairs",
                                                    "gather",      "kick",         "sync"};

struct StageTimers {
    bool enabled = false;
    double seconds[kNumStages] = {};      // accumulated wall time [s]
    std::int64_t calls[kNumStages] = {};  // times the stage ran

    void reset() {
        for (int s = 0; s < kNumStages; ++s) {
            seconds[s] = 0.0;
            calls[s] = 0;
        }
    }
};

// Times one stage from construction to destruction (when the timers are on).
class StageClock {
public:
    StageClock(StageTimers& t, Stage s) : t_(t.enabled ? &t : nullptr), s_(static_cast<int>(s)) {
        if (t_) t0_ = std::chrono::steady_clock::now();
    }
    ~StageClock() {
        if (!t_) return;
        t_->seconds[s_] +=
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
        ++t_->calls[s_];
    }
    StageClock(const StageClock&) = delete;
    StageClock& operator=(const StageClock&) = delete;

private:
    StageTimers* t_;
    int s_;
    std::chrono::steady_clock::time_point t0_;
};

}  // namespace mcdem
