# The one CLI. Each subcommand lives in its own cmd_*.cpp and registers itself (command_registry.h),
# so adding a command never touches main.cpp.
file(GLOB command_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(robustcap main.cpp command_registry.cpp ${command_sources})
target_link_libraries(robustcap PRIVATE robustcap::core CLI11::CLI11)
if(TARGET robustcap_train)
  target_link_libraries(robustcap PRIVATE robustcap_train)
  target_compile_definitions(robustcap PRIVATE ROBUSTCAP_HAVE_TRAIN=1)
endif()
target_compile_options(robustcap PRIVATE -Wall -Wextra)
# build/robustcap, as the README says.
set_target_properties(robustcap PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_compile_definitions(robustcap PRIVATE ROBUSTCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
