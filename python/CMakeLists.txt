# The robustcap Python module (pybind11): python/robustcap_module.cpp, built as
# <build>/python/robustcap.cpython-*.so for the interpreter found as Python_EXECUTABLE (the
# top-level CMakeLists.txt adds this folder only when pybind11 and that interpreter's headers are
# found). Python finds it with PYTHONPATH=<build>/python (what the tests set), or through a .pth file
# naming that folder in the interpreter's user site-packages (docs/python.md).
#
# The module is a shared object, so the layers it links are compiled position-independent (the
# CLI links the same objects: its results and the module's stay bit for bit the same).
set(robustcap_python_layers base math io body motion synth nn fusion)
foreach(layer IN LISTS robustcap_python_layers)
  set_target_properties(robustcap_${layer} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endforeach()

# NO_EXTRAS: no link-time optimisation or stripping (the layers are plain static libraries).
pybind11_add_module(robustcap_python MODULE NO_EXTRAS robustcap_module.cpp)
set_target_properties(robustcap_python PROPERTIES
  OUTPUT_NAME robustcap
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# The estimator and what synthesis and motion files need; never libtorch (the trainer's).
target_link_libraries(robustcap_python PRIVATE robustcap::estimator robustcap::synth)
target_compile_options(robustcap_python PRIVATE -Wall -Wextra)
target_compile_definitions(robustcap_python PRIVATE
  ROBUSTCAP_VERSION="${PROJECT_VERSION}"
  ROBUSTCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# tests/python (pytest, Debian python3-pytest) for the interpreter the module is built for: the
# module against `robustcap run` and `robustcap synth` bit for bit, and its errors. This folder is
# added before the top level's enable_testing(), so it enables testing for itself.
if(ROBUSTCAP_BUILD_TESTS)
  enable_testing()
  add_test(NAME python.ModuleMatchesTheCliBitForBit
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider --rootdir ${PROJECT_SOURCE_DIR}/tests/python
                   ${PROJECT_SOURCE_DIR}/tests/python)
  set_tests_properties(python.ModuleMatchesTheCliBitForBit PROPERTIES
    LABELS unit
    TIMEOUT 300
    ENVIRONMENT "PYTHONPATH=$<TARGET_FILE_DIR:robustcap_python>;PYTHONDONTWRITEBYTECODE=1;ROBUSTCAP_CLI=$<TARGET_FILE:robustcap>;ROBUSTCAP_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()
