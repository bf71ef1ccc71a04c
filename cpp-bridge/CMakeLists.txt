# truetrack-can-bridge: LCM wheel commands to Maxon EPOS2 drives over
# SocketCAN (CANopen). Built against Debian's liblcm (C++ API); the message
# headers are generated at build time by lcm-gen -x from ../lcmtypes.
cmake_minimum_required(VERSION 3.16)
project(truetrack_can_bridge CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
add_compile_options(-Wall -Wextra -Werror -Wshadow -Wconversion -Wno-sign-conversion)

# Debian's lcm.pc requires glib's -dev package; linking liblcm directly
# needs neither pkg-config nor glib headers.
find_library(LCM_LIBRARY lcm REQUIRED)
find_path(LCM_INCLUDE_DIR lcm/lcm-cpp.hpp REQUIRED)
find_program(LCM_GEN lcm-gen PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT LCM_GEN)
  find_program(LCM_GEN lcm-gen REQUIRED)
endif()

set(LCMTYPES_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../lcmtypes)
file(GLOB LCMTYPES ${LCMTYPES_DIR}/*.lcm)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/lcmtypes)
set(GEN_HEADERS)
foreach(t ${LCMTYPES})
  get_filename_component(name ${t} NAME_WE)
  list(APPEND GEN_HEADERS ${GEN_DIR}/truetrack/${name}.hpp)
endforeach()
add_custom_command(
  OUTPUT ${GEN_HEADERS}
  COMMAND ${LCM_GEN} -x --cpp-hpath ${GEN_DIR} ${LCMTYPES}
  DEPENDS ${LCMTYPES}
  COMMENT "lcm-gen -x: C++ headers for truetrack's LCM types")
add_custom_target(lcmtypes_cpp DEPENDS ${GEN_HEADERS})

# The protocol and configuration code, without I/O: shared by the bridge
# and its unit tests.
add_library(bridge_core STATIC src/canopen.cpp src/config.cpp src/units.cpp src/startup.cpp
  src/can_link.cpp)
target_include_directories(bridge_core PUBLIC src)

add_executable(truetrack-can-bridge
  src/main.cpp src/bridge.cpp src/can_socket.cpp src/lcm_node.cpp)
add_dependencies(truetrack-can-bridge lcmtypes_cpp)
# Generated and library headers are not held to the project's warnings.
target_include_directories(truetrack-can-bridge SYSTEM PRIVATE ${GEN_DIR} ${LCM_INCLUDE_DIR})
target_link_libraries(truetrack-can-bridge PRIVATE bridge_core ${LCM_LIBRARY})
# Debian LCM 1.3.1's lcm_coretypes.h decodes a double through an int64_t
# pointer. That breaks strict aliasing, and GCC 12 at -O2 then decodes every
# double as 0.0 (test_lcmtypes shows it). Code that includes the generated
# headers is built without strict aliasing.
set(LCMTYPES_FLAGS -fno-strict-aliasing)
target_compile_options(truetrack-can-bridge PRIVATE ${LCMTYPES_FLAGS})

add_executable(bus-report src/bus_report.cpp)
target_link_libraries(bus-report PRIVATE bridge_core)

enable_testing()
add_executable(test_canopen test/test_canopen.cpp)
target_link_libraries(test_canopen PRIVATE bridge_core)
add_test(NAME canopen_frames COMMAND test_canopen)
add_executable(test_config test/test_config.cpp)
target_link_libraries(test_config PRIVATE bridge_core)
target_compile_definitions(test_config PRIVATE
  CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/config")
add_test(NAME config COMMAND test_config)
# The bridge's start-up writes held against the drive's published object
# dictionary, and its start-up decisions.
add_executable(test_startup test/test_startup.cpp)
target_link_libraries(test_startup PRIVATE bridge_core)
target_compile_definitions(test_startup PRIVATE
  EDS_FILE="${CMAKE_CURRENT_SOURCE_DIR}/../config/eds/epos2-70-10.eds"
  CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/config")
add_test(NAME startup COMMAND test_startup)
add_executable(test_lcmtypes test/test_lcmtypes.cpp)
add_dependencies(test_lcmtypes lcmtypes_cpp)
target_include_directories(test_lcmtypes SYSTEM PRIVATE ${GEN_DIR} ${LCM_INCLUDE_DIR})
target_compile_options(test_lcmtypes PRIVATE ${LCMTYPES_FLAGS})
add_test(NAME lcmtypes COMMAND test_lcmtypes)
