# Server-side SLAM back-end: no gRPC or protobuf here.
add_library(adit_backend
  global_map.cc
  map_builder.cc
  map_snapshot.cc
)
target_link_libraries(adit_backend PUBLIC adit_core Ceres::ceres absl::status absl::strings)
