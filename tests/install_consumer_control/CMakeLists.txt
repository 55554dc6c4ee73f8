# The embedded user: the controller alone, from an installed bstune, linking bstune::control only
# (no solver library, no JSON, no threads; tests/install_check.cmake checks the link line).
cmake_minimum_required(VERSION 3.25)
project(bstune_control_consumer LANGUAGES CXX)
find_package(bstune 0.1 REQUIRED)
add_executable(controller_only main.cc)
target_link_libraries(controller_only PRIVATE bstune::control)
