# adit_client: the C++ client library over the adit.v1 stubs (MapClient for queries and robot
# registration, SubmapUploader for the acknowledged, resending submap stream, UploaderSink: the
# uploader as a core::SubmapSink).
# Included by client/CMakeLists.txt.
add_library(adit_client
  ${CMAKE_CURRENT_LIST_DIR}/map_client.cc
  ${CMAKE_CURRENT_LIST_DIR}/map_watch.cc
  ${CMAKE_CURRENT_LIST_DIR}/submap_uploader.cc
  ${CMAKE_CURRENT_LIST_DIR}/uploader_sink.cc
)
target_include_directories(adit_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(adit_client
  PUBLIC adit_core adit_proto adit_proto_convert gRPC::grpc++ absl::status absl::statusor
         Threads::Threads
  PRIVATE absl::strings absl::str_format)
