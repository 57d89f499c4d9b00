// A synthetic time series the project generates itself (the README's default dataset and test
// input): warm plumes drifting along smooth paths through a stratified background with a slowly
// moving ripple. Deterministic for a seed, so runs on any machine see the same numbers.
#pragma once

#include <cstdint>

#include "volstream/core/types.h"

namespace vs::synth {

struct PlumeSeriesParams {
    Dims3 dims{128, 128, 64};
    int steps = 48;
    int plumes = 6;
    uint64_t seed = 2005;
};

/// Writes step t (0-based) into out[dims.count()], x fastest. Values lie in about [0, 1.6];
/// plume cores move about 0.6 voxels per step, so most of the volume changes by < 1% of the
/// range per step and the plume fronts change by much more (the case a DTHT is built for).
void plumeStep(const PlumeSeriesParams& params, int t, float* out);

}  // namespace vs::synth
