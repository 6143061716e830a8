# poise_replay: experience storage and sampling. No LibTorch, DDS or gRPC.
add_library(poise_replay STATIC replay_buffer.cpp rate_limiter.cpp)
target_link_libraries(poise_replay PUBLIC poise_common)

# poise-replay: the replay server over DDS.
add_library(poise_replay_server STATIC replay_server.cpp)
target_link_libraries(poise_replay_server PUBLIC poise_replay poise_dds PRIVATE nlohmann_json::nlohmann_json)
add_executable(poise-replay replay_server_main.cpp)
target_link_libraries(poise-replay PRIVATE poise_replay_server)
