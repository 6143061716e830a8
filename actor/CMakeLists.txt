# poise_policy: the exported actor network and its Eigen forward pass. No LibTorch.
add_library(poise_policy STATIC policy.cpp evaluation.cpp safety_shield.cpp dls_baseline.cpp best_policy.cpp)
target_link_libraries(poise_policy PUBLIC poise_common PRIVATE nlohmann_json::nlohmann_json)
