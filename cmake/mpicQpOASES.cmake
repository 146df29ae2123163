# qpOASES from the cmeel-qpoases wheel ships a config file that only sets variables
# (qpOASES_LIBRARY, qpOASES_INCLUDE_DIR, qpOASES_LIBRARY_DIR) and no target.
# Wrap it in an imported target so that consumers can link `mpic::qpOASES`.
if(NOT TARGET mpic::qpOASES)
  find_package(qpOASES CONFIG REQUIRED)
  add_library(mpic::qpOASES SHARED IMPORTED GLOBAL)
  set_target_properties(mpic::qpOASES PROPERTIES
    IMPORTED_LOCATION "${qpOASES_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${qpOASES_INCLUDE_DIR}")
endif()
