# robustcap_layer_includes(OUT REGEX FILE...): OUT is TRUE when one of the files has an
# `#include <...>` or `#include "..."` of a header whose name matches REGEX.
function(robustcap_layer_includes out regex)
  set(found FALSE)
  foreach(file IN LISTS ARGN)
    file(STRINGS ${file} hits REGEX "^[ \t]*#[ \t]*include[ \t]*[<\"](${regex})[>\"]" LIMIT_COUNT 1)
    if(hits)
      set(found TRUE)
      break()
    endif()
  endforeach()
  set(${out} ${found} PARENT_SCOPE)
endfunction()

# robustcap_add_layer(NAME [DEPS layer...] [PRIVATE_DEPS target...])
#
# One static library per layer, built from src/NAME/*.cpp, exported as robustcap::NAME. Public
# headers live in include/robustcap/NAME/. DEPS are the lower layers this one may include.
#
# nlohmann_json is linked only where the layer uses it, read from the layer's files when CMake
# configures: PUBLIC when one of its public headers includes <nlohmann/json.hpp> (or json_fwd.hpp),
# PRIVATE when only its sources do, not at all otherwise. (The headers are in the system include
# path, so a new include compiles before the next configure records the link.)
function(robustcap_add_layer name)
  cmake_parse_arguments(ARG "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/${name}/*.cpp)
  file(GLOB_RECURSE public_headers CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/include/robustcap/${name}/*.h)
  file(GLOB_RECURSE private_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/${name}/*.cpp
                                                    ${PROJECT_SOURCE_DIR}/src/${name}/*.h)
  set(json_header "nlohmann/json(_fwd)?\\.hpp")
  robustcap_layer_includes(json_public "${json_header}" ${public_headers})
  robustcap_layer_includes(json_private "${json_header}" ${private_files})
  set(target robustcap_${name})
  if(sources)
    add_library(${target} STATIC ${sources})
    set(scope PUBLIC)
  else()
    add_library(${target} INTERFACE)
    set(scope INTERFACE)
  endif()
  add_library(robustcap::${name} ALIAS ${target})
  # Exported (cmake --install) as robustcap::NAME too: robustcapTargets.cmake.
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name})
  set_property(GLOBAL APPEND PROPERTY ROBUSTCAP_LAYER_TARGETS ${target})
  target_include_directories(${target} ${scope} $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${target} ${scope} Eigen3::Eigen Threads::Threads)
  if(json_public)
    target_link_libraries(${target} ${scope} nlohmann_json::nlohmann_json)
  elseif(json_private AND sources)
    target_link_libraries(${target} PRIVATE nlohmann_json::nlohmann_json)
  endif()
  foreach(dep IN LISTS ARG_DEPS)
    target_link_libraries(${target} ${scope} robustcap::${dep})
  endforeach()
  if(sources)
    target_include_directories(${target} PRIVATE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>)
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-deprecated-copy)
    if(ARG_PRIVATE_DEPS)
      target_link_libraries(${target} PRIVATE ${ARG_PRIVATE_DEPS})
    endif()
  elseif(ARG_PRIVATE_DEPS)
    target_link_libraries(${target} INTERFACE ${ARG_PRIVATE_DEPS})
  endif()
endfunction()

# robustcap_add_test_suite(LAYER [LABELS label...] [DEPS target...])
#
# One GoogleTest executable per layer from tests/LAYER/*_test.cpp, discovered into CTest with the
# layer name and the given labels. The data directory comes from CMake, never a typed path.
function(robustcap_add_test_suite layer)
  cmake_parse_arguments(ARG "" "" "LABELS;DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/${layer}/*_test.cpp)
  if(NOT sources)
    return()
  endif()
  set(target ${layer}_tests)
  add_executable(${target} ${sources})
  if(TARGET robustcap::${layer})
    set(layer_lib robustcap::${layer})
  else()
    set(layer_lib robustcap::core)
  endif()
  target_link_libraries(${target} PRIVATE ${layer_lib} GTest::gtest_main GTest::gmock ${ARG_DEPS})
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
  target_compile_definitions(${target} PRIVATE
    ROBUSTCAP_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
    ROBUSTCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    ROBUSTCAP_BINARY_DIR="${PROJECT_BINARY_DIR}"
    ROBUSTCAP_CLI="$<TARGET_FILE:robustcap>")
  # Only the suites that run the CLI need the binary built; a half-written command must not block
  # the other suites.
  if(layer STREQUAL "cli" OR layer STREQUAL "train")
    add_dependencies(${target} robustcap)
  endif()
  gtest_discover_tests(${target}
    TEST_PREFIX "${layer}."
    PROPERTIES LABELS "${layer};${ARG_LABELS}"
    DISCOVERY_TIMEOUT 60)
endfunction()
