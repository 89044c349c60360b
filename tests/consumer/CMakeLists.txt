# A separate project that uses an installed mpirl, as a host project would.
cmake_minimum_required(VERSION 3.21)
project(mpirl_consumer LANGUAGES CXX)
find_package(mpirl CONFIG REQUIRED)
add_executable(mpirl_consumer main.cpp)
target_link_libraries(mpirl_consumer PRIVATE mpirl::mpirl)
