# poise_replay: experience storage and sampling. No LibTorch, DDS or gRPC.
add_library(poise_replay STATIC replay_buffer.cpp rate_limiter.cpp)
target_link_libraries(poise_replay PUBLIC poise_common)
