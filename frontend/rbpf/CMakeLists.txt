# The Rao-Blackwellized particle-filter mapper (seed 000, `adit rbpf`): particles with
# copy-on-write tiled maps, improved proposal, adaptive resampling; its best particle's
# trajectory optionally streamed as submaps (the front-end's submap builder) to a SubmapSink.
add_library(adit_rbpf motion_input.cc motion_model.cc rbpf_mapper.cc rbpf_options.cc rbpf_run.cc rbpf_submap_streamer.cc
            scan_likelihood.cc scan_pose_interpolator.cc)
target_link_libraries(adit_rbpf PUBLIC adit_core adit_matching adit_frontend absl::status absl::statusor
                      PRIVATE absl::strings nlohmann_json::nlohmann_json)
