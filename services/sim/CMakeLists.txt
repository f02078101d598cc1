# raf-sim. Sub-folders: the field renderer (owned by the simulator's author),
# plate/ (MechaTag plates). Each adds its own targets.
raf_add_all_subdirectories()
