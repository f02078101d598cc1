# Hostile input the services must refuse with a clear error (issue 15).
if(TARGET raf-camera)
  raf_test(test_camera_settings SOURCES test_camera_settings.cpp LIBS raf_common
           LABELS integration TIMEOUT 120)
  add_dependencies(test_camera_settings raf-camera)
endif()
