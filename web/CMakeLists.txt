# armop_web_assets: every file of web/src plus uPlot's dist files, embedded as byte arrays into a
# generated C++ source (implements include/armop/web/assets.hpp), so `armop serve` needs no
# install step and the page works with no internet.
#
# URL layout: web/src/<rel> is served at /<rel> (web/src/index.html -> /index.html,
# web/src/assets/app.js -> /assets/app.js); uPlot's files are served under /assets/.
set(ARMOP_UPLOT_DIST ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/uplot/dist)
if(NOT EXISTS ${ARMOP_UPLOT_DIST}/uPlot.iife.min.js OR NOT EXISTS ${ARMOP_UPLOT_DIST}/uPlot.min.css)
  message(FATAL_ERROR
    "web/node_modules/uplot is missing (${ARMOP_UPLOT_DIST}/uPlot.iife.min.js): the browser UI "
    "embeds it. Run `bash install.sh` (it runs `npm ci` in web/), then configure again.")
endif()

file(GLOB_RECURSE web_src_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*)
list(SORT web_src_files)

set(asset_files "")
set(asset_urls "")
foreach(f IN LISTS web_src_files)
  file(RELATIVE_PATH rel ${CMAKE_CURRENT_SOURCE_DIR}/src ${f})
  list(APPEND asset_files ${f})
  list(APPEND asset_urls "/${rel}")
endforeach()
foreach(name IN ITEMS uPlot.iife.min.js uPlot.min.css)
  list(APPEND asset_files ${ARMOP_UPLOT_DIST}/${name})
  list(APPEND asset_urls "/assets/${name}")
endforeach()

set(generated ${CMAKE_CURRENT_BINARY_DIR}/generated/web_assets.cpp)
# The lists travel through a file: command lines would mangle the semicolons.
set(manifest ${CMAKE_CURRENT_BINARY_DIR}/generated/web_assets_manifest.cmake)
file(CONFIGURE OUTPUT ${manifest} CONTENT
  "set(ASSET_FILES \"${asset_files}\")\nset(ASSET_URLS \"${asset_urls}\")\n")

add_custom_command(
  OUTPUT ${generated}
  COMMAND ${CMAKE_COMMAND} -DMANIFEST=${manifest} -DOUTPUT=${generated}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_assets.cmake
  DEPENDS ${asset_files} ${manifest} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_assets.cmake
  COMMENT "Embedding the browser UI (${CMAKE_CURRENT_SOURCE_DIR}/src) into web_assets.cpp"
  VERBATIM)

add_library(armop_web_assets STATIC ${generated})
target_include_directories(armop_web_assets PUBLIC include)
target_link_libraries(armop_web_assets PRIVATE armop_warnings)
