add_executable(poise poise_cli.cpp cli_robot.cpp cli_learn.cpp cli_train.cpp launcher.cpp)
target_link_libraries(poise PRIVATE poise_common poise_learner nlohmann_json::nlohmann_json)

# poise_ik: the IK solver (policy rollout + safe refinement), usable without gRPC.
add_library(poise_ik STATIC ik_solver.cpp)
target_link_libraries(poise_ik PUBLIC poise_policy poise_common)

# ---- gRPC IK service (issue 5): no LibTorch in any of these targets. ----
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_program(POISE_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
# Imported targets are visible only in this folder; this one is global, for generated libraries
# defined elsewhere (tests/).
add_library(poise_grpc_runtime INTERFACE)
target_link_libraries(poise_grpc_runtime INTERFACE gRPC::grpc++ protobuf::libprotobuf)

# poise_grpc_generate(<target> <proto files relative to the source root>): generates the message
# and service code into the build tree (include as "proto/ik_service.pb.h", "...grpc.pb.h") and
# compiles it into the static library <target>.
function(poise_grpc_generate target)
  set(gen_dir ${CMAKE_BINARY_DIR}/gen)
  set(srcs)
  foreach(rel ${ARGN})
    get_filename_component(dir ${rel} DIRECTORY)
    get_filename_component(stem ${rel} NAME_WE)
    set(out ${gen_dir}/${dir}/${stem})
    add_custom_command(
      OUTPUT ${out}.pb.cc ${out}.pb.h ${out}.grpc.pb.cc ${out}.grpc.pb.h
      COMMAND ${CMAKE_COMMAND} -E make_directory ${gen_dir}
      COMMAND ${Protobuf_PROTOC_EXECUTABLE} -I ${CMAKE_SOURCE_DIR} --cpp_out=${gen_dir} --grpc_out=${gen_dir}
              --plugin=protoc-gen-grpc=${POISE_GRPC_CPP_PLUGIN} ${CMAKE_SOURCE_DIR}/${rel}
      DEPENDS ${CMAKE_SOURCE_DIR}/${rel}
      COMMENT "protoc ${rel}"
      VERBATIM)
    list(APPEND srcs ${out}.pb.cc ${out}.grpc.pb.cc)
  endforeach()
  add_library(${target} STATIC ${srcs})
  target_include_directories(${target} PUBLIC ${gen_dir})
  target_link_libraries(${target} PUBLIC poise_grpc_runtime)
  # Generated code is not ours to warn about.
  target_compile_options(${target} PRIVATE -w)
endfunction()

poise_grpc_generate(poise_ik_proto proto/ik_service.proto)

# poise_ik_grpc: the generated IkService messages and stubs plus the client helper (channel,
# credentials, token, deadline). What the `poise ik` subcommand, tests and benchmarks link.
add_library(poise_ik_grpc STATIC ik_client.cpp)
target_link_libraries(poise_ik_grpc PUBLIC poise_ik_proto poise_common)

# poise_ik_convert: the one converter between the proto messages and the solver's types.
add_library(poise_ik_convert STATIC ik_convert.cpp)
target_link_libraries(poise_ik_convert PUBLIC poise_ik poise_ik_proto)

# poise_ik_server: the service, hot reload (file watch, DDS weights topic), health, reflection.
add_library(poise_ik_server STATIC ik_server.cpp)
target_link_libraries(poise_ik_server PUBLIC poise_ik_convert poise_dds gRPC::grpc++_reflection)
add_executable(poise-ik-server ik_server_main.cpp)
target_link_libraries(poise-ik-server PRIVATE poise_ik_server)

# `poise ik`: the CLI client (the poise executable already links LibTorch; this adds only gRPC).
target_sources(poise PRIVATE cli_ik.cpp)
target_link_libraries(poise PRIVATE poise_ik_grpc)
