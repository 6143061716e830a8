# poise_policy: the exported actor network and its Eigen forward pass. No LibTorch.
add_library(poise_policy STATIC policy.cpp evaluation.cpp safety_shield.cpp dls_baseline.cpp best_policy.cpp)
target_link_libraries(poise_policy PUBLIC poise_common PRIVATE nlohmann_json::nlohmann_json)

# poise_policy_wire: policies on the DDS weights topic (the envelope is proto/'s).
add_library(poise_policy_wire STATIC policy_wire.cpp)
target_link_libraries(poise_policy_wire PUBLIC poise_policy poise_dds)

# poise-actor: environments + the Eigen policy + exploration, publishing transitions over DDS.
add_library(poise_actor_process STATIC actor_process.cpp)
target_link_libraries(poise_actor_process PUBLIC poise_policy_wire PRIVATE nlohmann_json::nlohmann_json)
add_executable(poise-actor actor_main.cpp)
target_link_libraries(poise-actor PRIVATE poise_actor_process)
