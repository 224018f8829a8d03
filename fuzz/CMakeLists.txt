# libFuzzer targets (fuzz/fuzz_targets.h). The targets' functions are always built into
# adit_fuzz_targets (with ADIT_FUZZ_REPLAY: no LLVMFuzzerTestOneInput) for the corpus replay test
# (tests/fuzz). With -DADIT_FUZZ=ON and clang, one fuzzer executable per target is built too:
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DADIT_FUZZ=ON
#   cmake --build build-fuzz --target adit_fuzzers
# (the whole tree is then compiled with -fsanitize=fuzzer-no-link,address,undefined, the fuzzers
# linked with -fsanitize=fuzzer). bench/fuzz_bench.sh runs them.
set(ADIT_FUZZ_TARGETS carmen g2o relations submap)
set(ADIT_FUZZ_LIBS adit_core adit_proto_convert)

add_library(adit_fuzz_targets fuzz_check.cc)
foreach(target ${ADIT_FUZZ_TARGETS})
  target_sources(adit_fuzz_targets PRIVATE fuzz_${target}.cc)
endforeach()
target_compile_definitions(adit_fuzz_targets PRIVATE ADIT_FUZZ_REPLAY)
target_link_libraries(adit_fuzz_targets PUBLIC ${ADIT_FUZZ_LIBS})

if(ADIT_FUZZ)
  add_custom_target(adit_fuzzers)
  foreach(target ${ADIT_FUZZ_TARGETS})
    add_executable(fuzz_${target} fuzz_${target}.cc fuzz_check.cc)
    target_link_libraries(fuzz_${target} PRIVATE ${ADIT_FUZZ_LIBS})
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    add_dependencies(adit_fuzzers fuzz_${target})
  endforeach()
endif()
