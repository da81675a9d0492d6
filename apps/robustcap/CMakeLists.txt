# The one CLI. Each subcommand lives in its own cmd_*.cpp and registers itself (command_registry.h),
# so adding a command never touches main.cpp.
file(GLOB command_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(robustcap main.cpp command_registry.cpp ${command_sources})
target_link_libraries(robustcap PRIVATE robustcap::core CLI11::CLI11)
target_compile_options(robustcap PRIVATE -Wall -Wextra)
target_compile_definitions(robustcap PRIVATE ROBUSTCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The trainer links libtorch, so it is its own executable; `robustcap train` execs it. The runtime
# CLI above never loads libtorch.
if(TARGET robustcap_train)
  add_executable(robustcap-train main.cpp command_registry.cpp train/cmd_train.cpp)
  target_link_libraries(robustcap-train PRIVATE robustcap_train CLI11::CLI11)
  target_compile_definitions(robustcap-train PRIVATE ROBUSTCAP_HAVE_TRAIN=1)
  target_compile_options(robustcap-train PRIVATE -Wall -Wextra)
  add_dependencies(robustcap robustcap-train)
endif()

# build/robustcap and build/robustcap-train, as the README says.
set_target_properties(robustcap PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
if(TARGET robustcap-train)
  set_target_properties(robustcap-train PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
endif()
