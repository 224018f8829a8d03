// N_eff over a particle filter's run as a picture (seed 000 Fig. 7): an 8-bit grey chart of
// N_eff / N per processed scan (black line), the resampling threshold (dashed), a tick under
// every step that resampled, and the axes labelled with digits (x: processed scans, y: 0, 0.5,
// 1). For the benches; written with core::WritePng.
// Thread-safety: a pure function.
#pragma once

#include <vector>

#include "core/map_io.h"

namespace adit::bench {

core::MapImage NeffPlot(const std::vector<double>& neff_fraction, const std::vector<bool>& resampled,
                        double threshold_fraction);

}  // namespace adit::bench
