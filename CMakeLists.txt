cmake_minimum_required(VERSION 3.25)
project(voxsphere VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# ccache (Debian package `ccache`, scripts/setup.sh) as the compiler launcher when it is present and
# works, so repeated CI builds (build/, build-asan/, build-tsan/) on one machine rebuild fast.
# A missing or broken ccache just builds without it; -DVOXSPHERE_CCACHE=OFF turns it off.
option(VOXSPHERE_CCACHE "Use ccache as the compiler launcher when it is found and works" ON)
if(VOXSPHERE_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(VOXSPHERE_CCACHE_PROGRAM ccache)
  if(VOXSPHERE_CCACHE_PROGRAM)
    execute_process(COMMAND ${VOXSPHERE_CCACHE_PROGRAM} --version RESULT_VARIABLE _ccache_rc
      OUTPUT_QUIET ERROR_QUIET)
    if(_ccache_rc EQUAL 0)
      # Paths under the source folder hashed relative to it (and the build folder's path left out
      # of the hash of -g builds), so a fresh clone elsewhere — CI's — hits the cache of an
      # earlier one. The cost: debug info of a hit names the first clone's build folder.
      set(_ccache_launcher ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR}
          CCACHE_NOHASHDIR=true ${VOXSPHERE_CCACHE_PROGRAM})
      set(CMAKE_C_COMPILER_LAUNCHER ${_ccache_launcher})
      set(CMAKE_CXX_COMPILER_LAUNCHER ${_ccache_launcher})
      message(STATUS "ccache: ${VOXSPHERE_CCACHE_PROGRAM}")
    else()
      message(STATUS "ccache: ${VOXSPHERE_CCACHE_PROGRAM} does not run, building without it")
    endif()
  endif()
endif()

option(VOXSPHERE_WERROR "Treat warnings as errors" OFF)
set(VOXSPHERE_SANITIZE "" CACHE STRING "Sanitizer: address|undefined|thread or empty")
option(VOXSPHERE_BUILD_TESTS "Build the tests" ON)
option(VOXSPHERE_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(VOXSPHERE_FUZZ "Build the libFuzzer targets in fuzz/ (clang; scripts/fuzz.sh)" OFF)

# x86-64-v3 (AVX2, FMA; every x86-64 CPU since ~2015) when the build machine runs it: Eigen's
# dense kernels (the SH fit's Gram matrix) get 4-wide FMA packets. -ffp-contract=off keeps our
# own arithmetic unfused, so it rounds exactly as the baseline build does: fused a·b − c·d broke
# the exact antisymmetry of the orientation determinants that the star-shaped point location
# relies on (StarshapedTest failed with contraction on). Measured in session 9 on 60 objects of
# ~5k vertices, 2 threads: 7–10 % less CPU per object. A binary built with it does not run on
# an older CPU (SIGILL): -DVOXSPHERE_X86_64_V3=OFF for one that must.
option(VOXSPHERE_X86_64_V3 "Compile for x86-64-v3 (AVX2, FMA) when the build machine supports it" ON)
if(VOXSPHERE_X86_64_V3 AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  include(CheckCXXSourceRuns)
  set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v3")
  check_cxx_source_runs([=[
    int main() {
      __builtin_cpu_init();
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
             __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2") ? 0 : 1;
    }]=] VOXSPHERE_CPU_X86_64_V3)
  unset(CMAKE_REQUIRED_FLAGS)
  if(VOXSPHERE_CPU_X86_64_V3)
    add_compile_options(-march=x86-64-v3 -ffp-contract=off)
    message(STATUS "x86-64-v3: on (AVX2, FMA; -ffp-contract=off)")
  else()
    message(STATUS "x86-64-v3: this machine does not run it, baseline x86-64")
  endif()
endif()

# The Python package (python/, pybind11 from Debian's pybind11-dev): build/python/voxsphere.
# Its extension module links the static libraries below, so they are compiled
# position-independent when it is built (with -fno-semantic-interposition, so that functions
# are inlined as in an executable's code).
option(VOXSPHERE_PYTHON "Build the Python package build/python/voxsphere (pybind11)" ON)
if(VOXSPHERE_SANITIZE OR VOXSPHERE_FUZZ)
  set(VOXSPHERE_PYTHON OFF)  # an instrumented module does not load into Debian's python3
endif()
if(VOXSPHERE_PYTHON)
  # Debian's interpreter, whose numpy, pandas and pytest the package and its tests use (not one
  # that comes first on PATH, such as a pyenv shim): -DPython3_EXECUTABLE=... for another.
  if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG)
  if(NOT pybind11_FOUND OR NOT Python3_FOUND)
    message(WARNING "pybind11 or Python 3 not found (scripts/setup.sh installs pybind11-dev): "
                    "no Python package")
    set(VOXSPHERE_PYTHON OFF)
  endif()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(ZLIB REQUIRED)
find_package(ITK 5.2 REQUIRED COMPONENTS
  ITKCommon ITKIOImageBase ITKIONIFTI ITKIONRRD ITKIOMeta ITKIOMINC ITKIOTIFF)

# --- flags -------------------------------------------------------------------------------------
add_library(voxsphere_warnings INTERFACE)
target_compile_features(voxsphere_warnings INTERFACE cxx_std_20)
target_compile_options(voxsphere_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion)
if(VOXSPHERE_WERROR)
  target_compile_options(voxsphere_warnings INTERFACE -Werror)
endif()
if(VOXSPHERE_SANITIZE)
  target_compile_options(voxsphere_warnings INTERFACE -fsanitize=${VOXSPHERE_SANITIZE} -fno-omit-frame-pointer)
  target_link_options(voxsphere_warnings INTERFACE -fsanitize=${VOXSPHERE_SANITIZE})
  # The runtimes' default options (suppressions in tests/sanitizers/), linked into each
  # executable: voxsphere here, the tests in tests/CMakeLists.txt.
  # oneTBB's flow graph header casts a destroyed task to its derived type before deallocating it
  # (tests/sanitizers/ubsan.supp); the suppression did not hold for every run (a report from a
  # worker thread came through now and then), so the one file that instantiates the flow graph is
  # compiled without the vptr check.
  if(VOXSPHERE_SANITIZE MATCHES "undefined")
    set_source_files_properties(${CMAKE_SOURCE_DIR}/engine/run_graph.cpp PROPERTIES
      COMPILE_OPTIONS -fno-sanitize=vptr)
  endif()
  add_library(voxsphere_sanitizer_options OBJECT ${CMAKE_SOURCE_DIR}/tests/sanitizers/default_options.cpp)
  target_compile_definitions(voxsphere_sanitizer_options PRIVATE
    VOXSPHERE_SANITIZER_DIR="${CMAKE_SOURCE_DIR}/tests/sanitizers")
endif()
if(VOXSPHERE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "VOXSPHERE_FUZZ needs clang (libFuzzer): CXX=clang++ CC=clang")
  endif()
  # Coverage feedback for libFuzzer in all of the project's code; the targets link its main.
  target_compile_options(voxsphere_warnings INTERFACE -fsanitize=fuzzer-no-link)
endif()
set(VOXSPHERE_VERSION_STRING "${PROJECT_VERSION}")
execute_process(COMMAND git rev-parse --short HEAD WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
  OUTPUT_VARIABLE VOXSPHERE_GIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(VOXSPHERE_GIT)
  set(VOXSPHERE_VERSION_STRING "${PROJECT_VERSION}+${VOXSPHERE_GIT}")
endif()
# A commit moves HEAD's ref: configure again then, so that the version names the commit built
# (else an incremental build keeps the hash of the last configure).
if(EXISTS ${CMAKE_SOURCE_DIR}/.git/HEAD)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/.git/HEAD)
  file(READ ${CMAKE_SOURCE_DIR}/.git/HEAD VOXSPHERE_GIT_HEAD)
  if(VOXSPHERE_GIT_HEAD MATCHES "^ref: ([^\n]*)")
    if(EXISTS ${CMAKE_SOURCE_DIR}/.git/${CMAKE_MATCH_1})
      set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
        ${CMAKE_SOURCE_DIR}/.git/${CMAKE_MATCH_1})
    elseif(EXISTS ${CMAKE_SOURCE_DIR}/.git/packed-refs)
      set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
        ${CMAKE_SOURCE_DIR}/.git/packed-refs)
    endif()
  endif()
