//! `zonal-mesh`: surfaces into patches (not built yet: issue #3).
