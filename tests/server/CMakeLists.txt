# Tests of the proto conversion/validation and the gRPC server.
adit_add_test(proto_convert_test SOURCES convert_test.cc LIBS adit_proto_convert)
adit_add_test(server_submap_store_test SOURCES submap_store_test.cc LIBS adit_server)
adit_add_test(server_auth_test SOURCES auth_test.cc LIBS adit_server)
adit_add_test(map_server_test SOURCES map_server_test.cc LIBS adit_server)
adit_add_test(server_process_test SOURCES server_process_test.cc LIBS adit_server)
target_compile_definitions(server_process_test PRIVATE ADIT_SERVER_BINARY="$<TARGET_FILE:adit-server>")
add_dependencies(server_process_test adit-server)
adit_add_test(multi_robot_test SOURCES multi_robot_test.cc LIBS adit_multi_robot adit_core)
