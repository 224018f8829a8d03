// This process's memory: peak and current resident set size, and the allocator policy the
// server's processes run with.
// Thread-safety: all functions may be called from any thread.
#pragma once

namespace adit::core {

// Peak resident set size of this process (getrusage ru_maxrss), MiB.
double PeakRssMb();
// Resident set size now (/proc/self/status VmRSS), MiB; 0 when unavailable.
double CurrentRssMb();

// Makes glibc's malloc serve blocks of at least 1 MiB with mmap and return them to the system
// when freed. By default glibc raises this threshold after the first large free (up to 32 MiB),
// so the grids, scans and map buffers of a few MiB each that the matcher and the map assembly
// allocate and free come from the heap arenas (one per thread) and stay resident. Measured on
// the fr-campus log streamed to `adit-server` (2-core VM): peak RSS 1.68 -> 1.41 GB. Call at
// the start of main, before threads start.
void ReturnLargeAllocationsToSystem();

}  // namespace adit::core
