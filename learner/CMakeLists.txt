# poise_learner: the LibTorch actor-critic and the in-process trainer. Only this library and its
# tests compile LibTorch headers.
add_library(poise_learner STATIC agent.cpp trainer.cpp)
target_link_libraries(poise_learner PUBLIC poise_policy poise_replay ${TORCH_LIBRARIES})
target_compile_options(poise_learner PRIVATE -Wno-unused-parameter)
