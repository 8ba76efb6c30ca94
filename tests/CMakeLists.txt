find_package(GTest REQUIRED)
include(GoogleTest)

add_library(voxsphere_test_helpers INTERFACE)
target_include_directories(voxsphere_test_helpers INTERFACE ${CMAKE_SOURCE_DIR})
target_compile_definitions(voxsphere_test_helpers INTERFACE
  VOXSPHERE_SHARED_DATA="${CMAKE_SOURCE_DIR}/../shared/data"
  VOXSPHERE_BINARY="$<TARGET_FILE:voxsphere>"
  VOXSPHERE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# Tests whose file name contains "_slow_" (or that set the label themselves) get the label
# "slow"; `ctest -LE slow` is the quick suite. Slow tests get an hour of timeout (the shared-data
# run with auto's hierarchy fallbacks is near the former 30 min).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/io/store_test.cpp
  PROPERTIES COMPILE_DEFINITIONS VOXSPHERE_VERSION="${VOXSPHERE_VERSION_STRING}")
file(GLOB_RECURSE VOXSPHERE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
# Under sanitizers each test links tests/sanitizers/default_options.cpp: the runtimes' options
# with the suppressions for false positives and leaks inside TBB, ITK's NRRD and MetaIO libraries
# and HDF5 (tests/sanitizers/*.supp say which and why), also for the processes a test starts.

# Quick tests left out of the sanitizer run in CI (scripts/sanitize.sh: ctest -LE 'slow|asan_skip')
# because they take minutes under ASan; each is named with its reason in the README (issue #11).
#   cli_test: the whole pipeline through the executable on every phantom (~100 s per test under
#     ASan); the same stages run in process in pipeline_test, the CLI's error paths in
#     bad_input_test, both kept.
#   descriptors_test: rotation-invariance checks by quadrature (42 s in the normal build); the
#     descriptor code runs in pipeline_test and search_test.
#   store_resume_test: kills and resumes runs on timers and starts mpirun (OpenMPI's own
#     allocations are reported as leaks); the store code runs in store_test and bad_input_test.
#   scale_memory_test: measures the peak RSS of a run; under ASan freed memory stays resident in
#     the allocator's quarantine and every allocation has redzones, so the figure is not the
#     program's (measured: 328,124 KiB growth against 160 MB in the normal build).
set(VOXSPHERE_ASAN_SKIP cli_test descriptors_test store_resume_test scale_memory_test)

# ctest -j runs tests in descending COST order; a clean clone (CI) has no measured costs
# (Testing/Temporary/CTestCostData.txt), so without these the longest slow tests started last
# and ran alone at the end (stop 27's CI: 59 of its 76 minutes in scripts/test.sh). Seconds of
# the slow suite alone on the 2-core machine (session 16): the two longest start first and the
# other tests fill the second slot. A build directory that has run the tests uses its own
# measured costs instead.
set(VOXSPHERE_TEST_COST_shared_data_slow_test 1500)
set(VOXSPHERE_TEST_COST_clusters_shared_data_slow_test 360)
set(VOXSPHERE_TEST_COST_hierarchy_slow_test 130)
set(VOXSPHERE_TEST_COST_random_mask_slow_test 200)
set(VOXSPHERE_TEST_COST_scale_slow_test 115)

foreach(src ${VOXSPHERE_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE voxsphere_io voxsphere_stages voxsphere_test_helpers
    GTest::gtest GTest::gtest_main)
  if(VOXSPHERE_SANITIZE)
    target_sources(${name} PRIVATE $<TARGET_OBJECTS:voxsphere_sanitizer_options>)
  endif()
  if(name STREQUAL "cli_test" OR name STREQUAL "bad_input_test" OR
     name MATCHES "^(report_|store_resume|scale_|reproducible_|spharm_export|experiment_)")
    add_dependencies(${name} voxsphere)  # runs the executable
  endif()
  if(name STREQUAL "repair_shared_data_slow_test")
    # The whole-pipeline sample is one of the two longest tests: its own COST (the filters split
    # the executable's tests between two discoveries).
    gtest_discover_tests(${name} TEST_FILTER "*parameterize*" PROPERTIES LABELS slow TIMEOUT 3600
                         COST 1300 DISCOVERY_TIMEOUT 60)
    gtest_discover_tests(${name} TEST_FILTER "-*parameterize*" PROPERTIES LABELS slow TIMEOUT 3600
                         COST 400 DISCOVERY_TIMEOUT 60)
  elseif(name MATCHES "_slow_")
    set(cost 100)
    if(DEFINED VOXSPHERE_TEST_COST_${name})
      set(cost ${VOXSPHERE_TEST_COST_${name}})
    endif()
    gtest_discover_tests(${name} PROPERTIES LABELS slow TIMEOUT 3600 COST ${cost}
                         DISCOVERY_TIMEOUT 60)
  elseif(name IN_LIST VOXSPHERE_ASAN_SKIP)
    gtest_discover_tests(${name} PROPERTIES LABELS asan_skip TIMEOUT 600 DISCOVERY_TIMEOUT 60)
  else()
    gtest_discover_tests(${name} PROPERTIES TIMEOUT 600 DISCOVERY_TIMEOUT 60)
  endif()
endforeach()
