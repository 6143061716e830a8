# poise_ik: the IK solver (policy rollout + safe refinement). Eigen only: no gRPC, DDS or LibTorch;
# the IK server (deploy/) serves it, benchmarks and tests call it directly.
add_library(poise_ik STATIC ik_solver.cpp)
target_link_libraries(poise_ik PUBLIC poise_policy poise_common)
