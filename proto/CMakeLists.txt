# Generated C++ for the public API. Only server/ and clients/ link this target.
set(REGOLITH_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/regolith/v1/terrain_advisor.proto)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(GEN_SRCS
  ${GEN_DIR}/regolith/v1/terrain_advisor.pb.cc
  ${GEN_DIR}/regolith/v1/terrain_advisor.grpc.pb.cc)
set(GEN_HDRS
  ${GEN_DIR}/regolith/v1/terrain_advisor.pb.h
  ${GEN_DIR}/regolith/v1/terrain_advisor.grpc.pb.h)
get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)

add_custom_command(
  OUTPUT ${GEN_SRCS} ${GEN_HDRS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${GEN_DIR}
    --grpc_out=${GEN_DIR}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    ${REGOLITH_PROTO}
  DEPENDS ${REGOLITH_PROTO}
  COMMENT "protoc regolith/v1/terrain_advisor.proto")

add_library(regolith_proto STATIC ${GEN_SRCS})
target_include_directories(regolith_proto SYSTEM PUBLIC ${GEN_DIR})
target_link_libraries(regolith_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
