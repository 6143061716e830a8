# `poise`: the front door (robot, episode, eval, train, ik). No LibTorch: it starts in milliseconds.
add_executable(poise poise_cli.cpp cli_robot.cpp cli_eval.cpp cli_policy.cpp cli_train.cpp launcher.cpp)
target_link_libraries(poise PRIVATE poise_common poise_policy poise_dds_network nlohmann_json::nlohmann_json)
# `poise learn` is this executable (the in-process trainer, LibTorch), started by the front door.
add_executable(poise-learn poise_learn_main.cpp)
target_link_libraries(poise-learn PRIVATE poise_learner nlohmann_json::nlohmann_json)
# `poise stats` is poise-stats (DDS: a summary of every process on a domain, any host).
add_executable(poise-stats stats_main.cpp)
target_link_libraries(poise-stats PRIVATE poise_dds nlohmann_json::nlohmann_json)
add_dependencies(poise poise-learn poise-stats)

# ---- The gRPC IK service: no LibTorch in any of these targets. ----
find_package(gRPC CONFIG REQUIRED)

# poise_ik_grpc: the generated IkService messages and stubs plus the client helper (channel,
# credentials, token, deadline). What the `poise ik` subcommand, tests and benchmarks link.
add_library(poise_ik_grpc STATIC ik_client.cpp)
target_link_libraries(poise_ik_grpc PUBLIC poise_ik_proto poise_common)

# poise_ik_convert: the one converter between the proto messages and the solver's types.
add_library(poise_ik_convert STATIC ik_convert.cpp)
target_link_libraries(poise_ik_convert PUBLIC poise_ik poise_ik_proto)

# poise_ik_server: the service, hot reload (file watch, DDS weights topic), health, reflection.
add_library(poise_ik_server STATIC ik_server.cpp reflection_service.cpp)
target_link_libraries(poise_ik_server PUBLIC poise_ik_convert poise_policy_wire poise_reflection_proto)
add_executable(poise-ik-server ik_server_main.cpp)
target_link_libraries(poise-ik-server PRIVATE poise_ik_server)

# `poise ik`: the CLI client (gRPC only).
target_sources(poise PRIVATE cli_ik.cpp)
target_link_libraries(poise PRIVATE poise_ik_grpc)

# `poise view`: the web view (Debian's cpp-httplib, built as a shared library) and its JSON converter.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(poise_view STATIC view_json.cpp view_files.cpp guarded_http_server.cpp view_server.cpp)
target_link_libraries(poise_view PUBLIC poise_ik_grpc nlohmann_json::nlohmann_json PRIVATE PkgConfig::CPP_HTTPLIB)
target_sources(poise PRIVATE cli_view.cpp)
target_compile_definitions(poise PRIVATE POISE_VIEW_DIR_DEFAULT="${CMAKE_SOURCE_DIR}/deploy/view"
                                          POISE_SOURCE_DIR_DEFAULT="${CMAKE_SOURCE_DIR}")
target_link_libraries(poise PRIVATE poise_view)
