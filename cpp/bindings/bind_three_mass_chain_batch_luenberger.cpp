// The batch of ThreeMassChain with LuenbergerObservers (erased_batch.hpp), instantiated here (see bind_three_mass_chain.cpp).
#include "erased_batch.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

template std::vector<pi_robust::erased::BatchSummary> pi_robust::erased::run_batch<pi_robust::ThreeMassChain,
                                                                                   pi_robust::LuenbergerObservers>(
    const std::vector<pi_robust::erased::BatchRunSpec>&, const pi_robust::BatchOptions&);
