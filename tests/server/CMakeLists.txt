# Tests of the proto conversion/validation and the gRPC server.
adit_add_test(proto_convert_test SOURCES convert_test.cc LIBS adit_proto_convert)
