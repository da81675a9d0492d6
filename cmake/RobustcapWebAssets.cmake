# Embeds three.js (installed by npm into web/node_modules, see scripts/setup.sh) into robustcap_web, a
# small library of its own (src/web/three_module.h) that robustcap_eval (the HTML report written by
# `robustcap eval --report` is one self-contained file that opens offline) and robustcap_live (the
# viewer page serves it) both link. Without node_modules the library still builds; writing a report then fails with a message
# that says how to install three.js.
set(ROBUSTCAP_THREE_JS ${PROJECT_SOURCE_DIR}/web/node_modules/three/build/three.module.min.js
    CACHE FILEPATH "three.js ES module embedded into the eval report")
set(three_cpp ${PROJECT_BINARY_DIR}/generated/three_module_js.cpp)
if(EXISTS ${ROBUSTCAP_THREE_JS})
  add_custom_command(
    OUTPUT ${three_cpp}
    COMMAND ${CMAKE_COMMAND} -DINPUT=${ROBUSTCAP_THREE_JS} -DOUTPUT=${three_cpp} -DSYMBOL=kThreeModuleJs
            -DNAMESPACE=robustcap::web::assets -P ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
    DEPENDS ${ROBUSTCAP_THREE_JS} ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
    COMMENT "Embedding three.js into the eval report"
    VERBATIM)
else()
  message(WARNING "robustcap: ${ROBUSTCAP_THREE_JS} not found (run scripts/setup.sh or `npm ci` in web/); "
                  "`robustcap eval --report` will refuse to write a report")
  file(WRITE ${three_cpp}
    "// three.js was not found at configure time.\n#include <cstddef>\n"
    "namespace robustcap::web::assets {\nextern const unsigned char kThreeModuleJs[];\n"
    "extern const std::size_t kThreeModuleJs_size;\n"
    "const unsigned char kThreeModuleJs[] = {0};\nconst std::size_t kThreeModuleJs_size = 0;\n}\n")
endif()
add_library(robustcap_web STATIC ${three_cpp})
set_target_properties(robustcap_web PROPERTIES EXPORT_NAME web)
target_link_libraries(robustcap_eval PRIVATE robustcap_web)
target_link_libraries(robustcap_live PRIVATE robustcap_web)
