add_executable(poise poise_cli.cpp cli_robot.cpp cli_learn.cpp cli_util.cpp cli_train.cpp launcher.cpp)
target_link_libraries(poise PRIVATE poise_common poise_learner nlohmann_json::nlohmann_json)

# poise_ik: the IK solver (policy rollout + safe refinement), usable without gRPC.
add_library(poise_ik STATIC ik_solver.cpp)
target_link_libraries(poise_ik PUBLIC poise_policy poise_common)
