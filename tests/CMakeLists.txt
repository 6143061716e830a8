include(GoogleTest)
# poise_test(NAME [LABEL unit|integration|e2e] LIBS...): `ctest -L LABEL` runs one kind.
function(poise_test name)
  cmake_parse_arguments(PT "" "LABEL" "" ${ARGN})
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${PT_UNPARSED_ARGUMENTS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE POISE_MODELS_DIR="${POISE_MODELS_DIR}" POISE_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  if(PT_LABEL)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${PT_LABEL})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

poise_test(test_robot_model poise_common)
poise_test(test_robot_check poise_common)
poise_test(test_robot_init poise_common)
poise_test(test_kinematics poise_common)
poise_test(test_stability poise_common)
poise_test(test_self_collision poise_common)
poise_test(test_environment poise_common)
poise_test(test_config poise_common)
poise_test(test_cli poise_common)
add_dependencies(test_cli poise poise-replay poise-learner poise-actor poise-ik-server)
# The kinematics test reads the URDF with TinyXML on its own, independently of urdfdom.
find_library(TINYXML_LIBRARY tinyxml REQUIRED)
target_link_libraries(test_kinematics PRIVATE ${TINYXML_LIBRARY})
target_link_libraries(test_cli PRIVATE nlohmann_json::nlohmann_json)
poise_test(test_replay poise_replay)
poise_test(test_rate_limiter poise_replay)
poise_test(test_policy poise_policy)
poise_test(test_safety_shield poise_policy)
poise_test(test_dls_baseline poise_policy)
poise_test(test_best_policy poise_policy)
poise_test(test_paired_comparison poise_policy)
add_dependencies(test_paired_comparison poise)
poise_test(test_learner poise_learner)
poise_test(test_shipped_policy poise_policy)
target_link_libraries(test_shipped_policy PRIVATE nlohmann_json::nlohmann_json)
add_dependencies(test_shipped_policy poise)
poise_test(test_dds_integration poise_policy_wire poise_replay poise_common)
poise_test(test_dds_network poise_dds)
target_link_libraries(test_dds_integration PRIVATE nlohmann_json::nlohmann_json)
add_dependencies(test_dds_integration poise-replay poise-actor poise-learner)
poise_test(test_ik_solver poise_ik)
poise_test(test_launcher poise_common)
target_link_libraries(test_launcher PRIVATE nlohmann_json::nlohmann_json)
add_dependencies(test_launcher poise poise-replay poise-learner poise-actor)
# The gRPC IK service against a real poise-ik-server (targets from proto/ and deploy/); the
# health and reflection client stubs are generated from tests/grpc_std/.
poise_grpc_generate(poise_grpc_std_client tests/grpc_std/health_client.proto tests/grpc_std/reflection_client.proto)
# integration: real poise-ik-server processes on loopback (and DDS on loopback for the weights topic).
poise_test(test_ik_service LABEL integration poise_ik_grpc poise_grpc_std_client poise_policy_wire poise_common)
target_link_libraries(test_ik_service PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(test_ik_service PRIVATE POISE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(test_ik_service poise-ik-server poise)
# The Fig. 3 drawing tool (Debian's python3-matplotlib, installed by scripts/setup.sh).
add_test(NAME plot_training_tool COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_plot_training.py)
# Every project include points down the layers (common < proto < replay, actor < learner; ik; deploy).
add_test(NAME layering COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_layering.py)
# The docs hold together: links resolve, every docs/results entry is cited, the README is at most
# 2,000 words, and no text speaks of how the work was organised.
add_test(NAME docs COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_docs.py)
# Across hosts: replay, learner and two actors in three network namespaces joined by a bridge,
# a 10 s link drop, every transition accounted for. Needs root (CI runs as root); exit 77 = skipped.
add_test(NAME multihost COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_multihost.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} 10)
set_tests_properties(multihost PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
# deploy/docker-compose.yml is valid for Debian's docker-compose 1.29 (scripts/setup.sh installs it).
add_test(NAME compose_config COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_compose.sh)
# The web view: its JSON converter, and the page itself in Debian's Chromium (playwright-core from
# deploy/view/node_modules, installed by scripts/setup.sh) on every shipped robot; exit 77 = skipped
# where Chromium cannot start. Screenshots land in build/test-artifacts/view/.
poise_test(test_view_json LABEL unit poise_view)
poise_test(test_view_files LABEL unit poise_view)
# The view's HTTP server on loopback against an in-process fake IK service: files outside the
# robot's folder, slow clients, connection limits, bad query fields (a few seconds).
poise_test(test_view_server LABEL integration poise_view poise_common)
find_program(NODE_EXECUTABLE node)
if(NOT NODE_EXECUTABLE)
  # Fails, naming the fix, rather than vanishing from the suite.
  set(NODE_EXECUTABLE sh -c "echo 'view_browser: node not found: run scripts/setup.sh' >&2; exit 1" node)
endif()
add_test(NAME view_browser COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/view/view_browser_test.mjs
         --bin ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} --out ${CMAKE_BINARY_DIR}/test-artifacts/view
         --robot ${POISE_MODELS_DIR}/poise_humanoid.yaml --robot ${POISE_MODELS_DIR}/poppy_humanoid.yaml
         --robot ${POISE_MODELS_DIR}/robots/robotis_op3/robotis_op3.yaml --robot ${POISE_MODELS_DIR}/robots/unitree_g1/unitree_g1.yaml)
set_tests_properties(view_browser PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS e2e)
# `poise report` regenerates docs/paper.md identically from the committed runs (it starts an IK
# server, `poise view` and Chromium for the screenshot; exit 77 = skipped where Chromium cannot start).
add_test(NAME report COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_report.py ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
set_tests_properties(report PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 LABELS e2e)
# Its figures can be read: Table I's raw and shielded curves apart, no legend over a curve (seconds; no binary).
add_test(NAME report_figures COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_report_figures.py)
set_tests_properties(report_figures PROPERTIES LABELS unit)
