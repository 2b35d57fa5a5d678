//! OpenStreetMap prior: extracts, spatial index, GPS → ego frame, rasterizing.
