# A project outside bstune that uses an installed bstune: find_package + bstune::bstune.
cmake_minimum_required(VERSION 3.25)
project(bstune_consumer LANGUAGES CXX)
find_package(bstune 0.1 REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE bstune::bstune)
