add_executable(poise poise_cli.cpp cli_robot.cpp cli_learn.cpp cli_util.cpp)
target_link_libraries(poise PRIVATE poise_common poise_learner nlohmann_json::nlohmann_json)
