# raf_proto: the wire contract. The schemas in schemas/ are embedded into the
# library at build time, so what is validated is exactly what is committed.
file(GLOB RAF_SCHEMA_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/schemas/*.schema.json)
list(SORT RAF_SCHEMA_FILES)
set(RAF_EMBEDDED_SCHEMAS "")
foreach(file IN LISTS RAF_SCHEMA_FILES)
  file(READ ${file} text)
  get_filename_component(base ${file} NAME)
  string(APPEND RAF_EMBEDDED_SCHEMAS "  {\"${base}\", R\"RAFSCHEMA(${text})RAFSCHEMA\"},\n")
endforeach()
configure_file(src/schemas_embedded.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/schemas_embedded.cpp @ONLY)

add_library(raf_proto src/codec.cpp src/detections.cpp ${CMAKE_CURRENT_BINARY_DIR}/schemas_embedded.cpp)
target_include_directories(raf_proto PUBLIC include)
target_link_libraries(raf_proto PUBLIC raf_common nlohmann_json::nlohmann_json PRIVATE raf_warnings)
