# The adit.v1 gRPC API: C++ messages and gRPC stubs (with mock stubs) from proto/adit/v1/*.proto.
set(ADIT_PROTO_NAMES common robot_service map_service exploration_service)
set(ADIT_PROTOS)
foreach(name ${ADIT_PROTO_NAMES})
  list(APPEND ADIT_PROTOS ${CMAKE_CURRENT_SOURCE_DIR}/adit/v1/${name}.proto)
endforeach()
add_library(adit_proto ${ADIT_PROTOS})
target_link_libraries(adit_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(adit_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
# Generated code is not ours to lint.
target_compile_options(adit_proto PRIVATE -w)
protobuf_generate(TARGET adit_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})

# gRPC stubs and mock stubs ("adit/v1/<name>_mock.grpc.pb.h", for GoogleMock). CMake 3.25's
# protobuf_generate cannot pass plugin options, so this is an explicit protoc call.
get_target_property(ADIT_GRPC_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
set(ADIT_GRPC_OUT ${CMAKE_CURRENT_BINARY_DIR}/adit/v1)
foreach(name ${ADIT_PROTO_NAMES})
  set(outputs ${ADIT_GRPC_OUT}/${name}.grpc.pb.h ${ADIT_GRPC_OUT}/${name}.grpc.pb.cc
              ${ADIT_GRPC_OUT}/${name}_mock.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND protobuf::protoc
    ARGS --grpc_out=generate_mock_code=true:${CMAKE_CURRENT_BINARY_DIR}
         --plugin=protoc-gen-grpc=${ADIT_GRPC_PLUGIN}
         -I ${CMAKE_CURRENT_SOURCE_DIR}
         ${CMAKE_CURRENT_SOURCE_DIR}/adit/v1/${name}.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/adit/v1/${name}.proto protobuf::protoc gRPC::grpc_cpp_plugin
    COMMENT "Running gRPC C++ plugin (with mocks) on adit/v1/${name}.proto"
    VERBATIM)
  target_sources(adit_proto PRIVATE ${outputs})
endforeach()

# Conversion between adit.v1 messages and core/backend types, validating at the edge.
add_library(adit_proto_convert convert.cc)
# Uses the graph types (adit_graph_types), not adit_backend: clients can use it without pulling
# in Ceres.
target_link_libraries(adit_proto_convert PUBLIC adit_proto adit_core adit_graph_types absl::status absl::statusor absl::strings)
