find_package(benchmark REQUIRED)

# Every bench_*.cpp is one Google Benchmark target; run them all with `scripts/bench.sh`.
# bench_train needs the libtorch trainer and is built only when it is.
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
list(FILTER bench_sources EXCLUDE REGEX "bench_train\\.cpp$")
foreach(source IN LISTS bench_sources)
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE robustcap::core benchmark::benchmark)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_compile_definitions(${name} PRIVATE ROBUSTCAP_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
endforeach()

# bench_cold_start writes its .pt with torch.save (write_torch_checkpoint.py), run by the interpreter
# the Python module was configured for, else python3 from PATH.
if(DEFINED Python_EXECUTABLE)
  set(robustcap_bench_python ${Python_EXECUTABLE})
else()
  set(robustcap_bench_python python3)
endif()
target_compile_definitions(bench_cold_start PRIVATE ROBUSTCAP_BENCH_PYTHON="${robustcap_bench_python}"
                                                    ROBUSTCAP_BENCH_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

if(TARGET robustcap_train)
  add_executable(bench_train bench_train.cpp)
  target_link_libraries(bench_train PRIVATE robustcap::train benchmark::benchmark)
endif()
