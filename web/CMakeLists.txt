# The browser ground station's page: web/src bundled with esbuild (from npm, installed by
# scripts/setup.sh into web/node_modules) into ${REGOLITH_WEB_DIR}, which `regolith view`
# serves, and report.js, the charts every HTML report inlines. Offline: OpenLayers, uPlot and
# Chart.js are bundled, nothing comes from a CDN.
set(REGOLITH_WEB_DIR ${CMAKE_BINARY_DIR}/web CACHE INTERNAL "the built ground-station page")
set(ESBUILD ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/.bin/esbuild)
if(NOT EXISTS ${ESBUILD})
  message(FATAL_ERROR "web/node_modules is missing: run scripts/setup.sh (it runs `npm ci` in web/)")
endif()
file(GLOB WEB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.js
     ${CMAKE_CURRENT_SOURCE_DIR}/src/*.css)
add_custom_command(
  OUTPUT ${REGOLITH_WEB_DIR}/app.js ${REGOLITH_WEB_DIR}/app.css ${REGOLITH_WEB_DIR}/index.html
         ${REGOLITH_WEB_DIR}/report.js
  COMMAND ${CMAKE_COMMAND} -E make_directory ${REGOLITH_WEB_DIR}
  COMMAND ${ESBUILD} ${CMAKE_CURRENT_SOURCE_DIR}/src/app.js --bundle --minify --format=esm
          --log-level=warning --outfile=${REGOLITH_WEB_DIR}/app.js
  # The reports' charts: one classic script, inlined into each HTML report.
  COMMAND ${ESBUILD} ${CMAKE_CURRENT_SOURCE_DIR}/src/report.js --bundle --minify --format=iife
          --log-level=warning --outfile=${REGOLITH_WEB_DIR}/report.js
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/index.html ${REGOLITH_WEB_DIR}/index.html
  DEPENDS ${WEB_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/index.html
  COMMENT "Bundling the ground-station page (esbuild)"
  VERBATIM)
add_custom_target(regolith_web ALL DEPENDS ${REGOLITH_WEB_DIR}/app.js ${REGOLITH_WEB_DIR}/index.html
                                         ${REGOLITH_WEB_DIR}/report.js)
