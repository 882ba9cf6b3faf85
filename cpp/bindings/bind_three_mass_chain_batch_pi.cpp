// simulate_batch for ThreeMassChain with PiObservers, instantiated here (see bind_three_mass_chain.cpp).
#include <pi_robust/batch.hpp>
#include <pi_robust/models/three_mass_chain.hpp>

template std::vector<pi_robust::RunSummary<pi_robust::ThreeMassChain>> pi_robust::simulate_batch(
    const std::vector<pi_robust::BatchRun<pi_robust::ThreeMassChain, pi_robust::PiObservers>>&,
    const pi_robust::BatchOptions&);
