# The Rao-Blackwellized particle-filter mapper (seed 000, `adit rbpf`): particles with
# copy-on-write tiled maps, improved proposal, adaptive resampling.
add_library(adit_rbpf motion_model.cc rbpf_mapper.cc rbpf_options.cc rbpf_run.cc scan_likelihood.cc)
target_link_libraries(adit_rbpf PUBLIC adit_core absl::status absl::statusor
                      PRIVATE absl::strings nlohmann_json::nlohmann_json)
