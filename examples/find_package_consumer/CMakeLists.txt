# A project outside feeler's tree that uses an installed feeler.
cmake_minimum_required(VERSION 3.16)
project(feeler_consumer LANGUAGES CXX)
find_package(feeler REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE feeler::feeler)
