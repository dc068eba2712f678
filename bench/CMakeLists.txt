find_package(benchmark REQUIRED)
file(GLOB FEELER_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
add_executable(feeler_bench ${FEELER_BENCH_SOURCES})
target_link_libraries(feeler_bench PRIVATE feeler::feeler benchmark::benchmark
                                            benchmark::benchmark_main)
target_compile_definitions(feeler_bench PRIVATE FEELER_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The map benchmarks share the test helpers (test/common, test/mapping).
target_include_directories(feeler_bench PRIVATE ${PROJECT_SOURCE_DIR}/test)
# The CLI benchmark runs the `feeler` executable itself.
add_dependencies(feeler_bench feeler_cli)
target_compile_definitions(feeler_bench PRIVATE FEELER_CLI_PATH="$<TARGET_FILE:feeler_cli>")
target_link_libraries(feeler_bench PRIVATE nlohmann_json::nlohmann_json)
