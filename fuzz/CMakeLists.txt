# libFuzzer targets (VOXSPHERE_FUZZ=ON, clang only; scripts/fuzz.sh builds build-fuzz/ and runs
# them). The project's own code is built with -fsanitize=fuzzer-no-link (coverage) by the
# top-level CMakeLists; the targets link libFuzzer's main.
foreach(target image_read_fuzz mask_topology_fuzz)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE voxsphere_io voxsphere_stages)
  target_include_directories(${target} PRIVATE ${CMAKE_SOURCE_DIR})
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
# Debian's ITK headers refuse clang: the ITK-including io sources get fuzz/itk_clang_shim.h first.
target_compile_options(voxsphere_io PRIVATE -include ${CMAKE_CURRENT_SOURCE_DIR}/itk_clang_shim.h)
