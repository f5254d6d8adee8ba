# Writes OUT, a header defining DEM_CODE_VERSION, from git at build time (not at
# configure time), so that every build records the code it was built from: the server's
# cache answers a spec from an earlier result only when spec hash and code version match,
# and a stale version would let a rebuilt binary reuse results of older code. An
# uncommitted tree is "<describe>-dirty.<hash of the diff>", so two different
# uncommitted states never share a version. The file is rewritten only when its text
# changes, so an unchanged tree recompiles nothing.
#   cmake -DSRC=<source dir> -DOUT=<header> -DVERSION=<project version> -P code_version.cmake
get_filename_component(out_dir ${OUT} DIRECTORY)
file(MAKE_DIRECTORY ${out_dir})
execute_process(COMMAND git describe --always --dirty --tags
                WORKING_DIRECTORY ${SRC}
                OUTPUT_VARIABLE describe OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE rc ERROR_QUIET)
if(NOT rc EQUAL 0 OR NOT describe)
  set(describe "unknown")
endif()
if(describe MATCHES "-dirty$")
  execute_process(COMMAND git diff HEAD --binary
                  WORKING_DIRECTORY ${SRC}
                  OUTPUT_FILE ${OUT}.diff ERROR_QUIET)
  file(SHA256 ${OUT}.diff diff_hash)
  file(REMOVE ${OUT}.diff)
  string(SUBSTRING ${diff_hash} 0 10 diff_hash)
  set(describe "${describe}.${diff_hash}")
endif()
set(text "#pragma once\n// Generated at build time by cmake/code_version.cmake; do not edit.\n#define DEM_CODE_VERSION \"${VERSION}+${describe}\"\n")
set(old "")
if(EXISTS ${OUT})
  file(READ ${OUT} old)
endif()
if(NOT old STREQUAL text)
  file(WRITE ${OUT} "${text}")
endif()
