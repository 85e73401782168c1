# Examples: C++ programs built to build/bin/example_*; the Python examples need no build.
add_subdirectory(cpp)
