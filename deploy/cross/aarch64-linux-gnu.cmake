# Cross-compiling for the Raspberry Pi (Debian 12 arm64) on an amd64 machine:
# Debian's clang with its aarch64 target, the linker of binutils-aarch64-linux-gnu,
# and headers and libraries from an arm64 Debian root made by mmdebstrap
# (scripts/images sysroot). Nothing arm64 is installed on the host itself.
#
#   cmake -S . -B build-arm64 -G Ninja --toolchain deploy/cross/aarch64-linux-gnu.cmake \
#     -DRAF_SYSROOT=/path/to/sysroot
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)

if(NOT RAF_SYSROOT)
  set(RAF_SYSROOT "$ENV{RAF_SYSROOT}")
endif()
if(NOT RAF_SYSROOT OR NOT EXISTS "${RAF_SYSROOT}/usr/lib/aarch64-linux-gnu")
  message(FATAL_ERROR "RAF_SYSROOT must name an arm64 Debian root (scripts/images sysroot makes one)")
endif()
# try_compile projects see the same root.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES RAF_SYSROOT)
set(CMAKE_SYSROOT "${RAF_SYSROOT}")

set(CMAKE_CXX_COMPILER clang++)
set(CMAKE_CXX_COMPILER_TARGET aarch64-linux-gnu)
# The host's aarch64 linker: the root's own /usr/bin/ld is an arm64 program.
set(CMAKE_EXE_LINKER_FLAGS_INIT "--ld-path=/usr/bin/aarch64-linux-gnu-ld")
set(CMAKE_SHARED_LINKER_FLAGS_INIT "--ld-path=/usr/bin/aarch64-linux-gnu-ld")

# Programs from the host, everything else from the root.
set(CMAKE_FIND_ROOT_PATH "${RAF_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)

# pkg-config reads the root's .pc files and prefixes their paths with it.
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${RAF_SYSROOT}")
set(ENV{PKG_CONFIG_LIBDIR} "${RAF_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${RAF_SYSROOT}/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_PATH} "")
