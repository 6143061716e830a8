add_executable(bench_env bench_env.cpp)
target_link_libraries(bench_env PRIVATE poise_common benchmark::benchmark)
