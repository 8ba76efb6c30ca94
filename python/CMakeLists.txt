# The Python package voxsphere, assembled in build/python/voxsphere: the extension module
# _voxsphere (module.cpp) beside the package's Python files, copied from python/voxsphere/.
# PYTHONPATH=build/python python3 -c "import voxsphere" (README "Python", docs/python.md).
set(VOXSPHERE_PYTHON_PACKAGE ${CMAKE_BINARY_DIR}/python/voxsphere)

pybind11_add_module(_voxsphere MODULE module.cpp ${CMAKE_SOURCE_DIR}/apps/mpi.cpp)
target_link_libraries(_voxsphere PRIVATE voxsphere_apps)
# The static libraries' symbols (TBB, Eigen and our own) stay inside the module.
target_link_options(_voxsphere PRIVATE -Wl,--exclude-libs,ALL)
set_target_properties(_voxsphere PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${VOXSPHERE_PYTHON_PACKAGE})
set_source_files_properties(module.cpp PROPERTIES
  COMPILE_DEFINITIONS VOXSPHERE_VERSION="${VOXSPHERE_VERSION_STRING}")

file(GLOB VOXSPHERE_PYTHON_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/voxsphere/*)
set(copied)
foreach(file ${VOXSPHERE_PYTHON_FILES})
  get_filename_component(name ${file} NAME)
  add_custom_command(OUTPUT ${VOXSPHERE_PYTHON_PACKAGE}/${name}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${file} ${VOXSPHERE_PYTHON_PACKAGE}/${name}
    DEPENDS ${file})
  list(APPEND copied ${VOXSPHERE_PYTHON_PACKAGE}/${name})
endforeach()
add_custom_target(voxsphere_python ALL DEPENDS ${copied} _voxsphere)

# The pytest files, one ctest test each (the quick suite; pytest from Debian's python3-pytest).
if(VOXSPHERE_BUILD_TESTS)
  file(GLOB VOXSPHERE_PYTHON_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py)
  foreach(test ${VOXSPHERE_PYTHON_TESTS})
    get_filename_component(name ${test} NAME_WE)
    add_test(NAME python_${name}
      COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${test})
    set_tests_properties(python_${name} PROPERTIES TIMEOUT 600 ENVIRONMENT
      "PYTHONPATH=${CMAKE_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1;VOXSPHERE_BINARY=$<TARGET_FILE:voxsphere>;VOXSPHERE_SHARED_DATA=${CMAKE_SOURCE_DIR}/../shared/data")
  endforeach()
endif()

# cmake --install build --component python --prefix ~/.local (the user's site folder) or
# --prefix VENV: the package into PREFIX/lib/python3.X/site-packages/voxsphere.
install(DIRECTORY ${VOXSPHERE_PYTHON_PACKAGE} COMPONENT python
  DESTINATION lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages)
