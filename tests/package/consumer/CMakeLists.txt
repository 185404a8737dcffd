# A lab's own program built against an installed hopperflow (find_package), as a user would.
cmake_minimum_required(VERSION 3.25)
project(hopperflow_consumer LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(hopperflow 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE hopperflow::sim hopperflow::sweep hopperflow::exp hopperflow::fit)
