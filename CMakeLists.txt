cmake_minimum_required(VERSION 3.25)
project(adit VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

# All dependencies are Debian 12 packages (see scripts/install-deps.sh).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(Protobuf REQUIRED)          # Debian's protobuf ships no CMake package: FindProtobuf
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PNG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
# The web front end (server/web_server.cc): Boost.Beast and Asio (libboost-dev, header-only)
# with OpenSSL for HTTPS.
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)
# cpp-httplib (libcpp-httplib-dev): the HTTP(S) client of tests/server/web_server_test only; its
# Cflags turn on OpenSSL, zlib and brotli support, so they must reach every file that includes
# httplib.h.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
# libpq (libpq-dev): the PostgreSQL store (server/pg_store.h).
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# Sanitizer build (CI's second pass, .ci/run): -DADIT_SANITIZE=address,undefined. Every report
# aborts the process (no recovery), so it fails the test that produced it.
set(ADIT_SANITIZE "" CACHE STRING "comma-separated -fsanitize= list, e.g. address,undefined")
if(ADIT_SANITIZE)
  add_compile_options(-fsanitize=${ADIT_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${ADIT_SANITIZE})
  # Eigen stops trusting glibc's 16-byte malloc alignment under __SANITIZE_ADDRESS__ and then
  # frees with its own offset scheme; Debian's libceres.a (not sanitized) allocates with plain
  # malloc: the same inline Eigen functions must agree on both sides.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

# libFuzzer build (fuzz/CMakeLists.txt): clang only; every object gets the fuzzer's coverage
# instrumentation and ASan + UBSan, the fuzz_* executables link libFuzzer.
option(ADIT_FUZZ "build the libFuzzer targets of fuzz/ (clang)" OFF)
if(ADIT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "ADIT_FUZZ=ON needs clang (CC=clang CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

# Modules depend only downward: core <- frontend, backend <- server; client -> frontend.
add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(frontend)
add_subdirectory(backend)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(fuzz)

# Shared by the tests and the benchmarks only.
add_subdirectory(testing)
enable_testing()
add_subdirectory(tests)
add_subdirectory(bench)
