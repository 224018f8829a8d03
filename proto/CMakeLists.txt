# The adit.v1 gRPC API: C++ messages and gRPC stubs (with mock stubs) from proto/adit/v1/*.proto.
set(ADIT_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/adit/v1/common.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/adit/v1/robot_service.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/adit/v1/map_service.proto
)
add_library(adit_proto ${ADIT_PROTOS})
target_link_libraries(adit_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(adit_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
# Generated code is not ours to lint.
target_compile_options(adit_proto PRIVATE -w)
protobuf_generate(TARGET adit_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
get_target_property(ADIT_GRPC_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
protobuf_generate(TARGET adit_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=${ADIT_GRPC_PLUGIN}"
  PLUGIN_OPTIONS "generate_mock_code=true"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
