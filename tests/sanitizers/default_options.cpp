// Default options of the sanitizer runtimes, compiled into every executable of a
// VOXSPHERE_SANITIZE build (CMakeLists.txt, tests/CMakeLists.txt; issue #11): the suppressions of
// this folder (each .supp says why its entries are a library's) and stack traces. Being in the
// executables, they apply however a program is started: by ctest, by hand, or as the voxsphere
// process a CLI test starts. (A list of variables in ctest's ENVIRONMENT property did not reach
// the tests: gtest_discover_tests splits it, so only UBSAN_OPTIONS was set.) The runtimes call
// these hooks at start-up; *SAN_OPTIONS in the environment still override them.
#ifndef VOXSPHERE_SANITIZER_DIR
#error "VOXSPHERE_SANITIZER_DIR (this folder) must be defined"
#endif

extern "C" {

const char* __ubsan_default_options() {
    return "suppressions=" VOXSPHERE_SANITIZER_DIR "/ubsan.supp:print_stacktrace=1:halt_on_error=1";
}

const char* __lsan_default_options() {
    return "suppressions=" VOXSPHERE_SANITIZER_DIR "/lsan.supp";
}

const char* __tsan_default_options() {
    return "suppressions=" VOXSPHERE_SANITIZER_DIR "/tsan.supp:halt_on_error=1";
}

}  // extern "C"
