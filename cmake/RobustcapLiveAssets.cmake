# Embeds the live viewer page (web/live/viewer.html) into robustcap_live with cmake/EmbedFile.cmake;
# three.js comes from the eval layer's embedded copy (RobustcapWebAssets.cmake).
set(viewer_html ${PROJECT_SOURCE_DIR}/web/live/viewer.html)
set(viewer_cpp ${PROJECT_BINARY_DIR}/generated/live_viewer_html.cpp)
add_custom_command(
  OUTPUT ${viewer_cpp}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${viewer_html} -DOUTPUT=${viewer_cpp} -DSYMBOL=kViewerHtml
          -DNAMESPACE=robustcap::live::assets -P ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
  DEPENDS ${viewer_html} ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
  COMMENT "Embedding the live viewer page"
  VERBATIM)
target_sources(robustcap_live PRIVATE ${viewer_cpp})
