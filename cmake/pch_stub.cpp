// The one source of the precompiled-header targets (cmake/RkhsModules.cmake): empty.