endif()

# --- engine: records, config, graph, errors ---------------------------------------------------
file(GLOB VOXSPHERE_ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/engine/*.cpp)
add_library(voxsphere_engine STATIC ${VOXSPHERE_ENGINE_SOURCES})
target_include_directories(voxsphere_engine PUBLIC ${CMAKE_SOURCE_DIR})
# The version (with the git hash, new at each commit) is defined only for the files that use it
# (tests/CMakeLists.txt: store_test), not for every file: a define on every command line would make
# every commit miss ccache's cache.
set_source_files_properties(${CMAKE_SOURCE_DIR}/apps/main.cpp ${CMAKE_SOURCE_DIR}/io/store.cpp
  PROPERTIES COMPILE_DEFINITIONS VOXSPHERE_VERSION="${VOXSPHERE_VERSION_STRING}")
target_link_libraries(voxsphere_engine PUBLIC voxsphere_warnings TBB::tbb tomlplusplus::tomlplusplus)

# --- stages: numerical kernels (Eigen, TBB, engine types only) --------------------------------
file(GLOB VOXSPHERE_STAGES_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/stages/*.cpp)
add_library(voxsphere_stages STATIC ${VOXSPHERE_STAGES_SOURCES})
target_link_libraries(voxsphere_stages PUBLIC voxsphere_engine Eigen3::Eigen TBB::tbb)
# CHOLMOD (SuiteSparse) for the supernodal Cholesky of the harmonic systems (stages/harmonic.cpp).
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
target_include_directories(voxsphere_stages PUBLIC /usr/include/suitesparse)
target_link_libraries(voxsphere_stages PUBLIC ${CHOLMOD_LIBRARY})
# METIS for the nested-dissection ordering of the optimizer's preconditioner (stages/optimize.cpp).
find_library(METIS_LIBRARY metis REQUIRED)
target_link_libraries(voxsphere_stages PUBLIC ${METIS_LIBRARY})

# --- io: images (ITK, only in io/*.cpp), HDF5 store, meshes -----------------------------------
file(GLOB VOXSPHERE_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/io/*.cpp)
add_library(voxsphere_io STATIC ${VOXSPHERE_IO_SOURCES})
target_link_libraries(voxsphere_io PUBLIC voxsphere_engine PRIVATE ${ITK_LIBRARIES}
  ${HDF5_C_LIBRARIES} ZLIB::ZLIB)
target_include_directories(voxsphere_io PRIVATE ${ITK_INCLUDE_DIRS} ${HDF5_C_INCLUDE_DIRS})
# FAISS (IVF-Flat) for the optional approximate descriptor index (io/ann_index.cpp).
find_package(OpenMP REQUIRED)  # faiss-config.cmake links OpenMP::OpenMP_CXX without finding it
find_package(faiss REQUIRED)
target_link_libraries(voxsphere_io PRIVATE faiss)
target_compile_definitions(voxsphere_io PRIVATE ${HDF5_C_DEFINITIONS})

# --- apps: the commands (a library the Python package shares) and the executable ---------------
# apps/mpi.cpp is compiled into each user of the commands: with MPI into the executable, without
# into the Python module.
file(GLOB VOXSPHERE_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/apps/*.cpp)
list(REMOVE_ITEM VOXSPHERE_APP_SOURCES ${CMAKE_SOURCE_DIR}/apps/main.cpp
  ${CMAKE_SOURCE_DIR}/apps/mpi.cpp)
add_library(voxsphere_apps STATIC ${VOXSPHERE_APP_SOURCES})
target_link_libraries(voxsphere_apps PUBLIC voxsphere_io voxsphere_stages)
add_executable(voxsphere ${CMAKE_SOURCE_DIR}/apps/main.cpp ${CMAKE_SOURCE_DIR}/apps/mpi.cpp)
target_link_libraries(voxsphere PRIVATE voxsphere_apps CLI11::CLI11)
if(VOXSPHERE_SANITIZE)
  target_sources(voxsphere PRIVATE $<TARGET_OBJECTS:voxsphere_sanitizer_options>)
endif()
# MPI scale-out (apps/mpi.cpp; OpenMPI from Debian). Without it `run` is one process.
option(VOXSPHERE_MPI "Build voxsphere run with MPI (mpirun -n K voxsphere run ...)" ON)
if(VOXSPHERE_MPI)
  find_package(MPI COMPONENTS C)
  if(MPI_C_FOUND)
    target_link_libraries(voxsphere PRIVATE MPI::MPI_C)
    target_compile_definitions(voxsphere PRIVATE VOXSPHERE_HAVE_MPI=1)
  else()
    message(WARNING "MPI not found: voxsphere run is built without MPI")
  endif()
endif()
# `report` runs scripts/report.py from the source tree (or a folder next to the executable).
# three.js (scripts/setup.sh installs it with npm) for the report's optional 3D view.
set(VOXSPHERE_THREE_JS "${CMAKE_SOURCE_DIR}/third_party/npm/node_modules/three/build/three.min.js"
  CACHE FILEPATH "three.min.js copied into reports (the 3D view is left out when it is absent)")
target_compile_definitions(voxsphere_apps PRIVATE VOXSPHERE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  VOXSPHERE_THREE_JS="${VOXSPHERE_THREE_JS}")

if(VOXSPHERE_PYTHON)
  foreach(lib voxsphere_engine voxsphere_stages voxsphere_io voxsphere_apps)
    set_target_properties(${lib} PROPERTIES POSITION_INDEPENDENT_CODE ON)
    target_compile_options(${lib} PRIVATE -fno-semantic-interposition)
  endforeach()
endif()

# --- tests: one executable per tests/**/<name>_test.cpp ---------------------------------------
if(VOXSPHERE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VOXSPHERE_PYTHON)
  add_subdirectory(python)  # after enable_testing(): its pytest files are ctest tests
endif()
if(VOXSPHERE_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(VOXSPHERE_FUZZ)
  add_subdirectory(fuzz)
endif()
