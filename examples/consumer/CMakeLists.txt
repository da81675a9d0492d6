# A program built against an installed robustcap (cmake --install): find_package(robustcap) and
# robustcap::estimator, nothing from the source tree.
#   cmake -S examples/consumer -B consumer-build -DCMAKE_PREFIX_PATH=/path/to/prefix
cmake_minimum_required(VERSION 3.25)
project(robustcap_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(robustcap 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE robustcap::estimator)
