# poise_learner: the LibTorch actor-critic and the in-process trainer. Only this library and its
# tests compile LibTorch headers.
add_library(poise_learner STATIC agent.cpp critic_diagnostics.cpp trainer.cpp run_base.cpp)
target_link_libraries(poise_learner PUBLIC poise_policy poise_replay ${TORCH_LIBRARIES})
target_compile_options(poise_learner PRIVATE -Wno-unused-parameter)

# poise-learner: the distributed learner (DDS sample requests -> Agent -> PolicyWeights). The only
# DDS target that includes LibTorch headers.
add_library(poise_learner_process STATIC learner_process.cpp)
target_link_libraries(poise_learner_process PUBLIC poise_learner poise_policy_wire PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(poise_learner_process PRIVATE -Wno-unused-parameter)
add_executable(poise-learner learner_main.cpp)
target_link_libraries(poise-learner PRIVATE poise_learner_process)
