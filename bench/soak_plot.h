// Time series of a soak run as one picture: one panel per series, stacked top to bottom, each
// with its own y axis from 0 to its maximum (labelled with digits: 0 and the maximum, rounded),
// a shared x axis of seconds (labelled at 0, 1/4, ..., the end), the series as a black line,
// grey grid lines at quarters. Digits only (the glyphs of bench/plot_canvas.h): the order of the
// panels is stated by the caller (bench/soak_bench: queue, RSS MB, ack p50 ms, ack p95 ms).
// Thread-safety: a pure function.
#pragma once

#include <vector>

#include "core/map_io.h"

namespace adit::bench {

// `t_s` and every series have one value per sample.
core::MapImage SoakPlot(const std::vector<double>& t_s, const std::vector<std::vector<double>>& series);

}  // namespace adit::bench
