# poise_common: robot model, kinematics, stability, self-collision, environment. Eigen only;
# no LibTorch, DDS or gRPC here, so every process can link it cheaply.
add_library(poise_common STATIC
  atomic_file.cpp
  cli_flags.cpp
  config.cpp
  robot_model.cpp
  robot_check.cpp
  robot_init.cpp
  kinematics.cpp
  support_polygon.cpp
  zmp.cpp
  self_collision.cpp
  environment.cpp
  transition.cpp
  shutdown_signal.cpp)
target_link_libraries(poise_common PUBLIC Eigen3::Eigen PRIVATE yaml-cpp urdfdom::urdfdom_model)
target_compile_definitions(poise_common PRIVATE POISE_MODELS_DIR_DEFAULT="${POISE_MODELS_DIR}")
