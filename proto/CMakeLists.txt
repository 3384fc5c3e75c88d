# Generated C++ for the public API (regolith_proto) and for the standard gRPC health and
# reflection protocols the clients speak (regolith_proto_std). Only server/ and clients/
# link these targets.
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)

# regolith_generate(<target> <proto files relative to this folder>...)
function(regolith_generate target)
  set(srcs)
  foreach(proto ${ARGN})
    get_filename_component(dir ${proto} DIRECTORY)
    get_filename_component(stem ${proto} NAME_WE)
    set(out ${GEN_DIR}/${dir}/${stem}.pb.cc ${GEN_DIR}/${dir}/${stem}.grpc.pb.cc)
    add_custom_command(
      OUTPUT ${out} ${GEN_DIR}/${dir}/${stem}.pb.h ${GEN_DIR}/${dir}/${stem}.grpc.pb.h
      COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}
      COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${GEN_DIR}
              --grpc_out=${GEN_DIR} --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${proto}
      DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto}
      WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
      COMMENT "protoc ${proto}")
    list(APPEND srcs ${out})
  endforeach()
  add_library(${target} STATIC ${srcs})
  target_include_directories(${target} SYSTEM PUBLIC ${GEN_DIR})
  target_link_libraries(${target} PUBLIC protobuf::libprotobuf gRPC::grpc++)
endfunction()

regolith_generate(regolith_proto regolith/v1/terrain_advisor.proto)
# Not linked into the server: grpc++ and grpc++_reflection implement these services there.
regolith_generate(regolith_proto_std grpc/health/v1/health.proto grpc/reflection/v1alpha/reflection.proto)

# The API as a FileDescriptorSet, for clients that build their messages at run time from the
# .proto alone (the adversarial suite in tests/adversary, written against the wire protocol).
set(REGOLITH_API_DESCRIPTOR ${GEN_DIR}/regolith_api.desc CACHE INTERNAL "API descriptor set")
add_custom_command(
  OUTPUT ${REGOLITH_API_DESCRIPTOR}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --include_imports
          --descriptor_set_out=${REGOLITH_API_DESCRIPTOR} regolith/v1/terrain_advisor.proto
          grpc/health/v1/health.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/regolith/v1/terrain_advisor.proto
          ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  COMMENT "protoc descriptor set")
add_custom_target(regolith_api_descriptor ALL DEPENDS ${REGOLITH_API_DESCRIPTOR})
